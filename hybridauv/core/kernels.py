"""The decorator of hot, allocation-free kernels.

``hot_kernel`` is ``numba.njit(cache=True)`` with Numba's reference counting switched off
(``_nrt=False``). Reference counting of the arrays held in parameter tuples dominated the
plant step (about 5x the arithmetic: measured in ``benchmarks/bench_plant.py``); a kernel
under this decorator must therefore never allocate an array (scratch space is passed in),
which Numba enforces by failing to compile one that does. The kernels also use the
fast-math flags in :data:`FAST_MATH` (about 15 % off the oid1 plant step); results stay
deterministic across processes, and agree with the plain-numpy reference to 1e-9.
"""

from __future__ import annotations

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
