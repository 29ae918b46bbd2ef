"""Options that several subcommands share, defined once: one default and one help text."""

from __future__ import annotations

import click

__all__ = ["DEFAULT_FORMATS", "formats_option", "progress_option"]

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
