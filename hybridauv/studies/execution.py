"""Where a study's batches run: in this process, or on Dask distributed.

An executor has ``n_workers`` and ``map_unordered(fn, shared, jobs)``, which calls
``fn(shared, *job)`` for every job and yields ``(job, result)`` as results arrive (the
result is the exception if the call failed). ``shared`` (the study) is sent to each
worker once.

* :class:`SerialExecutor`: one batch after the other in this process (``--workers 0``;
  debugging and the benchmark's overhead baseline).
* :class:`DaskExecutor`: one Dask task per batch on a ``distributed.Client``. By default
  :func:`open_executor` starts an embedded ``LocalCluster`` sized to the machine (one
  worker process per core, one thread each: the kernels are single-threaded and hold
  the GIL); with ``scheduler=ADDRESS`` it connects to an existing cluster, and an
  unreachable address, a server that is not a Dask scheduler, or a cluster without
  workers is a :class:`~hybridauv.core.errors.ClusterUnreachable` after a short timeout
  (5 s), before any run.

Every Dask worker compiles (or loads from Numba's cache) the kernels once, when it
joins, through the :class:`WarmupPlugin` worker plugin.
"""

from __future__ import annotations

import logging
import os
import warnings
from contextlib import contextmanager

from ..core.errors import ClusterUnreachable, ConfigError
from ..core.interrupts import deliver_deferred

__all__ = ["DEFAULT_CONNECT_TIMEOUT", "INTERRUPTED_WORKER_GRACE", "SerialExecutor", "WarmupPlugin", "DaskExecutor",
           "connect", "local_cluster", "stop_workers_now", "open_executor"]

#: Seconds to wait for a scheduler (and for its first worker) before giving up.
DEFAULT_CONNECT_TIMEOUT = 5.0


class SerialExecutor:
    """Runs the jobs one after the other in this process."""

    n_workers = 1
    description = "in-process (no Dask)"

    def map_unordered(self, fn, shared, jobs):
        for job in jobs:
            deliver_deferred()  # a Ctrl-C that landed in a finaliser stops here
            try:
                out = fn(shared, *job)
            except Exception as err:  # recorded by the caller, does not stop the study
                out = err
            yield job, out


def _warmup_worker(vehicle_name: str = "oid1") -> float:
    import time

    from ..simulation.warmup import warmup

    t0 = time.perf_counter()
    warmup(vehicle_name)
    import pandas  # noqa: F401  (a batch builds a DataFrame: import it before the first task)

    from ..analysis import report  # noqa: F401
    return time.perf_counter() - t0


try:  # the plugin base class lives in distributed; the serial executor does not need it
    from distributed.diagnostics.plugin import WorkerPlugin as _WorkerPluginBase
except ImportError:  # pragma: no cover - distributed is a dependency
    _WorkerPluginBase = object


class WarmupPlugin(_WorkerPluginBase):
    """Compile the hot kernels once on every worker, when it starts (or joins later)."""

    name = "hybridauv-warmup"

    def setup(self, worker):
        worker.hybridauv_warmup_seconds = _warmup_worker()


class DaskExecutor:
    """One Dask task per job on ``client``."""

    def __init__(self, client, description: str = "dask"):
        self.client = client
        self.description = description
        #: a Ctrl-C stopped a :meth:`map_unordered` (its caller may go on, e.g. to write what
        #: came back): :func:`open_executor` then stops the workers at once
        self.interrupted = False

    @property
    def n_workers(self) -> int:
        return max(1, len(self.client.scheduler_info().get("workers", {})))

    def map_unordered(self, fn, shared, jobs):
        from distributed import as_completed

        jobs = list(jobs)
        if not jobs:
            return
        shared_future = self.client.scatter(shared, broadcast=True, hash=False)
        futures = {self.client.submit(fn, shared_future, *job, pure=False): job for job in jobs}
        try:
            for fut in as_completed(list(futures)):
                job = futures.pop(fut)
                try:
                    out = fut.result()
                except Exception as err:  # a lost worker after retries, a pickling failure...
                    out = err
                fut.release()
                # A Future's __del__ runs here and at every step: a Ctrl-C that landed in one
                # was deferred (core/interrupts.py, NotInFinalisers) and stops the study now.
                deliver_deferred()
                yield job, out
        except KeyboardInterrupt:
            self.interrupted = True
            raise
        finally:
            for fut in futures:
                fut.cancel()
            shared_future.release()


