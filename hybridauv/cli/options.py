"""Options that several subcommands share, defined once: one default and one help text."""

from __future__ import annotations

from pathlib import Path

import click

__all__ = ["DEFAULT_FORMATS", "RESULTS", "formats_option", "progress_option", "out_option", "default_out"]

#: The figure formats every command writes unless told otherwise.
DEFAULT_FORMATS = "png"


def formats_option(f):
    """The ``--formats`` option (figure formats), one default for every command."""
    return click.option("--formats", default=DEFAULT_FORMATS, show_default=True,
                        help="figure formats, comma-separated: png, svg, pdf, eps, ps (e.g. png,svg for vector "
                             "figures too)")(f)


def progress_option(f):
    """The ``--progress/--no-progress`` option (a tqdm bar with a count and an ETA)."""
    return click.option("--progress/--no-progress", default=True, show_default=True,
                        help="a progress bar with a count and an ETA on stderr")(f)


#: The folder every command writes under unless told otherwise: ``results/<command>/<subject>``.
RESULTS = Path("results")


def default_out(command: str, subject: str | None = None) -> Path:
    """The ``--out`` a command writes to when none is given: ``results/<command>[/<subject>]``
    (``subject``: the scenario, controller or vehicle it is about)."""
    return RESULTS / command / subject if subject else RESULTS / command


def out_option(command: str, subject: str | None = None, what: str = "results folder"):
    """The ``--out`` option of ``command``: a folder, default :func:`default_out` (said in the help)."""
    where = f"{RESULTS}/{command}/{subject}" if subject else f"{RESULTS}/{command}"
    return click.option("--out", type=click.Path(file_okay=False), default=None, help=f"{what} (default {where})")
