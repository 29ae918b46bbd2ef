"""Run logs: named signals in preallocated arrays, with units; written atomically (core/files.py)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.files import atomic_write
from ..core.state import CHANNEL_UNITS, CHANNELS

__all__ = ["STATE_COLUMNS", "STATE_UNITS", "SimulationLog", "CSV_BLOCK_ROWS", "nine_significant_digits"]

#: The first columns of every log, in order (SI, rad, NED).
STATE_COLUMNS = CHANNELS
STATE_UNITS = CHANNEL_UNITS


@dataclass(frozen=True)
class SimulationLog:
    """A run's samples: time ``t`` (n,) s and named signals (n,), each with a unit.

    ``signals`` keeps insertion order: the state columns first, then whatever the run logs
    (actuator states, commands, controller internals).
    """

    t: np.ndarray
    signals: dict[str, np.ndarray]
    units: dict[str, str]
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "t":
            return self.t
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"no signal '{name}' in this log; signals: {list(self.signals)}") from None

    def to_frame(self):
        """A pandas DataFrame with column ``t`` then the signals."""
        import pandas as pd

        data = {"t": self.t}
        data.update(self.signals)
        return pd.DataFrame(data)

    def write_csv(self, path: str | Path) -> Path:
        """Write the log as CSV (header ``t,x,y,z,...``; 9 significant digits), atomically.

        The values are rounded to 9 significant digits (:func:`nine_significant_digits`) and
        written by Arrow's CSV writer, which prints the shortest decimal that reads back to
        the same double: the digits of ``%.9g``, several times faster than formatting each
        number in Python. In blocks of rows, so a long log is not copied whole into one table.
        """
        import pyarrow as pa
        import pyarrow.csv as pa_csv

        names = ["t", *self.signals]
        columns = [self.t, *self.signals.values()]
        options = pa_csv.WriteOptions(include_header=False)

        def write(tmp):
            with open(tmp, "wb") as fh:
                fh.write((",".join(names) + "\n").encode())
                for start in range(0, len(self), CSV_BLOCK_ROWS):
                    # One (signals, rows) array: rounded in a few array operations, not one per column.
                    block = nine_significant_digits(np.stack([c[start:start + CSV_BLOCK_ROWS] for c in columns]))
                    pa_csv.write_csv(pa.table(dict(zip(names, block))), fh, options)

        return atomic_write(path, write)

    def write_parquet(self, path: str | Path) -> Path:
        """Write the log as Parquet with the units in the schema metadata, atomically.

        Built from the signal arrays directly (no DataFrame copy of the whole log).
        """
        import pyarrow as pa
        import pyarrow.parquet as pq

        data = {"t": self.t, **self.signals}
        units = {"t": "s", **self.units}
        table = pa.table({k: pa.array(np.asarray(v)) for k, v in data.items()},
                         metadata={b"hybridauv.units": repr(units).encode()})
        return atomic_write(path, lambda tmp: pq.write_table(table, tmp))


#: Rows per block of a CSV log (a block is one small table in memory).
CSV_BLOCK_ROWS = 20_000


def nine_significant_digits(values) -> np.ndarray:
    """``values`` (float64) rounded to 9 significant digits, as the nearest doubles.

    x = N 10^-k with N a 9-digit integer: N / 10^k (10^k exact for k <= 22) is the double
    nearest the decimal, so its shortest repr has at most 9 digits. Zeros, non-finite values
    and magnitudes beyond the exact powers of ten (|x| < 1e-14 or >= 1e31: round-off noise
    of a zero, mostly) pass unchanged: still exact, printed with up to 17 digits.
    """
    x = np.asarray(values, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        exponent = np.floor(np.log10(np.abs(x)))
        k = np.where(np.isfinite(exponent), 8.0 - exponent, 0.0)
        exact = np.abs(k) <= 22.0
        scale = 10.0 ** np.where(exact, np.abs(k), 0.0)
        rounded = np.where(k >= 0.0, np.round(x * scale) / scale, np.round(x / scale) * scale)
    return np.where(exact & np.isfinite(x), rounded, x)
