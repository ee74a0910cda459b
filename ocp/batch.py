"""Many solves at once: a batch of trials run in parallel worker processes
through ``dask.distributed`` (``mrsolve batch``).

A batch file (TOML) has a ``[defaults]`` table and ``[[trial]]`` entries.
Their keys are ``name`` (the trial's folder under the output folder) and
``mrsolve solve``'s options by their long names (``model``, ``ik``,
``loads`` or ``id``, ``t0``, ``t1``, ``coordinates`` as a list,
``formulation = 4``, ``min-activation`` or ``min_activation``, ``whole =
true``, ``bound = {tendon_force = [0, 3]}``, ...); a trial's keys override
the defaults (an empty string unsets a default file: ``loads = ""`` beside
``id = ...``), and relative file names are relative to the batch file. The
options are parsed by the solve command's own argument definitions
(:mod:`mrsolve.ocp.commands`), so a trial means what the same
``mrsolve solve`` command line means::

    [defaults]
    model = "subject01.osim"
    ik = "subject01_walk_IK.mot"
    loads = "subject01_walk_grf.xml"
    coordinates = ["hip_flexion_r", "knee_angle_r", "ankle_angle_r"]

    [[trial]]
    name = "cycle_1"
    t0 = 0.618
    t1 = 1.853

    [[trial]]
    name = "cycle_1_f4"
    t0 = 0.618
    t1 = 1.853
    formulation = 4

Every trial is checked before any work (:func:`read_trials`,
:func:`make_trials`): one that cannot run (an unknown key, a value an option
cannot take, a missing file) is an :class:`InvalidTrial`, recorded as failed
with its one-line error while the others run. :func:`run_batch` then solves
the valid ones on a ``LocalCluster`` of single-threaded worker processes, or
on the workers of an existing scheduler; both go through one
:class:`distributed.Client`, which gets the largest problems first (so that
no long trial starts last while the other workers idle). Its output folder
holds

- ``<trial>/``: each trial's results as ``mrsolve solve`` writes them
  (:mod:`mrsolve.ocp.output`), with a ``"batch"`` entry in its
  ``summary.json`` (settings, input files' sizes and times, worker);
- ``summary.csv`` and ``summary.json``: one row per finished trial
  (:data:`COLUMNS`), rewritten (atomically) as each trial finishes.

Only the client writes the output folder: a worker solves in memory and
returns the trial's files, which the client puts in place with
:func:`mrsolve.models.files.replace_folder` (a whole folder, renamed into
place), so an interrupted batch leaves no half-written trial folder, and
workers need not share the client's file system for their results (only
for the inputs, which they read by absolute path). Re-running skips the
trials whose folder is complete (its ``summary.json`` records the same
problem, settings and input files: model, motion, loads or inverse dynamics,
not the data file a loads ``.xml`` names); ``force=True`` redoes them.

Each worker process keeps the motions it has loaded (model read, Pinocchio
skeleton built, coordinates checked) keyed by the files' paths, sizes and
modification times, so the trials of one model and motion on a worker read
and build them once (:func:`cached_motion`). IPOPT's linear solver MUMPS
uses a threaded BLAS that busy-waits: two gait2392 solves at once with the
default threads on two cores took 13.0 s each against 7.7 s for one alone
(and 7.7 s each with one thread), so the workers run with one BLAS/OpenMP
thread (:data:`WORKER_ENV`) and one task at a time.

dask is imported only when a batch runs; the rest of mrsolve does not need
it (``pip install "mrsolve[batch]"``).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import difflib
import io
import json
import math
import os
import queue
import re
import shutil
import socket
import sys
import tempfile
import threading
import time
import uuid
import warnings
from collections import OrderedDict
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from datetime import datetime, timezone
from functools import cache
from pathlib import Path

from mrsolve.kinematics.pipeline import Motion, load_motion
from mrsolve.models.commandline import add_flags
from mrsolve.models.exceptions import DataFileError, MrsolveError, OptionError
from mrsolve.models.files import ensure_folder, replace_folder, write_atomic
from mrsolve.models.model import Model
from mrsolve.models.osim import read_osim

from .commands import _problem_args, _solver_args, _solver_options, _spec
from .guess import GUESSES
from .output import FAILED_ITERATE, SCHEMA, SUMMARY, VERSION, is_output_folder, write_solution
from .problem import ProblemSpec, build_problem
from .solver import SolverOptions, solve
from .transcription import make

__all__ = [
    "BATCH_SCHEMA",
    "COLUMNS",
    "WORKER_ENV",
    "BatchReport",
    "BatchStatus",
    "InvalidTrial",
    "ProgressBar",
    "SolveSettings",
    "Trial",
    "TrialError",
    "TrialOutcome",
    "TrialRow",
    "cached_motion",
    "make_trial",
    "make_trials",
    "read_trials",
    "run_batch",
    "solve_trial",
    "spanning_muscles",
]

#: ``"schema"`` of the batch's own ``summary.json``.
BATCH_SCHEMA = "mrsolve-batch"
BATCH_VERSION = 1
#: Columns of ``summary.csv`` (and keys of ``summary.json``'s rows).
COLUMNS = (
    "trial",
    "status",
    "objective",
    "iterations",
    "max_reserve",
    "build_seconds",
    "solve_seconds",
    "wall_seconds",
    "cpu_seconds",
    "ipopt_status",
    "error",
    "reused",
    "motion_cached",
    "worker",
    "warnings",
)
#: Environment of the workers a batch starts: one BLAS/OpenMP thread each.
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: Motions a worker keeps loaded (least recently used ones are dropped).
MOTION_CACHE_SIZE = 8
#: Without a terminal, a progress line at most this often [s].
PLAIN_PROGRESS_SECONDS = 5.0
#: The progress is refreshed this often while no trial finishes [s].
TICK_SECONDS = 1.0
#: Waiting for a scheduler to answer, and for its workers to connect [s].
CONNECT_SECONDS = 30.0
#: Install hint when dask is missing.
DASK_MISSING = (
    'mrsolve batch needs dask.distributed: pip install "mrsolve[batch]" '
    '(or pip install "dask[distributed]")'
)
#: The lock a running batch holds in its output folder.
LOCK_FILE = ".batch.lock"
#: What a trial name may be: it names a folder.
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
#: Trial keys that are file names (relative ones are relative to the batch file).
FILE_KEYS = ("model", "ik", "loads", "id", "emg", "emg-map", "us")
#: Solve options a trial cannot set: mrsolve batch decides them.
NOT_TRIAL_KEYS = ("out", "quiet", "debug", "compare")


class TrialError(MrsolveError):
    """A trial of a batch that cannot run (an unknown key, a value an option
    cannot take, a missing file).

    Attributes:
        trial: The trial's name.
        problem: What is wrong and what would be right.
    """

    def __init__(self, trial: str, problem: str):
        self.trial = trial
        self.problem = problem
        super().__init__(f"trial {trial!r}: {problem}")


# ---- trials ---------------------------------------------------------------------


@dataclass(frozen=True)
class SolveSettings:
    """How a trial is solved (:func:`mrsolve.ocp.solver.solve`'s arguments).

    Attributes:
        formulation: 1 to 4.
        transcription: ``lgr`` or ``trapezoidal``.
        intervals: Mesh intervals.
        degree: Collocation degree (``lgr``).
        guess: ``arbitrary``, ``hot`` or ``paper``.
        options: IPOPT settings (quiet: a worker prints nothing).
    """

    formulation: int = 3
    transcription: str = "lgr"
    intervals: int = 100
    degree: int = 3
    guess: str = "arbitrary"
    options: SolverOptions = field(default_factory=lambda: SolverOptions(verbose=False))

    def __post_init__(self) -> None:
        if self.formulation not in (1, 2, 3, 4):
            raise OptionError("formulation", self.formulation, "1, 2, 3 or 4")
        make(self.transcription, self.intervals, self.degree)
        if self.guess not in GUESSES:
            raise OptionError("guess", self.guess, " or ".join(GUESSES))
        if self.options.progress is not None:
            raise OptionError("options.progress", self.options.progress, "None in a batch")

    def to_dict(self) -> dict:
        """JSON-ready, as a trial folder's ``summary.json`` records it."""
        o = self.options
        return {
            "formulation": self.formulation,
            "transcription": self.transcription,
            "intervals": self.intervals,
            "degree": self.degree,
            "guess": self.guess,
            "options": {
                f.name: getattr(o, f.name)
                for f in fields(o)
                if f.name not in ("verbose", "progress")
            },
        }


@dataclass(frozen=True)
class Trial:
    """One solve of a batch.

    Attributes:
        name: Its name: the folder of its results under the batch's folder.
        spec: The problem (absolute file paths).
        settings: How it is solved.
    """

    name: str
    spec: ProblemSpec
    settings: SolveSettings = field(default_factory=SolveSettings)

    def __post_init__(self) -> None:
        _check_name(self.name)
        object.__setattr__(self, "spec", self.spec.resolved())


@dataclass(frozen=True)
class InvalidTrial:
    """A trial that cannot run, found before any work.

    Attributes:
        name: Its name.
        error: What is wrong with it, in one line.
    """

    name: str
    error: str

    def __str__(self) -> str:
        return f"trial {self.name!r}: {self.error}"


def _check_name(name) -> None:
    if not isinstance(name, str) or not NAME.fullmatch(name) or name in ("summary.csv", SUMMARY):
        raise OptionError(
            "name",
            name,
            "a folder name of letters, digits, '.', '_' and '-', starting with a letter or "
            "digit (at most 100 characters)",
        )


class _TrialParser(argparse.ArgumentParser):
    """The solve command's options, raising instead of exiting."""

    def error(self, message: str):
        raise MrsolveError(message.removeprefix("argument --"))


@cache
def _parser() -> _TrialParser:
    p = _TrialParser(prog="mrsolve batch trial", add_help=False)
    _problem_args(p, example=False)
    _solver_args(p)
    add_flags(p)
    return p


@cache
def _options() -> dict[str, argparse.Action]:
    """The solve options a trial may set, by long name without dashes."""
    out = {}
    for action in _parser()._actions:
        for s in action.option_strings:
            if s.startswith("--") and s[2:] not in NOT_TRIAL_KEYS:
                out[s[2:]] = action
    return out


def _argv(trial: str, key: str, value, action: argparse.Action) -> list[str]:
    """The command-line arguments of one trial key."""
    flag = f"--{key}"

    def refuse(what: str):
        return TrialError(trial, f"{key} = {value!r}: expected {what}")

    if action.nargs == 0:  # --whole, --ignore-unsupported
        if not isinstance(value, bool):
            raise refuse("true or false")
        return [flag] if value else []
    if isinstance(value, bool):
        raise refuse("a value, not true or false")
    if key == "bound":
        if isinstance(value, Mapping):
            items = []
            for name, pair in value.items():
                if not (isinstance(pair, list) and len(pair) == 2):
                    raise refuse("a table of NAME = [MIN, MAX]")
                items.append(f"{name}={pair[0]},{pair[1]}")
        elif isinstance(value, list):
            items = value
        else:
            items = [value]
        return [f"{flag}={v}" for v in items]
    if key in ("coordinates", "muscles") and isinstance(value, list):
        if not all(isinstance(v, str) for v in value):
            raise refuse("a list of names")
        value = ",".join(value)
    if not isinstance(value, (str, int, float)):
        raise refuse("a number or a string")
    return [f"{flag}={value}"]


def _normalized(trial: str, table: Mapping, what: str) -> dict:
    """`table`'s keys in their dashed form (``min_activation`` ->
    ``min-activation``), each a solve option."""
    known = _options()
    out = {}
    for key, value in table.items():
        k = str(key).replace("_", "-")
        if k in NOT_TRIAL_KEYS:
            raise TrialError(
                trial, f"{key} cannot be set in a batch ({what}): mrsolve batch sets it"
            )
        if k not in known:
            close = difflib.get_close_matches(k, known, n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise TrialError(
                trial,
                f"unknown key {key!r} ({what}): not a mrsolve solve option; {hint}"
                "mrsolve solve --help lists them",
            )
        if k in out:
            raise TrialError(trial, f"{key!r} given twice ({what})")
        out[k] = value
    return out


def make_trial(
    options: Mapping, defaults: Mapping | None = None, *, base: str | Path | None = None
) -> Trial:
    """The trial of `options` (``name`` and solve options by long name) over
    `defaults`; relative file names are relative to `base` (default: the
    working folder).

    Raises:
        TrialError: A key is not a solve option, a value is not one it can
            take, or a file is missing (the message names the trial).
        OptionError: The name cannot name a folder.
    """
    name = options.get("name")
    _check_name(name)
    merged = _normalized(name, dict(defaults or {}), "in [defaults]")
    merged.update(_normalized(name, {k: v for k, v in options.items() if k != "name"}, "its own"))
    missing = [k for k in ("model", "ik", "coordinates") if k not in merged]
    if missing:
        raise TrialError(name, f"no {', '.join(missing)}; every trial needs model, ik, coordinates")
    root = Path(base) if base is not None else Path.cwd()
    argv = []
    for key, value in merged.items():
        if key in FILE_KEYS and isinstance(value, str) and value:
            value = str(root / Path(value).expanduser())
        argv += _argv(name, key, value, _options()[key])
    try:
        a = _parser().parse_args(argv)
        a.example = None
        spec = _spec(a)
        options_ = _solver_options(a, verbose=False, decompose=not a.whole, infeasible=a.infeasible)
        settings = SolveSettings(
            a.formulation or 3, a.transcription, a.intervals, a.degree, a.guess, options_
        )
    except MrsolveError as e:
        raise TrialError(name, str(e)) from None
    files = {"model": spec.model, "ik": spec.motion, "loads": spec.loads, "id": spec.id_file}
    files |= {
        "emg": spec.emg and spec.emg.file,
        "us": spec.fiber_lengths and spec.fiber_lengths.file,
    }
    for key, path in files.items():
        if path is not None and not Path(path).is_file():
            raise TrialError(name, f"{key} {path}: file not found")
    return Trial(name, spec, settings)


def make_trials(
    entries: Sequence[Mapping],
    defaults: Mapping | None = None,
    *,
    base: str | Path | None = None,
    source: str = "trials",
) -> list[Trial | InvalidTrial]:
    """Every trial of `entries` over `defaults`, checked before any work: a
    trial that cannot run is an :class:`InvalidTrial` with its error.

    Raises:
        DataFileError: What no single trial can be blamed for (`source`
            names the batch): no trials, a trial without a usable name, two
            trials of one name, an unknown key in the defaults.
    """
    if not entries:
        raise DataFileError(source, "no trials; add [[trial]] entries with a name each")
    defaults = dict(defaults or {})
    if "name" in defaults:
        raise DataFileError(source, "[defaults] has a name; names belong to each [[trial]]")
    try:
        _normalized("(defaults)", defaults, "in [defaults]")
    except TrialError as e:
        raise DataFileError(source, e.problem) from None
    out, seen = [], set()
    for number, entry in enumerate(entries, 1):
        if not isinstance(entry, Mapping):
            raise DataFileError(source, f"trial {number} is not a table of keys")
        name = entry.get("name")
        try:
            _check_name(name)
        except OptionError as e:
            raise DataFileError(source, f"trial {number}: {e}") from None
        if name in seen:
            raise DataFileError(source, f"two trials are named {name!r}; names name folders")
        seen.add(name)
        try:
            out.append(make_trial(entry, defaults, base=base))
        except TrialError as e:
            out.append(InvalidTrial(name, e.problem))
    return out


def _toml():
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        try:
            import tomli as tomllib
        except ModuleNotFoundError:
            raise MrsolveError(
                'reading a batch file needs Python 3.11 or tomli: pip install "mrsolve[batch]"'
            ) from None
    return tomllib


def read_trials(path: str | Path) -> list[Trial | InvalidTrial]:
    """The trials of a batch file (``[defaults]`` and ``[[trial]]``; file
    names relative to its folder), each checked (:func:`make_trials`).

    Raises:
        DataFileError: The file is missing, is not TOML or not a batch.
    """
    p = Path(path)
    tomllib = _toml()
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DataFileError(str(p), "not found (give the batch file, TRIALS.toml)") from None
    except (OSError, UnicodeDecodeError) as e:
        raise DataFileError(str(p), f"cannot read it ({e})") from None
    except tomllib.TOMLDecodeError as e:
        raise DataFileError(str(p), f"not valid TOML: {e}") from None
    extra = sorted(set(doc) - {"defaults", "trial"})
    if extra:
        raise DataFileError(
            str(p), f"unknown table or key {extra[0]!r}; a batch file has [defaults] and [[trial]]"
        )
    defaults, entries = doc.get("defaults", {}), doc.get("trial", [])
    if not isinstance(defaults, dict):
        raise DataFileError(str(p), "defaults is not a table; write [defaults]")
    if not isinstance(entries, list):
        raise DataFileError(str(p), "trial is not an array of tables; write [[trial]]")
    return make_trials(entries, defaults, base=p.resolve().parent, source=str(p))


# ---- one trial, on a worker -----------------------------------------------------


@dataclass(frozen=True)
class TrialRow:
    """A trial's line of the batch summary.

    Attributes:
        trial: Its name.
        status: ``ok`` (converged) or ``failed``.
        objective: Optimal cost [s] (None without a solve).
        iterations: IPOPT iterations.
        max_reserve: Largest |reserve| [N m].
        build_seconds, solve_seconds: Building the NLP, and IPOPT [s].
        wall_seconds: The whole trial on its worker: motion, problem,
            solve, files [s].
        cpu_seconds: CPU time of its worker process meanwhile [s] (well
            below `wall_seconds`: the worker waited for a core).
        ipopt_status: IPOPT's return status.
        error: Why it failed, in one line ("" when ok).
        reused: Its results are those of an earlier run, found complete.
        motion_cached: Its worker had its model and motion loaded already.
        worker: ``host:pid`` of the process that solved it.
        warnings: The warnings of its solve (e.g. bounds relaxed).
    """

    trial: str
    status: str
    objective: float | None = None
    iterations: int | None = None
    max_reserve: float | None = None
    build_seconds: float | None = None
    solve_seconds: float | None = None
    wall_seconds: float | None = None
    cpu_seconds: float | None = None
    ipopt_status: str = ""
    error: str = ""
    reused: bool = False
    motion_cached: bool | None = None
    worker: str = ""
    warnings: tuple[str, ...] = ()

    def to_json(self) -> dict:
        d = asdict(self)
        d["warnings"] = list(self.warnings)
        return d

    def csv_cells(self) -> list[str]:
        def cell(v) -> str:
            if v is None:
                return ""
            if isinstance(v, bool):
                return "yes" if v else "no"
            if isinstance(v, tuple):
                return str(len(v))
            return repr(v) if isinstance(v, float) else str(v)

        return [cell(getattr(self, c)) for c in COLUMNS]


@dataclass(frozen=True, eq=False)
class TrialOutcome:
    """What a worker returns: the summary line and the trial folder's files
    (relative name -> bytes; none when it failed before solving)."""

    row: TrialRow
    files: dict[str, bytes] = field(default_factory=dict)


_MOTIONS: OrderedDict[tuple, Motion] = OrderedDict()
_MOTIONS_LOCK = threading.Lock()
# MUMPS and the caches are shared by the threads of a worker process: one
# solve at a time (workers of a batch have one thread anyway).
_SOLVING = threading.Lock()


def _stamp(path: str) -> list:
    st = os.stat(path)
    return [st.st_size, st.st_mtime_ns]


def _inputs(spec: ProblemSpec) -> dict[str, list]:
    """Size and modification time [ns] of each input file, by path."""
    paths = (spec.model, spec.motion, spec.loads, spec.id_file)
    paths += tuple(d.file for d in (spec.emg, spec.fiber_lengths) if d is not None)
    return {p: _stamp(p) for p in paths if p is not None}


def cached_motion(spec: ProblemSpec) -> tuple[Motion, bool]:
    """`spec`'s model and motion (:func:`~mrsolve.kinematics.pipeline.load_motion`),
    from this process's cache when the same files (paths, sizes,
    modification times) were loaded before; and whether they were."""
    key = (
        spec.model,
        *_stamp(spec.model),
        spec.motion,
        *_stamp(spec.motion),
        spec.ignore_unsupported,
    )
    with _MOTIONS_LOCK:
        motion = _MOTIONS.get(key)
        if motion is not None:
            _MOTIONS.move_to_end(key)
            return motion, True
    motion = load_motion(spec.model, spec.motion, ignore_unsupported=spec.ignore_unsupported)
    with _MOTIONS_LOCK:
        _MOTIONS[key] = motion
        while len(_MOTIONS) > MOTION_CACHE_SIZE:
            _MOTIONS.popitem(last=False)
    return motion, False


def _one_line(text: str, limit: int = 600) -> str:
    line = " ".join(str(text).split())
    return line if len(line) <= limit else line[: limit - 3] + "..."


def _error_text(e: BaseException) -> str:
    return _one_line(str(e) if isinstance(e, MrsolveError) else f"{type(e).__name__}: {e}")


def _thread_warnings() -> list[str]:
    loose = [k for k in WORKER_ENV if os.environ.get(k) != "1"]
    if not loose:
        return []
    return [
        f"this worker runs with {', '.join(loose)} unset or above 1: MUMPS's BLAS threads "
        "compete with the other workers' (start dask workers with these set to 1)"
    ]


def solve_trial(trial: Trial) -> TrialOutcome:
    """Solve one trial in this process (what a worker runs): its motion from
    :func:`cached_motion`, its problem, IPOPT, its files written to a
    temporary folder and returned. An error (bad input, a bug) is returned
    as a failed row, never raised."""
    started, cpu0 = time.perf_counter(), time.process_time()
    worker = f"{socket.gethostname()}:{os.getpid()}"
    base = {"trial": trial.name, "worker": worker}
    with _SOLVING, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            inputs = _inputs(trial.spec)  # before reading them
            motion, base["motion_cached"] = cached_motion(trial.spec)
            s = trial.settings
            sol = solve(
                build_problem(trial.spec, motion),
                formulation=s.formulation,
                transcription=s.transcription,
                intervals=s.intervals,
                degree=s.degree,
                guess=s.guess,
                options=s.options,
            )
            error = ""
            if not sol.converged:
                worst = sol.diagnosis.lines(1)
                error = f"IPOPT: {sol.status}" + (f"; worst: {worst[0]}" if worst else "")
            reserve = float(abs(sol.reserves).max()) if sol.times.size else 0.0
            times = {
                "wall_seconds": round(time.perf_counter() - started, 4),
                "cpu_seconds": round(time.process_time() - cpu0, 4),
            }
            record = {"trial": trial.name, "settings": s.to_dict(), "inputs": inputs}
            record |= {"worker": worker, **times}
            with tempfile.TemporaryDirectory(prefix="mrsolve-trial-") as tmp:
                folder = Path(tmp) / trial.name
                written = write_solution(folder, sol, extra={"batch": record})
                files = {p.relative_to(folder).as_posix(): p.read_bytes() for p in written}
        except Exception as e:
            notes = tuple(dict.fromkeys(_one_line(w.message) for w in caught))
            row = TrialRow(
                status="failed",
                error=_error_text(e),
                wall_seconds=round(time.perf_counter() - started, 4),
                cpu_seconds=round(time.process_time() - cpu0, 4),
                warnings=notes,
                **base,
            )
            return TrialOutcome(row)
        notes = tuple(dict.fromkeys([*_thread_warnings(), *(_one_line(w.message) for w in caught)]))
    row = TrialRow(
        status="ok" if sol.converged else "failed",
        objective=float(sol.objective),
        iterations=int(sol.iterations),
        max_reserve=reserve,
        build_seconds=round(sol.build_seconds, 4),
        solve_seconds=round(sol.solve_seconds, 4),
        ipopt_status=sol.status,
        error=_one_line(error),
        warnings=notes,
        **times,
        **base,
    )
    return TrialOutcome(row, files)


# ---- the batch's folder ---------------------------------------------------------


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


def _store(out: Path, outcome: TrialOutcome) -> TrialRow:
    """Put a trial's files in place (a whole folder at once); a folder that
    cannot be written fails the trial."""
    if not outcome.files:
        return outcome.row
    try:
        replace_folder(out / outcome.row.trial, outcome.files, is_output_folder)
    except (MrsolveError, OSError) as e:
        r = outcome.row
        return TrialRow(**{**asdict(r), "status": "failed", "error": _error_text(e)})
    return outcome.row


# ---- progress -------------------------------------------------------------------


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


# ---- the batch ------------------------------------------------------------------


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
        with (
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
        trials: :class:`Trial` and :class:`InvalidTrial` objects (from
            :func:`read_trials` or :func:`make_trials`), or mappings of
            trial keys (made into trials over `defaults`).
        out: The batch's folder: ``out/<trial>/`` per trial,
            ``out/summary.csv`` and ``out/summary.json``.
        workers: Worker processes of the LocalCluster (default: one per
            core); with `scheduler`, the workers to wait for (default 1).
        scheduler: Address of a running dask scheduler (``tcp://host:port``)
            whose workers solve, instead of a LocalCluster.
        force: Redo trials whose results are complete already.
        progress: A callable given a :class:`BatchStatus` whenever a trial
            finishes and every second; True: a :class:`ProgressBar` on
            stdout; False: none.

    The local workers are spawned processes: a script calling this must do
    so under ``if __name__ == "__main__":``.

    Raises:
        DataFileError: `out` is a file or a folder of something else, or
            another batch writes it; or the trials cannot make a batch.
        MrsolveError: dask is not installed, or the scheduler cannot be
            reached.
    """
    trials = _as_trials(trials, defaults)
    if workers is not None and (int(workers) != workers or workers < 1):
        raise OptionError("workers", workers, "a number of worker processes >= 1")
    show = ProgressBar() if progress is True else (progress or None)
    _dask()
    folder = ensure_folder(_check_out(Path(out)))
    names = [t.name for t in trials]
    with _locked(folder):
        _remove_leftovers(folder)
        rows, todo = _first_rows(folder, trials, force)
        summary = _Summary(folder, names, scheduler or "LocalCluster", 0)
        summary.write(rows, complete=not todo)
        run = _Run(folder, names, rows, summary, show)
        run.report(finished=list(rows.values()), queued=len(todo))
        if todo:
            with _client(workers, scheduler) as client:
                summary.workers = len(client.nthreads())
                _collect(client, todo, run)
    return BatchReport(
        folder,
        tuple(rows[n] for n in names if n in rows),
        time.perf_counter() - summary.clock,
        summary.workers,
    )


def spanning_muscles(model: Model, coordinates: Sequence[str]) -> int:
    """How many muscles of `model` cross the joint of one of `coordinates`
    (path points both on the joint's child side and elsewhere): before any
    geometry, about the muscles a problem will have."""
    children: dict[str, list[str]] = {}
    for j in model.joints:
        children.setdefault(j.parent, []).append(j.child)
    joints = {j.name: j for j in model.joints}
    sides = []
    for c in coordinates:
        below, stack = set(), [joints[model.coordinate(c).joint].child]
        while stack:
            body = stack.pop()
            below.add(body)
            stack += children.get(body, [])
        sides.append(below)
    return sum(
        any(0 < sum(p.body in side for p in m.path) < len(m.path) for side in sides)
        for m in model.muscles
    )


def _largest_first(todo: list[Trial]) -> list[Trial]:
    """`todo`, the largest problems first (muscles x collocation points), so
    that no long trial starts last while the other workers sit idle (ties keep
    the batch's order). A model that cannot be read counts as small: its
    worker reports why at once."""
    models: dict[tuple[str, bool], Model | None] = {}

    def size(t: Trial) -> int:
        key = (t.spec.model, t.spec.ignore_unsupported)
        if key not in models:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    models[key] = read_osim(t.spec.model, ignore_unsupported=key[1])
                except MrsolveError:
                    models[key] = None
        model = models[key]
        s = t.settings
        points = s.intervals * (s.degree if s.transcription == "lgr" else 1)
        if t.spec.muscles is not None:
            return len(t.spec.muscles) * points
        try:
            return 0 if model is None else spanning_muscles(model, t.spec.coordinates) * points
        except KeyError:  # a coordinate the model lacks
            return 0

    return sorted(todo, key=size, reverse=True)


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
                row = _store(run.folder, f.result())
            except Exception as e:
                row = _failed(t.name, f"its task did not finish: {type(e).__name__}: {e}")
            run.add(row)
            running = min(len(pending), threads)
            run.report([row], running=running, queued=len(pending) - running)
    finally:
        client.cancel(list(pending))
