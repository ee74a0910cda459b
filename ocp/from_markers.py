"""From raw motion capture to muscle forces: scale, inverse kinematics,
inverse dynamics, the muscle redundancy problem, one after the other.

A :class:`MarkerTrial` names the raw files: OpenSim ScaleTool setups (each
applied to the previous one's model: e.g. scaling, then marker placement on
another static trial), the trial's marker trajectories (`.trc`) with an IK
setup, its external loads, and the problem's coordinates and window.
:func:`run_from_markers` runs the stages (mrsolve's own, no OpenSim), each
reading the files the one before wrote, and lays the results out as one
output folder, written whole at the end:

- ``scale/``: the scaled model (``model_scaled.osim``; after several setups
  the intermediate ones too, ``model_scaled_1.osim``, ...);
- ``ik/``: the motion and the marker errors, as OpenSim's IK tool writes
  them;
- ``id/``: ``inverse_dynamics.sto`` over the whole motion (coordinates
  low-passed at the cutoff, the loads applied);
- ``solve/``: the solution folder of ``mrsolve solve``;
- ``summary.json``: each stage's time and what it found.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path

from mrsolve.kinematics.ik_output import write_ik_results
from mrsolve.kinematics.ik_setup import IKSetup, read_ik_setup
from mrsolve.kinematics.inverse_kinematics import (
    TIME_TOLERANCE,
    frames_in_range,
    inverse_kinematics,
)
from mrsolve.kinematics.pipeline import inverse_dynamics_table, load_motion
from mrsolve.kinematics.scale_setup import read_scale_setup
from mrsolve.kinematics.scaling import scale_model
from mrsolve.kinematics.storage import write_sto_files
from mrsolve.kinematics.trc import MarkerTrajectories, read_trc
from mrsolve.models.exceptions import DataFileError, OptionError
from mrsolve.models.files import ensure_folder
from mrsolve.models.osim import read_osim
from mrsolve.models.osim_writer import write_osim

from .output import FROM_MARKERS_SCHEMA, replace_output, solution_files
from .problem import ProblemSpec, build_problem
from .solution import Solution
from .solver import SolverOptions, check_solve_arguments, solve

__all__ = ["MarkerTrial", "FromMarkers", "run_from_markers"]

#: ``"schema"`` of the top folder's summary.
SCHEMA = FROM_MARKERS_SCHEMA
VERSION = 1
STAGES = ("scale", "ik", "id", "solve")


@dataclass(frozen=True)
class MarkerTrial:
    """A trial as motion capture gives it.

    Attributes:
        scale_setups: ScaleTool setups (.xml), applied in order, each to
            the model the previous one wrote (the first to its own generic
            model, or `model`); one may be given as a string.
        markers: The trial's marker trajectories (.trc).
        ik_setup: The IK tool setup (.xml) giving marker weights and
            coordinate tasks (None: every marker weight 1).
        loads: ExternalLoads (.xml) for inverse dynamics.
        coordinates: The coordinates the muscles balance (a string: one).
        t0, t1: The window of the muscle problem [s].
        model: The generic model (None: the first setup's).
        cutoff_hz: Low-pass cutoff of the coordinates for inverse dynamics
            and the problem [Hz].
    """

    scale_setups: tuple[str, ...]
    markers: str
    ik_setup: str | None
    loads: str | None
    coordinates: tuple[str, ...]
    t0: float | None = None
    t1: float | None = None
    model: str | None = None
    cutoff_hz: float | None = 6.0

    def __post_init__(self) -> None:
        # One setup, or one coordinate, may be given as one string (None:
        # no scale setups, as ()).
        if self.scale_setups is None:
            object.__setattr__(self, "scale_setups", ())
        for name in ("scale_setups", "coordinates"):
            value = getattr(self, name)
            if isinstance(value, (str, os.PathLike)):
                object.__setattr__(self, name, (value,))
            elif value is not None:
                object.__setattr__(self, name, tuple(value))


@dataclass(frozen=True, eq=False)
class FromMarkers:
    """What :func:`run_from_markers` made.

    Attributes:
        solution: The muscle problem's solution.
        stages: Each stage's record (name, seconds and what it found).
        files: The output folder's files.
    """

    solution: Solution
    stages: tuple[dict, ...]
    files: tuple[Path, ...]


def run_from_markers(
    trial: MarkerTrial,
    out: str | Path,
    *,
    spec: dict | None = None,
    solve_options: dict | None = None,
    options: SolverOptions | None = None,
    say: Callable[[str], None] = lambda line: None,
) -> FromMarkers:
    """Run the stages and write the output folder `out` (see the module
    documentation). `spec`: other ProblemSpec fields of the muscle problem;
    `solve_options`: :func:`~mrsolve.ocp.solver.solve`'s keyword arguments
    (formulation, intervals, guess, ...); `say` gets each stage's lines."""
    out = Path(out)
    final = out.resolve()
    stages: list[dict] = []
    started = time.perf_counter()
    problem_spec, markers, ik_setup = _check_trial(trial, final, spec, solve_options, options)
    with _work_folder(out) as work:

        def stage(name: str, begun: float, **found) -> None:
            seconds = time.perf_counter() - begun
            stages.append({"stage": name, "seconds": round(seconds, 3), **found})
            details = ", ".join(f"{k} {v}" for k, v in found.items() if not isinstance(v, list))
            elapsed = time.perf_counter() - started
            say(f"[{elapsed:6.1f} s] {name} done in {seconds:.2f} s: {details}")

        # 1. scaling
        begun = time.perf_counter()
        (work / "scale").mkdir()
        model = trial.model
        for k, setup in enumerate(trial.scale_setups, 1):
            say(f"scale: {setup}")
            result = scale_model(setup, model, lambda line: say(f"  {line}"))
            last = k == len(trial.scale_setups)
            name = "model_scaled.osim" if last else f"model_scaled_{k}.osim"
            model = str(write_osim(result.document, work / "scale" / name))
        stage("scale", begun, setups=len(trial.scale_setups), model="scale/model_scaled.osim")

        # 2. inverse kinematics
        begun = time.perf_counter()
        say(f"ik: {trial.markers}")
        last_report = [0.0]

        def frames(done: int, total: int) -> None:
            now = time.perf_counter()
            if now - last_report[0] >= 1.0 or done == total:
                last_report[0] = now
                say(f"  inverse kinematics: {done} of {total} frames")

        ik = inverse_kinematics(model, markers, ik_setup, None, None, frames)
        write_ik_results(work / "ik", ik, "ik.mot")
        stage(
            "ik",
            begun,
            frames=int(ik.times.size),
            marker_rms_mm=round(1e3 * float(ik.rms_error.mean()), 3),
            max_marker_error_mm=round(1e3 * float(ik.max_error.max()), 3),
        )

        # 3. inverse dynamics over the whole motion
        begun = time.perf_counter()
        motion = load_motion(model, work / "ik" / "ik.mot")
        tau = inverse_dynamics_table(motion, trial.loads, None, None, trial.cutoff_hz)
        write_sto_files(work / "id", {"inverse_dynamics.sto": tau})
        stage("id", begun, frames=int(tau.n_rows), coordinates=len(tau.labels))

        # 4. the muscle redundancy problem
        begun = time.perf_counter()
        working = problem_spec.with_(
            model=model,
            motion=str(work / "ik" / "ik.mot"),
            id_file=str(work / "id" / "inverse_dynamics.sto"),
        )
        problem = build_problem(working, motion)
        say(
            f"solve: {problem.n_muscles} muscles, {', '.join(problem.coordinates)}, "
            f"{problem.t0} s to {problem.t1} s"
        )
        sol = solve(problem, options=options, **(solve_options or {}))
        stage(
            "solve",
            begun,
            ipopt_status=sol.status,
            iterations=sol.iterations,
            objective=round(sol.objective, 8),
        )

        # The folder: every stage's files, the solution, the summary; the
        # paths recorded point into the final folder.
        files: dict[str, bytes | str] = {}
        for name in ("scale", "ik", "id"):
            for path in sorted((work / name).rglob("*")):
                if path.is_file():
                    files[str(path.relative_to(work))] = path.read_bytes()
        recorded = sol.problem.with_(spec=problem_spec)
        recorded_sol = replace(sol, transcribed=replace(sol.transcribed, problem=recorded))
        for key, text in solution_files(out / "solve", recorded_sol).items():
            files[f"solve/{key}"] = text
        summary = {
            "schema": SCHEMA,
            "version": VERSION,
            "kind": "from_markers",
            "converged": sol.converged,
            "ipopt_status": sol.status,
            "seconds": round(time.perf_counter() - started, 3),
            "inputs": {
                "scale_setups": [str(Path(s).resolve()) for s in trial.scale_setups],
                "markers": str(Path(trial.markers).resolve()),
                "ik_setup": None if trial.ik_setup is None else str(Path(trial.ik_setup).resolve()),
                "loads": None if trial.loads is None else str(Path(trial.loads).resolve()),
            },
            "stages": stages,
        }
        files["summary.json"] = json.dumps(summary, indent=1) + "\n"
        written = replace_output(out, files)
    return FromMarkers(recorded_sol, tuple(stages), tuple(written))


def _check_trial(
    trial: MarkerTrial,
    final: Path,
    spec: dict | None,
    solve_options: dict | None = None,
    options: SolverOptions | None = None,
) -> tuple[ProblemSpec, MarkerTrajectories, IKSetup | None]:
    """Refuse, before the first stage runs, what a later one would: the
    problem's options (its spec, with the paths it will have in the final
    folder), the solve's (as :func:`~mrsolve.ocp.solver.solve` checks
    them), a window outside the motion inverse kinematics will give,
    coordinates or muscles the generic model lacks (scaling keeps the
    names). Returns the spec, the trial's markers and its IK setup."""
    if not isinstance(trial, MarkerTrial):
        raise TypeError(
            f"run_from_markers(trial): expected a MarkerTrial, got {type(trial).__name__}"
        )
    if options is not None and not isinstance(options, SolverOptions):
        raise TypeError(
            f"run_from_markers(options=...): expected a SolverOptions, got {type(options).__name__}"
        )
    check_solve_arguments(solve_options or {})
    scaled = final / "scale" / "model_scaled.osim" if trial.scale_setups else trial.model
    problem_spec = ProblemSpec(
        model=str(scaled),
        motion=str(final / "ik" / "ik.mot"),
        id_file=str(final / "id" / "inverse_dynamics.sto"),
        coordinates=trial.coordinates,
        t0=trial.t0,
        t1=trial.t1,
        cutoff_hz=trial.cutoff_hz,
        **(spec or {}),
    )
    markers = read_trc(trial.markers)
    ik_setup = read_ik_setup(trial.ik_setup) if trial.ik_setup else None
    times = markers.times[frames_in_range(markers, ik_setup)]
    first, last = float(times[0]), float(times[-1])
    for name in ("t0", "t1"):
        value = getattr(trial, name)
        if value is not None and not first - TIME_TOLERANCE <= value <= last + TIME_TOLERANCE:
            source = ik_setup.source if ik_setup and ik_setup.source else markers.source
            raise OptionError(
                name, value, f"a time the motion covers: {first:g} to {last:g} s ({source})"
            )
    generic = trial.model
    if generic is None and trial.scale_setups:
        generic = read_scale_setup(trial.scale_setups[0]).model_file
    if generic is not None:
        model = read_osim(generic)
        for name in problem_spec.coordinates:
            if name not in model.coordinate_names:
                raise OptionError("coordinates", name, f"coordinates of {model.source}")
        muscles = {m.name for m in model.muscles}
        for name in problem_spec.muscles or ():
            if name not in muscles:
                raise OptionError("muscles", name, f"muscles of {model.source}")
    return problem_spec, markers, ik_setup


@contextlib.contextmanager
def _work_folder(out: Path) -> Iterator[Path]:
    """A temporary folder beside `out` for the stages' files, removed after."""
    parent = ensure_folder(out.resolve().parent)
    try:
        work = tempfile.TemporaryDirectory(dir=parent, prefix=f".{out.name}.work.")
    except OSError as e:
        raise DataFileError(str(out), f"cannot write the results ({e.strerror or e})") from e
    with work as path:
        yield Path(path)
