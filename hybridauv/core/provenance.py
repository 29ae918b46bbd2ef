"""Which version of the code and data a stored result was computed with.

A study too long to rerun on every reproduction (the sensitivity study) is stored with the
fingerprint of the sources it ran on; a later reader compares it with the fingerprint of
its own sources and says whether the stored result is current or from an earlier version.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

__all__ = ["PACKAGE", "FINGERPRINTED", "STORED_RESULTS", "source_fingerprint"]

PACKAGE = Path(__file__).resolve().parent.parent
#: What decides a simulated result: the code and every data file (vehicles, controllers,
#: scenarios, the readings and the vehicle family under studies/data). Only the stored
#: results' own folders are left out, or storing one would change it.
FINGERPRINTED = ("*.py", "*.toml", "*.csv")
STORED_RESULTS = ("studies/data/sensitivity", "studies/data/robustness")


def _stored_result(relative: str) -> bool:
    return any(relative == folder or relative.startswith(folder + "/") for folder in STORED_RESULTS)


def source_fingerprint(root: Path = PACKAGE) -> str:
    """SHA-256 (first 16 hex digits) of every source and data file under ``root``, by
    relative path and content; independent of file times and of the machine."""
    digest = hashlib.sha256()
    files = sorted({p for pattern in FINGERPRINTED for p in root.rglob(pattern)
                    if not _stored_result(p.relative_to(root).as_posix()) and "__pycache__" not in p.parts})
    for path in files:
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]
