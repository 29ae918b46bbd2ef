"""The decorator of hot, allocation-free kernels.

``hot_kernel`` is ``numba.njit(cache=True)`` with Numba's reference counting switched off
(``_nrt=False``). Reference counting of the arrays held in parameter tuples dominated the
plant step (about 5x the arithmetic: measured in ``benchmarks/bench_plant.py``); a kernel
under this decorator must therefore never allocate an array (scratch space is passed in),
which Numba enforces by failing to compile one that does. The kernels also use the
fast-math flags in :data:`FAST_MATH` (about 15 % off the oid1 plant step); results stay
deterministic across processes, and agree with the plain-numpy reference to 1e-9.

Literal counters: a counter started as ``n = 0`` and counted up in a loop is typed
``Literal[int](0)`` until Numba's type inference has reached the loop, and a kernel it is
passed to meanwhile gets compiled for that literal too, a specialisation that is never run
(the same for a module constant passed where other calls pass a variable). Such counters
start as ``np.int64(0)`` (and such constants are passed as ``np.int64(FLAG)``):
``python benchmarks/bench_compile.py --profile`` counts each kernel's specialisations.
"""

from __future__ import annotations

import os

from numba import njit

__all__ = ["FAST_MATH", "hot_kernel"]

#: LLVM fast-math flags of hot kernels: contraction (FMA), reciprocal and signed-zero
#: relaxations. Not 'reassoc': a reassociated (vectorised) reduction depends on the arrays'
#: memory alignment, so two processes would disagree in the last bits (a Dask study must
#: give the same table on any number of workers). Not 'nnan'/'ninf': the divergence checks
#: rely on isfinite.
FAST_MATH = frozenset({"contract", "arcp", "nsz"})


def hot_kernel(fn):
    """Compile ``fn`` as a cached, allocation-free nopython kernel (see module doc)."""
    return njit(cache=True, _nrt=False, fastmath=set(FAST_MATH))(fn)


def _serialise_cache_saves() -> None:
    """Make Numba's on-disk cache safe for several processes compiling into it at once.

    Numba's save of a new specialisation (``IndexDataCacheFile.save``) reads the function's
    index, picks the first free data file number, then writes the index and the data file,
    each atomically but not together: two processes saving two signatures of one function at
    once both pick number 1, and the index can end up naming one signature's machine code
    for the other's (numba issues 4807 and 10128, open: segfaults or wrong code on the next
    load). Our processes do that: `make test`'s pytest-xdist workers and its realtime step,
    reproduce's forked workers and a Dask study's workers all share ``NUMBA_CACHE_DIR``. An exclusive ``flock`` on a lock file beside the index,
    around the whole save, makes the read-pick-write one step per process. Loads need no
    lock: a data file is only ever rewritten by a save of its own key.
    """
    import fcntl

    from numba.core import caching

    save = caching.IndexDataCacheFile.save
    if getattr(save, "serialised", False):
        return

    def locked_save(self, key, data):
        os.makedirs(self._cache_path, exist_ok=True)
        with open(self._index_path + ".lock", "ab") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
            save(self, key, data)

    locked_save.serialised = True
    caching.IndexDataCacheFile.save = locked_save


_serialise_cache_saves()
