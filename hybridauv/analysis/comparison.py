"""A run against a recorded trajectory (a published model's output, sea-trial data).

The recorded trajectory is a CSV file with a header row. Columns: ``t`` (s), ``x``, ``y``
(m, NED) are required; ``z`` (m), ``phi``, ``theta``, ``psi`` (rad), ``u``, ``v``, ``w``
(m/s), ``p``, ``q``, ``r`` (rad/s) are optional; other columns are ignored. The run is
interpolated (linearly) onto the recorded times inside the run. *Mirroring* negates the
recorded y, phi, psi, v, p and r: a vehicle whose positive rudder turns the other way.

Measures: the largest position error (3-D if ``z`` is recorded, else horizontal) and its
share of the path length the recording runs; and the radius of the circle fitted to the
second half of each track (:func:`~hybridauv.analysis.maneuvers.fitted_circle_radius`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.errors import ConfigError
from .maneuvers import fitted_circle_radius

__all__ = ["TRAJECTORY_COLUMNS", "REQUIRED_COLUMNS", "STRAIGHT_RADIUS_FACTOR", "MIRRORED_COLUMNS",
           "TrajectoryComparison", "read_trajectory_csv", "mirrored", "position_errors",
           "compare_trajectories", "describe"]

#: Columns a recorded trajectory may have, with their units.
TRAJECTORY_COLUMNS = {"t": "s", "x": "m", "y": "m", "z": "m", "phi": "rad", "theta": "rad", "psi": "rad",
                      "u": "m/s", "v": "m/s", "w": "m/s", "p": "rad/s", "q": "rad/s", "r": "rad/s"}
REQUIRED_COLUMNS = ("t", "x", "y")
#: A fitted radius beyond this many path lengths is reported as a straight track.
STRAIGHT_RADIUS_FACTOR = 100.0
#: Columns that change sign in the mirror image about the x-z plane.
MIRRORED_COLUMNS = ("y", "phi", "psi", "v", "p", "r")


@dataclass(frozen=True)
class TrajectoryComparison:
    """A run against a recorded trajectory (SI)."""

    max_position_error: float  # m
    time_of_max_error: float  # s
    path_length: float  # m, run by the recording over the compared times
    turn_radius_reference: float  # m, circle fitted to the second half of the recorded track
    turn_radius_run: float  # m, the same for the run
    duration: float  # s compared
    samples: int
    max_state_errors: dict  # column -> largest |run - recording| (its units)

    @property
    def error_share(self) -> float:
        """The largest position error as a fraction of the path length (NaN for no path)."""
        return self.max_position_error / self.path_length if self.path_length > 0 else float("nan")

    def radius_label(self, radius: float) -> str:
        """A fitted radius as text: "straight" beyond STRAIGHT_RADIUS_FACTOR path lengths."""
        return "straight" if not radius < STRAIGHT_RADIUS_FACTOR * self.path_length else f"{radius:.2f} m"

    def summary(self) -> str:
        """One line: error, share of the path, both radii."""
        radius = self.radius_label
        return (f"compare: max position error {self.max_position_error:.4g} m = {100 * self.error_share:.4g} % "
                f"of the {self.path_length:.2f} m path run; turn radius {radius(self.turn_radius_run)} (run) vs "
                f"{radius(self.turn_radius_reference)} (reference)")


def read_trajectory_csv(path: str | Path) -> dict[str, np.ndarray]:
    """The known columns of a recorded trajectory (see the module doc); errors name the file."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such file")
    try:
        with path.open() as fh:
            header = [c.strip() for c in fh.readline().strip().split(",")]
            has_rows = any(line.strip() for line in fh)
        if not has_rows:  # numpy would only warn ("input contained no data")
            raise ConfigError(f"{path}: no data rows (a header row and at least two rows of numbers are needed)")
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: not a CSV table of numbers with one header row: {err}") from None
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise ConfigError(f"{path}: columns {missing} are missing (required: {list(REQUIRED_COLUMNS)}; "
                          f"optional: {[c for c in TRAJECTORY_COLUMNS if c not in REQUIRED_COLUMNS]})")
    if data.shape[1] != len(header):
        raise ConfigError(f"{path}: {data.shape[1]} values per row but {len(header)} column names")
    out = {c: data[:, header.index(c)].copy() for c in TRAJECTORY_COLUMNS if c in header}
    if not np.all(np.isfinite(data[:, [header.index(c) for c in out]])):
        raise ConfigError(f"{path}: non-finite values")
    if out["t"].size < 2 or np.any(np.diff(out["t"]) <= 0):
        raise ConfigError(f"{path}: column t must increase (at least two rows)")
    return out