def _identify(address: str, timeout: float) -> dict:
    """The ``identity`` reply of the server at ``address``, within ``timeout`` s in all.

    ``distributed.Client`` bounds the TCP connect but not the handshake that follows: a
    server that accepts the connection and never answers (an HTTP server, the dashboard
    port) would hang it. Every step here is bounded by the remaining time.
    """
    import asyncio
    import time

    from distributed.comm import connect as comm_connect

    async def ask():
        deadline = time.monotonic() + timeout
        left = lambda: max(0.01, deadline - time.monotonic())  # noqa: E731
        comm = await asyncio.wait_for(comm_connect(address, timeout=left()), left())
        try:
            await asyncio.wait_for(comm.write({"op": "identity"}), left())
            return await asyncio.wait_for(comm.read(), left())
        finally:
            comm.abort()

    return asyncio.run(ask())


def connect(scheduler: str, timeout: float | None = None):
    """A client of the cluster at ``scheduler``, or :class:`ClusterUnreachable` within ``timeout``.

    The address is first asked who it is (bounded in time): a server that is not a Dask
    scheduler is named as such instead of hanging the client.
    """
    import time

    from distributed import Client

    timeout = DEFAULT_CONNECT_TIMEOUT if timeout is None else timeout
    start = time.monotonic()
    hint = "check the address (e.g. tcp://host:8786) and that the scheduler is running"
    try:
        identity = _identify(scheduler, timeout)
    except (OSError, TimeoutError, ValueError, TypeError) as err:
        what = "it did not complete the Dask handshake" if isinstance(err, TimeoutError) else f"{type(err).__name__}: {err}"
        raise ClusterUnreachable(f"--scheduler {scheduler}: no Dask scheduler answered within {timeout:g} s "
                                 f"({what}); {hint}") from None
    except Exception as err:  # a server speaking another protocol makes the decoder fail
        raise ClusterUnreachable(f"--scheduler {scheduler}: not a Dask scheduler (its reply could not be read: "
                                 f"{type(err).__name__}); {hint}") from None
    if not isinstance(identity, dict) or identity.get("type") != "Scheduler":
        kind = identity.get("type") if isinstance(identity, dict) else type(identity).__name__
        raise ClusterUnreachable(f"--scheduler {scheduler}: answers as {kind!r}, not as a Dask scheduler; {hint}")
    left = max(1.0, timeout - (time.monotonic() - start))
    try:
        client = Client(scheduler, timeout=left)
    except (OSError, TimeoutError, ValueError) as err:
        raise ClusterUnreachable(f"--scheduler {scheduler}: cannot reach a Dask scheduler within {timeout:g} s "
                                 f"({type(err).__name__}: {err}); {hint}") from None
    try:
        client.wait_for_workers(1, timeout=timeout)
    except (TimeoutError, OSError) as err:
        client.close()
        raise ClusterUnreachable(f"--scheduler {scheduler}: the scheduler has no worker after {timeout:g} s "
                                 f"({type(err).__name__}); start workers with `dask worker {scheduler}`") from None
    return client


#: The warning filter given to this process's multiprocessing resource tracker: when the CLI
#: exits at once on Ctrl-C (the cluster not closed, cli/common.py), the tracker unlinks the
#: workers' semaphores itself and warns of them, which tells a user nothing to act on.
_QUIET_TRACKER_WARNINGS = "ignore::UserWarning:multiprocessing.resource_tracker"


