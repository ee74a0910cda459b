"""What a worker process runs: one trial solved in memory
(:func:`solve_trial`), its files returned to the client, with the motions it
has loaded kept per process (:func:`cached_motion`)."""

from __future__ import annotations

import os
import socket
import tempfile
import threading
import time
import warnings
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

from mrsolve.kinematics.pipeline import Motion, load_motion

from ..output import write_solution
from ..problem import ProblemSpec, build_problem
from ..solver import solve
from .rows import TrialRow, _error_text, _one_line
from .trials import Trial

#: Environment of the workers a batch starts: one BLAS/OpenMP thread each.
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: Motions a worker keeps loaded (least recently used ones are dropped).
MOTION_CACHE_SIZE = 8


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
