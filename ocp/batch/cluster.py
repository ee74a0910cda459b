"""The dask client a batch runs on: of a ``LocalCluster`` of
single-threaded worker processes, or of a running scheduler. dask is
imported here only when a batch runs."""

from __future__ import annotations

import contextlib
import os

from mrsolve.models.exceptions import MrsolveError

from .worker import WORKER_ENV

#: Waiting for a scheduler to answer, and for its workers to connect [s].
CONNECT_SECONDS = 30.0
#: dask settings of mrsolve's own LocalCluster, whose tasks are whole solves
#: of seconds: no statistical profiler sampling each worker's stack (every
#: 10 ms by default), no work stealing (the trials are queued largest first
#: and taken by whichever worker is free), and the event loops' watchdog and
#: the memory monitor at a slower pace: the cluster's own CPU use, which the
#: solves share the cores with, is mostly saved. A running scheduler keeps
#: the user's settings.
LOCAL_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.scheduler.work-stealing": False,
    "distributed.admin.tick.interval": "500ms",
    "distributed.worker.memory.monitor-interval": "1s",
}
#: Install hint when dask is missing.
DASK_MISSING = (
    'mrsolve batch needs dask.distributed: pip install "mrsolve[batch]" '
    '(or pip install "dask[distributed]")'
)


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _dask():
    try:
        from dask import distributed
    except ImportError:
        raise MrsolveError(DASK_MISSING) from None
    return distributed


@contextlib.contextmanager
def _client(workers: int | None, scheduler: str | None):
    """A dask Client: of a LocalCluster of `workers` single-threaded worker
    processes, or of the scheduler at `scheduler` (waiting for `workers`
    workers, default 1)."""
    distributed = _dask()
    import logging

    if scheduler is None:
        import dask

        with (
            dask.config.set(LOCAL_CONFIG),
            distributed.LocalCluster(
                n_workers=workers or _cpu_count(),
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
                silence_logs=logging.ERROR,
                env=dict(WORKER_ENV),
            ) as cluster,
            distributed.Client(cluster) as client,
        ):
            yield client
        return
    try:
        client = distributed.Client(scheduler, timeout=f"{CONNECT_SECONDS}s")
    except (OSError, TimeoutError, ValueError) as e:
        raise MrsolveError(
            f"--scheduler {scheduler}: cannot connect within {CONNECT_SECONDS:g} s ({e})"
        ) from None
    with client:
        try:
            client.wait_for_workers(workers or 1, timeout=CONNECT_SECONDS)
        except (TimeoutError, distributed.TimeoutError):
            raise MrsolveError(
                f"--scheduler {scheduler}: fewer than {workers or 1} worker(s) connected within "
                f"{CONNECT_SECONDS:g} s"
            ) from None
        yield client
