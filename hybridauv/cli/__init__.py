"""cli stage of hybridauv.

The command line's parallelism is one process per core (``reproduce``, the studies); BLAS
threads on top of it only contend with those processes: a 1201 x 28 least-squares fit of a
metric took from 0.6 to 170 ms under that contention. So the CLI asks for one BLAS thread
per process, before numpy is first imported; a setting in the environment wins. (A program
that imports hybridauv as a library keeps its own threading.)
"""

import os

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")