def mirrored(recording: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The recording's mirror image about the x-z plane (y, phi, psi, v, p, r negated)."""
    return {c: (-a if c in MIRRORED_COLUMNS else a) for c, a in recording.items()}


def position_errors(run: dict[str, np.ndarray], recording: dict[str, np.ndarray]):
    """(t, run at t, recording at t, position error at t (m)) at the recorded times ``t``
    inside the run: 3-D if ``z`` is recorded, else horizontal."""
    t_run = np.asarray(run["t"], dtype=float)
    inside = (recording["t"] >= t_run[0] - 1e-9) & (recording["t"] <= t_run[-1] + 1e-9)
    t = recording["t"][inside]
    at = {c: np.interp(t, t_run, run[c]) for c in recording if c != "t"}
    ref = {c: a[inside] for c, a in recording.items()}
    diff = np.stack([at[c] - ref[c] for c in ("x", "y", "z") if c in ref])
    return t, at, ref, np.sqrt(np.sum(diff**2, axis=0))


def compare_trajectories(run: dict[str, np.ndarray], recording: dict[str, np.ndarray]) -> TrajectoryComparison:
    """Compare a run (columns of :data:`TRAJECTORY_COLUMNS`, ``t`` included) with a recording.

    Only recorded times inside the run's time span are compared; at least 3 are needed.
    """
    t_run = np.asarray(run["t"], dtype=float)
    t_ref = recording["t"]
    inside = (t_ref >= t_run[0] - 1e-9) & (t_ref <= t_run[-1] + 1e-9)
    if np.count_nonzero(inside) < 3:
        raise ConfigError(f"the recording's times ({t_ref[0]:g} .. {t_ref[-1]:g} s) hardly overlap the run "
                          f"({t_run[0]:g} .. {t_run[-1]:g} s)")
    t, at, ref, dist = position_errors(run, recording)
    position = [c for c in ("x", "y", "z") if c in ref]
    k = int(np.argmax(dist))
    path = float(np.sum(np.sqrt(np.sum(np.diff(np.stack([ref[c] for c in position]), axis=1) ** 2, axis=0))))
    half = t >= t[0] + 0.5 * (t[-1] - t[0])
    states = {c: float(np.max(np.abs(at[c] - ref[c]))) for c in TRAJECTORY_COLUMNS if c in ref and c not in ("t", *position)}
    return TrajectoryComparison(
        max_position_error=float(dist[k]),
        time_of_max_error=float(t[k]),
        path_length=path,
        turn_radius_reference=fitted_circle_radius(ref["x"][half], ref["y"][half]),
        turn_radius_run=fitted_circle_radius(at["x"][half], at["y"][half]),
        duration=float(t[-1] - t[0]),
        samples=int(t.size),
        max_state_errors=states,
    )


def describe(comparison: TrajectoryComparison) -> list[str]:
    """Lines for a user: what was compared and the largest error of every recorded state."""
    c = comparison
    lines = [f"compared {c.samples} recorded samples over {c.duration:.2f} s",
             f"largest position error {c.max_position_error:.4g} m at t = {c.time_of_max_error:.2f} s"]
    for name, err in c.max_state_errors.items():
        unit = TRAJECTORY_COLUMNS[name]
        shown = f"{math.degrees(err):.4g} deg" if unit == "rad" else f"{err:.4g} {unit}"
        lines.append(f"  largest |{name} error| {shown}")
    return lines
