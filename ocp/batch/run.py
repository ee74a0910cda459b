"""A batch run (:func:`run_batch`): the trials that need no work, the
others submitted to the client and each result taken in as it finishes."""

from __future__ import annotations

import contextlib
import queue
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from mrsolve.models.exceptions import OptionError
from mrsolve.models.files import ensure_folder

from ..output import is_output_folder
from .cluster import _client, _dask
from .folder import (
    _check_out,
    _cleared,
    _locked,
    _remove_leftovers,
    _store,
    _Summary,
    completed_row,
)
from .order import _largest_first
from .progress import BatchStatus, ProgressBar
from .rows import TrialRow, _one_line
from .trials import InvalidTrial, Trial, make_trials
from .worker import solve_trial

#: The progress is refreshed this often while no trial finishes [s].
TICK_SECONDS = 1.0


@dataclass(frozen=True)
class BatchReport:
    """What a batch did.

    Attributes:
        folder: Its output folder.
        rows: One per trial, in the batch's order (finished ones only when
            interrupted).
        seconds: Wall time [s].
        workers: Worker processes it ran on.
    """

    folder: Path
    rows: tuple[TrialRow, ...]
    seconds: float
    workers: int

    @property
    def ok(self) -> int:
        return sum(r.status == "ok" for r in self.rows)

    @property
    def failed(self) -> int:
        return sum(r.status != "ok" for r in self.rows)

    @property
    def reused(self) -> int:
        return sum(r.reused for r in self.rows)

    def row(self, name: str) -> TrialRow:
        return next(r for r in self.rows if r.trial == name)


def _failed(name: str, error: str) -> TrialRow:
    return TrialRow(trial=name, status="failed", error=_one_line(error))


def _as_trials(trials, defaults) -> list[Trial | InvalidTrial]:
    out = []
    for t in trials:
        out += make_trials([t], defaults) if isinstance(t, Mapping) else [t]
    names = [t.name for t in out]
    if len(set(names)) != len(names):
        raise OptionError("trials", names, "trials of distinct names")
    return out


def _first_rows(folder: Path, trials, force: bool) -> tuple[dict[str, TrialRow], list[Trial]]:
    """Rows of the trials that need no work (invalid, complete already, a
    foreign folder in the way) and the trials to solve."""
    rows, todo = {}, []
    for t in trials:
        if isinstance(t, InvalidTrial):
            rows[t.name] = _failed(t.name, t.error)
            continue
        done = None if force else completed_row(folder, t)
        target = folder / t.name
        if done is not None:
            rows[t.name] = done
        elif target.exists() and any(target.iterdir()) and not is_output_folder(target):
            rows[t.name] = _failed(t.name, f"{target} holds other files than mrsolve results")
        else:
            todo.append(t)
    return rows, todo


class _Run:
    """The rows of a running batch, its summary files and its progress."""

    def __init__(self, folder, names, rows, summary, show):
        self.folder, self.names, self.rows = folder, names, rows
        self.summary, self.show = summary, show
        self.started = summary.clock
        self.begun: float | None = None
        self.ran = 0

    def add(self, row: TrialRow) -> None:
        self.rows[row.trial] = row
        self.ran += 1
        self.summary.write(self.rows, complete=len(self.rows) == len(self.names))

    def report(self, finished=(), running: int = 0, queued: int = 0) -> None:
        if self.show is None:
            return
        rows = self.rows.values()
        remaining = None
        if self.begun is not None and self.ran:
            remaining = (running + queued) * (time.perf_counter() - self.begun) / self.ran
        self.show(
            BatchStatus(
                total=len(self.names),
                ok=sum(r.status == "ok" for r in rows),
                failed=sum(r.status != "ok" for r in rows),
                reused=sum(r.reused for r in rows),
                running=running,
                queued=queued,
                elapsed=time.perf_counter() - self.started,
                remaining=remaining,
                finished=tuple(finished),
                complete=len(self.rows) == len(self.names),
            )
        )