def _start_quiet_resource_tracker() -> None:
    """Start the resource tracker (if it is not running yet) with :data:`_QUIET_TRACKER_WARNINGS`.

    The tracker is a process of its own and takes its warning filters from the environment
    when it starts, so the variable is set for that start only and restored at once.
    """
    from multiprocessing import resource_tracker

    before = os.environ.get("PYTHONWARNINGS")
    os.environ["PYTHONWARNINGS"] = f"{before},{_QUIET_TRACKER_WARNINGS}" if before else _QUIET_TRACKER_WARNINGS
    try:
        resource_tracker.ensure_running()
    finally:
        if before is None:
            del os.environ["PYTHONWARNINGS"]
        else:
            os.environ["PYTHONWARNINGS"] = before


def local_cluster(workers: int):
    """An embedded LocalCluster: ``workers`` processes, one thread each, no dashboard.

    Its processes log only CRITICAL messages: after a Ctrl-C the CLI exits at once, and a
    worker still in a kernel chunk then finds its scheduler gone and would log the lost
    heartbeat as an ERROR with a traceback. A failed task still reaches the study through its
    future.
    """
    from distributed import LocalCluster

    if workers < 1:
        raise ConfigError(f"--workers {workers}: must be >= 1 (or 0 for no Dask)")
    _start_quiet_resource_tracker()
    with warnings.catch_warnings():  # a second cluster on the machine finds the HTTP port taken: harmless
        warnings.filterwarnings("ignore", message="Port .* is already in use")
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                            silence_logs=logging.CRITICAL)


@contextmanager
def open_executor(workers: int | None = None, scheduler: str | None = None,
                  timeout: float | None = None, warm: bool = True):
    """The executor for ``--workers`` / ``--scheduler`` (module doc); closes what it opened.

    ``workers`` None: one worker per core; 0: no Dask (:class:`SerialExecutor`).
    ``timeout`` (s) for reaching a scheduler: default :data:`DEFAULT_CONNECT_TIMEOUT`.
    """
    timeout = DEFAULT_CONNECT_TIMEOUT if timeout is None else timeout
    if scheduler and workers is not None:
        raise ConfigError("give --workers (an embedded cluster) or --scheduler (an existing one), not both")
    if workers == 0:
        if warm:
            _warmup_worker()
        yield SerialExecutor()
        return
    if scheduler:
        client = connect(scheduler, timeout)
        try:
            if warm:
                client.register_plugin(WarmupPlugin())
            yield DaskExecutor(client, f"Dask cluster at {scheduler}")
        finally:
            client.close()
        return
    from distributed import Client

    from .montecarlo import cpu_count

    n = workers if workers is not None else cpu_count()
    cluster = local_cluster(n)
    executor, interrupted = None, False
    try:
        client = Client(cluster)
        try:
            if warm:
                client.register_plugin(WarmupPlugin())
            executor = DaskExecutor(client, f"local Dask cluster, {n} worker process(es)")
            yield executor
        finally:
            client.close()
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        if interrupted or (executor is not None and executor.interrupted):
            stop_workers_now(cluster)
        cluster.close()


#: Seconds a worker of an interrupted study gets to stop before its process is killed.
INTERRUPTED_WORKER_GRACE = 0.5


def stop_workers_now(cluster, grace: float = INTERRUPTED_WORKER_GRACE) -> None:
    """Stop the worker processes of the local ``cluster`` within ~``grace`` s (Ctrl-C).

    A closing cluster asks each worker to stop and gives it 4 s (0.8 of its nanny's 5 s
    default) before it kills the process: a worker in a kernel does not answer until its task
    ends, so a Ctrl-C took 4.2 s to stop ``montecarlo``. Its nannies are closed with ``grace``
    instead; what the workers were running is lost either way (a study keeps only what came
    back).
    """
    import asyncio

    nannies = list(cluster.workers.values())

    async def close_all():  # close, not kill: a nanny whose worker was killed starts a new one
        await asyncio.gather(*(w.close(timeout=grace) for w in nannies), return_exceptions=True)

    try:
        cluster.sync(close_all)
    except Exception:  # a worker already gone: the close that follows deals with the rest
        pass
