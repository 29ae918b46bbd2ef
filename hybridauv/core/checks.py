"""Checks of user-given numbers, durations, log sizes and output places.

One home for the rules every entry point applies before it computes anything: a duration
is finite, positive and a whole number of steps; a log fits in the memory limit; an
output folder is writable; figure formats exist. Each failure is a
:class:`~hybridauv.core.errors.ConfigError` whose one-line message names the option or
key (``what``), the value and the rule.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

from .errors import ConfigError

__all__ = ["LOG_MEMORY_LIMIT", "WHOLE_STEPS_TOLERANCE", "WHOLE_STEPS_RELATIVE_TOLERANCE", "MAX_STEPS",
           "FIGURE_FORMATS", "finite_number", "positive_number", "whole_steps", "check_log_memory",
           "check_formats", "LOCK_FILE", "lock_output_folder", "check_output_folder", "check_output_file",
           "distinct"]

#: Largest in-memory log a single run may allocate, bytes (1 GiB). A 24 h mission at the
#: default control period needs ~0.1 GiB; beyond the limit a run is refused up front with
#: the memory it would need (the log is kept whole in memory for metrics and figures).
LOG_MEMORY_LIMIT = 1 << 30

#: Tolerance of "a whole number of steps", in steps: absolute, plus relative to the count
#: (durations read from decimal text are not exact multiples in binary).
WHOLE_STEPS_TOLERANCE = 1e-6
WHOLE_STEPS_RELATIVE_TOLERANCE = 1e-9
#: More steps than this is no run (and beyond 2**53 a float no longer counts them exactly).
MAX_STEPS = 1e15

#: Figure formats accepted by ``--formats`` (matplotlib writers that need no extra package).
FIGURE_FORMATS = ("png", "svg", "pdf", "eps", "ps")


def _shown(value) -> str:
    return f"{value:g}" if isinstance(value, (int, float)) and not isinstance(value, bool) else repr(value)


def finite_number(value, what: str) -> float:
    """``value`` as a float; a NaN, an infinity or a non-number is refused."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{what} {_shown(value)}: not a number") from None
    if not math.isfinite(number):
        raise ConfigError(f"{what} {_shown(value)}: must be a finite number")
    return number


def positive_number(value, what: str, maximum: float | None = None) -> float:
    """A finite number > 0 (and <= ``maximum`` if given)."""
    number = finite_number(value, what)
    if not number > 0.0:
        raise ConfigError(f"{what} {_shown(value)}: must be > 0")
    if maximum is not None and number > maximum:
        raise ConfigError(f"{what} {_shown(value)}: must be <= {maximum:g}")
    return number


def whole_steps(duration: float, step: float, what: str, step_what: str) -> int:
    """The number of ``step`` s in ``duration`` s, refused unless whole and >= 1.

    ``what`` names the duration (``--duration``), ``step_what`` the step (``control
    period 0.5 s of msc_oid1.toml``).
    """
    duration = positive_number(duration, what)
    ratio = duration / step
    if not ratio <= MAX_STEPS:
        raise ConfigError(f"{what} = {duration:g} s: too long ({ratio:.3g} steps of {step:g} s, more than "
                          f"{MAX_STEPS:g})")
    n = round(ratio)
    if n < 1:
        raise ConfigError(f"{what} = {duration:g} s: shorter than one {step:g} s step ({step_what})")
    if abs(ratio - n) > WHOLE_STEPS_TOLERANCE + WHOLE_STEPS_RELATIVE_TOLERANCE * ratio:
        lower, upper = max(1, math.floor(ratio)) * step, math.ceil(ratio) * step
        hint = f"{upper:g} s" if lower == upper or math.floor(ratio) < 1 else f"{lower:g} or {upper:g} s"
        raise ConfigError(f"{what} = {duration:g} s: not a whole number of {step:g} s steps ({step_what}); "
                          f"use e.g. {hint}")
    return int(n)


def check_log_memory(n_bytes: float, what: str, limit: int = LOG_MEMORY_LIMIT) -> None:
    """Refuse a run whose log would need more than ``limit`` bytes (before allocating it)."""
    if n_bytes > limit:
        raise ConfigError(f"{what}: the log would need {n_bytes / 2**30:.3g} GiB of memory, more than the "
                          f"limit of {limit / 2**30:.3g} GiB; shorten the duration or log less often "
                          f"(scenario.sample_dt)")


def check_formats(formats: str | tuple[str, ...], what: str = "--formats") -> tuple[str, ...]:
    """Comma-separated figure formats, each one of :data:`FIGURE_FORMATS`, no repeats."""
    items = formats.split(",") if isinstance(formats, str) else list(formats)
    names = tuple(f.strip().lower() for f in items if f.strip())
    bad = [f for f in names if f not in FIGURE_FORMATS]
    if bad:
        raise ConfigError(f"{what} {','.join(items)}: unknown format {bad}; allowed: {', '.join(FIGURE_FORMATS)}")
    if len(set(names)) != len(names):
        raise ConfigError(f"{what} {','.join(items)}: a format is repeated")
    return names


#: The lock file of an output folder (see :func:`lock_output_folder`).
LOCK_FILE = ".hybridauv.lock"
_HELD_LOCKS: dict[str, int] = {}  # folder -> fd: the folders this process writes (held until it exits)


def lock_output_folder(folder: Path, what: str = "--out") -> None:
    """One command at a time writes into ``folder``: an exclusive ``flock`` on its
    ``.hybridauv.lock``, held until this process exits (however it ends: the kernel drops
    the lock of a killed process, so a stale lock file never blocks). A second process
    gets a ConfigError naming the first one's pid."""
    import fcntl

    key = str(folder.resolve())
    if key in _HELD_LOCKS:
        return
    path = folder / LOCK_FILE
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
        os.close(fd)
        raise ConfigError(f"{what} {folder}: another hybridauv command (pid {holder}) is writing there; wait for it "
                          f"to finish or give another {what}") from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    _HELD_LOCKS[key] = fd


def check_output_folder(folder: str | Path, what: str = "--out") -> Path:
    """Create ``folder`` (and parents) and prove a file can be written there, before any work."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"{what} {folder}: exists and is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".hybridauv-write-check.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise ConfigError(f"{what} {folder}: cannot write there ({err.strerror or err})") from None
    return folder


def check_output_file(path: str | Path, what: str = "--out") -> Path:
    """The folder of an output file is writable (see :func:`check_output_folder`)."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{what} {path}: is a folder; give a file name")
    check_output_folder(path.parent if str(path.parent) else Path("."), what)
    return path


def distinct(names: list[str], what: str) -> list[str]:
    """``names`` with no repeats (a repeat would silently run or keep one of them)."""
    seen, repeated = set(), []
    for n in names:
        if n in seen and n not in repeated:
            repeated.append(n)
        seen.add(n)
    if repeated:
        raise ConfigError(f"{what}: {', '.join(repeated)} given more than once")
    return names
