"""Where a running batch stands (:class:`BatchStatus`) and how it is shown
(:class:`ProgressBar`)."""

from __future__ import annotations

import math
import shutil
import sys
import time
from dataclasses import dataclass

from .rows import TrialRow

#: Without a terminal, a progress line at most this often [s].
PLAIN_PROGRESS_SECONDS = 5.0


@dataclass(frozen=True)
class BatchStatus:
    """Where a batch stands.

    Attributes:
        total: Trials in the batch.
        ok, failed: Trials finished so far (this run or an earlier one).
        reused: Of those, found complete from an earlier run.
        running: Trials being solved (at most one per worker thread).
        queued: Trials waiting for a worker.
        elapsed: Since the batch started [s].
        remaining: Estimated time left [s] (None until a trial finished).
        finished: Rows finished since the previous status.
        complete: Every trial is finished.
    """

    total: int
    ok: int
    failed: int
    reused: int
    running: int
    queued: int
    elapsed: float
    remaining: float | None
    finished: tuple[TrialRow, ...] = ()
    complete: bool = False


def _duration(seconds: float) -> str:
    """``m:ss`` or ``h:mm:ss``."""
    m, s = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def status_line(s: BatchStatus, width: int = 16) -> str:
    """One line: a bar, the counts, time elapsed and estimated time left."""
    done = s.ok + s.failed
    filled = int(width * done / s.total) if s.total else width
    notes = [f"{s.failed} failed"] + ([f"{s.reused} earlier"] if s.reused else [])
    line = f"[{'#' * filled}{'-' * (width - filled)}] {done}/{s.total} done ({', '.join(notes)})"
    if s.complete:
        return f"{line}, {_duration(s.elapsed)} elapsed"
    left = "estimating time left" if s.remaining is None else f"~{_duration(s.remaining)} left"
    return f"{line}, {s.running} running, {s.queued} queued, {_duration(s.elapsed)} elapsed, {left}"


class ProgressBar:
    """A batch's progress: on a terminal one line redrawn in place (carriage
    return), otherwise a plain line at most every `every` seconds; a line
    above it for each trial that fails."""

    def __init__(self, stream=None, every: float = PLAIN_PROGRESS_SECONDS):
        self.stream = stream if stream is not None else sys.stdout
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())
        self.every = every
        self.last = -math.inf
        self.shown = 0

    def _clear(self) -> None:
        if self.shown:
            self.stream.write("\r" + " " * self.shown + "\r")
            self.shown = 0

    def __call__(self, s: BatchStatus) -> None:
        for row in s.finished:
            if row.status != "ok":
                self._clear()
                self.stream.write(f"trial {row.trial!r} failed: {row.error}\n")
        line = status_line(s)
        if self.tty:
            columns = shutil.get_terminal_size().columns - 1
            line = line[:columns]
            self.stream.write("\r" + line.ljust(self.shown))
            self.shown = len(line)
            if s.complete:
                self.stream.write("\n")
                self.shown = 0
        else:
            now = time.perf_counter()
            if s.complete or now - self.last >= self.every:
                self.stream.write(line + "\n")
                self.last = now
        self.stream.flush()
