"""What the CLI's command modules share: the one-line failing exit and the health warnings.

Its own module so that :mod:`hybridauv.cli.main` and :mod:`hybridauv.cli.onboard_commands`
both import it without importing each other.
"""

from __future__ import annotations

import os
import sys

import click

from ..core.errors import ExitCode

__all__ = ["fail", "echo_health", "exit_if_unhealthy"]


def fail(message: str, code: ExitCode):
    """``error: message`` on stderr, then exit with ``code`` (docs/errors.md); never a traceback."""
    click.echo(f"error: {message}", err=True)
    if code == ExitCode.INTERRUPTED and sys.stderr is sys.__stderr__:
        # The user asked to stop: every file is already whole (fsynced, renamed), and the
        # interpreter's teardown of numba/pyarrow can take seconds on a loaded machine.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(int(code))
    sys.exit(int(code))


def echo_health(prefix: str, health) -> int:
    """One warning line on stderr per failed health check; returns the number of unhealthy runs."""
    from ..analysis.health import unhealthy_count, warning_lines

    for line in warning_lines(prefix, health):
        click.echo(line, err=True)
    return unhealthy_count(health)


def exit_if_unhealthy(unhealthy: int, strict: bool, where: str) -> None:
    """With ``--strict``, exit UNHEALTHY (6) naming how many runs failed their checks."""
    if unhealthy and strict:
        fail(f"{unhealthy} unhealthy run{'s' if unhealthy != 1 else ''} in {where} (--strict; the warnings "
             f"above say which checks failed, docs/health.md)", ExitCode.UNHEALTHY)
