"""Error types of hybridauv, and the exit code of the command line for each.

The exit codes are defined here once (:class:`ExitCode`); ``docs/errors.md`` lists them
and the CLI (:mod:`hybridauv.cli.main`) maps each error type to its code.
"""

from __future__ import annotations

from enum import IntEnum

__all__ = ["ExitCode", "ConfigError", "ClusterUnreachable", "SimulationDiverged", "RunInterrupted"]


class ExitCode(IntEnum):
    """Exit status of the ``hybridauv`` command (see ``docs/errors.md``)."""

    OK = 0
    #: a study finished but some of its runs did not (run again with --resume)
    INCOMPLETE = 1
    #: bad input: a data file, an option, an output path; nothing was computed
    BAD_INPUT = 2
    #: a run diverged (left the vehicle envelope or went non-finite); its log is kept
    DIVERGED = 3
    #: the Dask scheduler given by --scheduler cannot be reached or is not a scheduler
    UNREACHABLE_CLUSTER = 4
    #: writing the results failed (disk full, permissions changed during the run)
    OUTPUT_FAILED = 5
    #: with --strict: a run completed but failed a health check (docs/health.md); all is written
    UNHEALTHY = 6
    #: ``design``: a designed controller failed one of the procedure's own checks (the
    #: controllers and design_report.md are written; --accept-failures exits 0)
    DESIGN_FAILED = 7
    #: a bug in hybridauv (an unexpected exception); please report it
    INTERNAL = 70
    #: stopped by Ctrl-C (SIGINT) or SIGTERM; what was computed so far is kept
    INTERRUPTED = 130


class ConfigError(ValueError):
    """A data file (vehicle, controller, scenario) or an option is invalid.

    The message names the file (or option), the key, the bad value and what is allowed.
    """


class ClusterUnreachable(ConfigError):
    """``--scheduler`` does not lead to a working Dask scheduler (within the timeout)."""


class SimulationDiverged(RuntimeError):
    """A run left the vehicle's envelope or produced a non-finite state.

    Attributes
    ----------
    time : float
        Simulation time of the first bad sample, s.
    state : numpy.ndarray
        The offending plant state.
    log : object
        The run's log, truncated after the last good sample.
    """

    def __init__(self, message: str, time: float, state, log=None):
        super().__init__(message)
        self.time = time
        self.state = state
        self.log = log


class RunInterrupted(KeyboardInterrupt):
    """A run stopped by SIGINT between two chunks of its loop.

    A ``KeyboardInterrupt``, so code that does not know it still stops; code that does can
    keep the partial log.

    Attributes
    ----------
    time : float
        Simulation time reached, s.
    log : object
        The run's log up to ``time``.
    """

    def __init__(self, message: str, time: float, log=None):
        super().__init__(message)
        self.time = time
        self.log = log
