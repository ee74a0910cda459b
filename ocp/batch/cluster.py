"""The dask client a batch runs on: of a ``LocalCluster`` of
single-threaded worker processes, or of a running scheduler. dask is
imported here only when a batch runs."""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import threading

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


@contextlib.contextmanager
def _workers_immune_to_ctrl_c():
    """While starting a LocalCluster: SIGINT blocked in this thread, so in
    the dask threads started meanwhile and in the worker processes those
    spawn (a signal mask is inherited by threads, and across fork and exec);
    this process stops them when interrupted. Ctrl-C at a terminal signals
    the whole process group: without this each worker process printed its
    KeyboardInterrupt traceback beside this one's "interrupted". A Ctrl-C
    while the cluster starts is held back until it has started (an
    interrupted start left a cluster that dask's exit handler failed to
    close, with tracebacks), then raised."""
    if not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not (
        threading.main_thread()
    ):
        yield
        return
    from multiprocessing import resource_tracker

    caught = []
    previous = signal.signal(signal.SIGINT, lambda *_: caught.append(True))
    try:
        # Started later, the tracker would unblock SIGINT in the thread
        # starting it (CPython's ensure_running).
        resource_tracker.ensure_running()
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # runs the handler
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        raise KeyboardInterrupt


def _dask():
    try:
        from dask import distributed
    except ImportError:
        raise MrsolveError(DASK_MISSING) from None
    return distributed


@contextlib.contextmanager
def _muted_logs():
    """A function that mutes dask's and tornado's logs in this process until
    the context exits (then their levels are restored)."""
    loggers = [logging.getLogger(name) for name in ("distributed", "tornado")]
    levels = [lg.level for lg in loggers]

    def mute() -> None:
        for lg in loggers:
            lg.setLevel(logging.CRITICAL + 1)

    try:
        yield mute
    finally:
        for lg, level in zip(loggers, levels, strict=True):
            lg.setLevel(level)


def _local_client(stack: contextlib.ExitStack, workers: int | None):
    """A Client of a new LocalCluster of `workers` processes, closed with `stack`."""
    distributed = _dask()
    import dask

    stack.enter_context(dask.config.set(LOCAL_CONFIG))
    with _workers_immune_to_ctrl_c():
        cluster = stack.enter_context(
            distributed.LocalCluster(
                n_workers=workers or _cpu_count(),
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                # No dashboard, and the scheduler's HTTP server (health,
                # metrics) on a free port: dask's default, 8787, may be taken
                # (by another cluster), which dask reported on stderr.
                dashboard_address="127.0.0.1:0",
                scheduler_kwargs={"dashboard": False},
                # dask's errors here are of its own connections (a worker's
                # heartbeat to a scheduler that closed first, when a batch
                # stops); a trial's errors are its row's, a lost worker's
                # task fails its trial.
                silence_logs=logging.CRITICAL,
                env=dict(WORKER_ENV),
            )
        )
        return stack.enter_context(distributed.Client(cluster))


def _scheduler_client(stack: contextlib.ExitStack, scheduler: str, workers: int | None):
    """A Client of the scheduler at `scheduler` once `workers` workers (default
    1) are connected, closed with `stack`."""
    distributed = _dask()
    try:
        client = distributed.Client(scheduler, timeout=f"{CONNECT_SECONDS}s")
    except ValueError as e:  # before connecting: "missing port number", "unknown scheme"
        raise MrsolveError(
            f"--scheduler {scheduler}: a malformed address ({e}); expected tcp://HOST:PORT"
        ) from None
    except (OSError, TimeoutError) as e:  # dask's message says how long it tried
        raise MrsolveError(f"--scheduler {scheduler}: cannot connect ({e})") from None
    stack.enter_context(client)
    try:
        client.wait_for_workers(workers or 1, timeout=CONNECT_SECONDS)
    except (TimeoutError, distributed.TimeoutError):
        raise MrsolveError(
            f"--scheduler {scheduler}: fewer than {workers or 1} worker(s) connected within "
            f"{CONNECT_SECONDS:g} s"
        ) from None
    return client


@contextlib.contextmanager
def _client(workers: int | None, scheduler: str | None):
    """A dask Client: of a LocalCluster of `workers` single-threaded worker
    processes, or of the scheduler at `scheduler` (waiting for `workers`
    workers, default 1). Interrupted, it closes without dask's log lines
    (of connections it closes, of a dask bug when a wait is interrupted:
    ``NameError: cannot access free variable 'future'``)."""
    with contextlib.ExitStack() as stack:
        mute = stack.enter_context(_muted_logs())
        try:
            if scheduler is None:
                yield _local_client(stack, workers)
            else:
                yield _scheduler_client(stack, scheduler, workers)
        except KeyboardInterrupt:
            mute()
            raise
