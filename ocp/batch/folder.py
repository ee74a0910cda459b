"""The batch's output folder: which trial folders are complete already
(:func:`completed_row`), the lock a running batch holds, what a killed one
left, the summary files, and a trial's files put in place whole."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import re
import shutil
import tempfile
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import asdict
from datetime import datetime, timezone
from pathlib import Path

from mrsolve.models.exceptions import DataFileError, MrsolveError
from mrsolve.models.files import replace_folder, write_atomic

from ..output import BATCH_SCHEMA, FAILED_ITERATE, SCHEMA, SUMMARY, VERSION, is_output_folder
from .rows import COLUMNS, TrialRow, _error_text
from .trials import Trial
from .worker import TrialOutcome, _inputs

#: Version of the batch's own ``summary.json`` (of schema BATCH_SCHEMA).
BATCH_VERSION = 1
#: The lock a running batch holds in its output folder.
LOCK_FILE = ".batch.lock"


def _jsonable(d):
    return json.loads(json.dumps(d))


def completed_row(out: Path, trial: Trial) -> TrialRow | None:
    """The row of `trial` from its folder under `out` when that holds its
    whole results: a ``summary.json`` of schema ``mrsolve-output`` whose
    problem, settings and input files (sizes, times) are the trial's."""
    folder = out / trial.name
    try:
        summary = json.loads((folder / SUMMARY).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(summary, dict) or summary.get("schema") != SCHEMA:
        return None
    record = summary.get("batch")
    if (
        summary.get("version") != VERSION
        or not isinstance(record, dict)
        or summary.get("problem") != _jsonable(trial.spec.to_dict())
        or record.get("settings") != _jsonable(trial.settings.to_dict())
    ):
        return None
    try:
        if record.get("inputs") != _jsonable(_inputs(trial.spec)):
            return None
    except OSError:
        return None
    converged = bool(summary.get("converged"))
    where = folder if converged else folder / FAILED_ITERATE
    if not (where / "activations.sto").is_file():
        return None
    status = str(summary.get("ipopt_status", ""))
    return TrialRow(
        trial=trial.name,
        status="ok" if converged else "failed",
        objective=summary.get("objective"),
        iterations=summary.get("iterations"),
        max_reserve=summary.get("max_abs_reserve"),
        build_seconds=summary.get("build_seconds"),
        solve_seconds=summary.get("solve_seconds"),
        wall_seconds=record.get("wall_seconds"),
        cpu_seconds=record.get("cpu_seconds"),
        ipopt_status=status,
        error="" if converged else f"IPOPT: {status} (in an earlier run)",
        reused=True,
        worker=str(record.get("worker", "")),
    )


def _is_batch_folder(folder: Path) -> bool:
    try:
        summary = json.loads((folder / SUMMARY).read_text())
    except (OSError, ValueError):
        return False
    return isinstance(summary, dict) and summary.get("schema") == BATCH_SCHEMA


def _check_out(out: Path) -> Path:
    """`out`, if a batch may write there: missing, empty, or a batch's
    folder (DataFileError before any work)."""
    if out.exists():
        if not out.is_dir():
            raise DataFileError(str(out), "is a file; --out names the batch's folder")
        content = [p for p in out.iterdir() if p.name != LOCK_FILE]
        if content and not _is_batch_folder(out):
            raise DataFileError(
                str(out), "exists and does not hold an mrsolve batch; choose an empty or new folder"
            )
    return out


@contextlib.contextmanager
def _locked(out: Path) -> Iterator[None]:
    """Hold `out`'s batch lock (one batch at a time writes a folder)."""
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        yield
        return
    with open(out / LOCK_FILE, "a") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise DataFileError(
                str(out), "another mrsolve batch is writing this folder; wait or choose another"
            ) from None
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _remove_leftovers(out: Path) -> None:
    """Staging folders and temporary files that a killed batch left
    (:func:`~mrsolve.models.files.replace_folder`'s ``.NAME.new.*`` and
    ``.NAME.old.*``, :func:`~mrsolve.models.files.write_atomic`'s ``.*.tmp``)."""
    for p in out.glob(".*"):
        if p.is_dir() and re.fullmatch(r"\..+\.(new|old)\.[^.]+", p.name):
            shutil.rmtree(p, ignore_errors=True)
        elif p.is_file() and p.name.endswith(".tmp"):
            p.unlink(missing_ok=True)


class _Summary:
    """``summary.csv`` and ``summary.json`` of a batch, rewritten whole."""

    def __init__(self, out: Path, names: Sequence[str], where: str, workers: int):
        self.out, self.names, self.where, self.workers = out, list(names), where, workers
        self.started = datetime.now(timezone.utc).isoformat(timespec="seconds")
        self.clock = time.perf_counter()

    def write(self, rows: Mapping[str, TrialRow], complete: bool = False) -> None:
        ordered = [rows[n] for n in self.names if n in rows]
        text = io.StringIO()
        w = csv.writer(text, lineterminator="\n")
        w.writerow(COLUMNS)
        w.writerows(r.csv_cells() for r in ordered)
        write_atomic(self.out / "summary.csv", text.getvalue())
        doc = {
            "schema": BATCH_SCHEMA,
            "version": BATCH_VERSION,
            "started": self.started,
            "seconds": round(time.perf_counter() - self.clock, 3),
            "complete": complete,
            "cluster": self.where,
            "workers": self.workers,
            "trials": len(self.names),
            "ok": sum(r.status == "ok" for r in ordered),
            "failed": sum(r.status != "ok" for r in ordered),
            "reused": sum(r.reused for r in ordered),
            "pending": [n for n in self.names if n not in rows],
            "columns": list(COLUMNS),
            "rows": [r.to_json() for r in ordered],
        }
        write_atomic(self.out / SUMMARY, json.dumps(doc, indent=1) + "\n")


def _cleared(out: Path, row: TrialRow, trial: Trial | None = None) -> TrialRow:
    """`row` of a trial that failed without results this run, its folder of
    an earlier run's results removed (unless they are `trial`'s own, as
    :func:`completed_row` checks, redone with ``force``): a trial's
    folder never holds results of an earlier definition of it. Its error
    says so. The folder is renamed aside first (``.NAME.old.*``, as
    :func:`~mrsolve.models.files.replace_folder` does), so a killed batch
    leaves it whole or gone."""
    folder = out / row.trial
    if not (folder.is_dir() and is_output_folder(folder)):
        return row
    if trial is not None and completed_row(out, trial) is not None:
        return row
    try:
        aside = Path(tempfile.mkdtemp(dir=out, prefix=f".{row.trial}.old."))
        os.replace(folder, aside / row.trial)
    except OSError as e:
        note = f"; {row.trial}/ (an earlier run's results) stays: cannot remove it ({e})"
    else:
        shutil.rmtree(aside, ignore_errors=True)
        note = f"; removed {row.trial}/ (an earlier run's results)"
    return TrialRow(**{**asdict(row), "error": row.error + note})


def _store(out: Path, outcome: TrialOutcome, trial: Trial | None = None) -> TrialRow:
    """Put a trial's files in place (a whole folder at once); a folder that
    cannot be written fails the trial. A trial without files (failed before
    solving) has its earlier folder removed (:func:`_cleared`)."""
    if not outcome.files:
        return _cleared(out, outcome.row, trial)
    try:
        replace_folder(out / outcome.row.trial, outcome.files, is_output_folder)
    except (MrsolveError, OSError) as e:
        row = TrialRow(**{**asdict(outcome.row), "status": "failed", "error": _error_text(e)})
        return _cleared(out, row, trial)
    return outcome.row