def run_batch(
    trials: Sequence[Trial | InvalidTrial | Mapping],
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    force: bool = False,
    progress: Callable[[BatchStatus], None] | bool = True,
    defaults: Mapping | None = None,
) -> BatchReport:
    """Solve `trials` in parallel and write their results under `out`.

    Args:
        trials: :class:`~.trials.Trial` and :class:`~.trials.InvalidTrial`
            objects (from :func:`~.trials.read_trials` or
            :func:`~.trials.make_trials`), or mappings of trial keys (made
            into trials over `defaults`).
        out: The batch's folder: ``out/<trial>/`` per trial,
            ``out/summary.csv`` and ``out/summary.json``.
        workers: Worker processes of the LocalCluster (default: one per
            core); with `scheduler`, the workers to wait for (default 1).
        scheduler: Address of a running dask scheduler (``tcp://host:port``)
            whose workers solve, instead of a LocalCluster.
        force: Redo trials whose results are complete already.
        progress: A callable given a :class:`~.progress.BatchStatus`
            whenever a trial finishes and every second; True: a
            :class:`~.progress.ProgressBar` on stdout; False: none.

    The local workers are spawned processes: a script calling this must do
    so under ``if __name__ == "__main__":``.

    Raises:
        DataFileError: `out` is a file or a folder of something else, or
            another batch writes it; or the trials cannot make a batch.
        MrsolveError: dask is not installed, or the scheduler cannot be
            reached.
    """
    started = time.perf_counter()
    trials = _as_trials(trials, defaults)
    if workers is not None and (int(workers) != workers or workers < 1):
        raise OptionError("workers", workers, "a number of worker processes >= 1")
    show = ProgressBar() if progress is True else (progress or None)
    _dask()
    target = _check_out(Path(out))
    names = [t.name for t in trials]
    with contextlib.ExitStack() as stack:
        # The cluster first: a scheduler that cannot be reached leaves
        # nothing written (no folder, lock or summary; an earlier batch's
        # untouched). A batch with nothing to solve needs none.
        client = None
        if _first_rows(target, trials, force)[1]:
            client = stack.enter_context(_client(workers, scheduler))
        folder = ensure_folder(target)
        stack.enter_context(_locked(folder))
        _remove_leftovers(folder)
        rows, todo = _first_rows(folder, trials, force)
        for t in trials:
            if isinstance(t, InvalidTrial):
                rows[t.name] = _cleared(folder, rows[t.name])
        if todo and client is None:  # made incomplete meanwhile by someone else
            client = stack.enter_context(_client(workers, scheduler))
        summary = _Summary(folder, names, scheduler or "LocalCluster", 0)
        summary.clock = started
        summary.workers = len(client.nthreads()) if client is not None else 0
        summary.write(rows, complete=not todo)
        run = _Run(folder, names, rows, summary, show)
        run.report(finished=list(rows.values()), queued=len(todo))
        if todo:
            _collect(client, todo, run)
    return BatchReport(
        folder,
        tuple(rows[n] for n in names if n in rows),
        time.perf_counter() - summary.clock,
        summary.workers,
    )


def _collect(client, todo: list[Trial], run: _Run) -> None:
    """Submit `todo` to `client`, largest first, and take in each result as
    it finishes."""
    finished: queue.Queue = queue.Queue()
    tag = uuid.uuid4().hex[:8]
    futures = {}
    for t in _largest_first(todo):
        f = client.submit(solve_trial, t, key=f"mrsolve-trial-{t.name}-{tag}", pure=False)
        futures[f] = t
        f.add_done_callback(finished.put)
    run.begun = time.perf_counter()
    pending = set(futures)
    try:
        while pending:
            threads = sum(client.nthreads().values()) or 1
            try:
                f = finished.get(timeout=TICK_SECONDS)
            except queue.Empty:
                running = min(len(pending), threads)
                run.report(running=running, queued=len(pending) - running)
                continue
            pending.discard(f)
            t = futures[f]
            try:
                row = _store(run.folder, f.result(), t)
            except Exception as e:
                error = f"its task did not finish: {type(e).__name__}: {e}"
                row = _cleared(run.folder, _failed(t.name, error), t)
            run.add(row)
            running = min(len(pending), threads)
            run.report([row], running=running, queued=len(pending) - running)
    finally:
        client.cancel(list(pending))
