"""Speed of mrsolve's kinematics layer on gait2392 and rajagopal2016, and of
OpenSim on the same work.

A script, not a test. On ``gait2392/subject01_simbody.osim`` (92 muscles, 23
coordinates) with ``subject01_walk1_ik.mot`` and ``subject01_walk1_grf.xml``
(two ground reaction forces), over the 121 reference frames from 0.5 s to
2.5 s, and on ``rajagopal2016/subject_scaled_walk.osim`` (80 muscles, 42 of
them over 40 wrap cylinders, 39 coordinates, 2 couplers) with every frame
of ``ik_walk.mot`` (238) and ``grf_walk.xml``, it times

(a) muscle geometry: l_MT [m], v_MT [m/s] and the moment arms [m] of all 92
    muscles about all 23 coordinates, with
    :func:`mrsolve.kinematics.pipeline.geometry_tables` (velocities from the
    coordinates' quintic spline, unfiltered, as the ``geometry`` command does);
(b) inverse dynamics with :func:`mrsolve.kinematics.pipeline.inverse_dynamics_table`
    (coordinates low-passed at 6 Hz, both ground reaction forces applied).

File reading is excluded from (a) and (b): the model, the motion and the
loads are read first (``inverse_dynamics_table`` reads the loads file itself,
so its reader is replaced, for the timing only, by one returning the loads
read before). The model-load time (``read_osim`` + ``Skeleton.from_model``,
which parses the ``.osim`` and builds the Pinocchio model) and the reading
times are reported beside. Every figure is the best (minimum) wall-clock time
of ``--repeats`` runs [s].

When ``opensim`` is importable (optional; ``--no-opensim`` skips it), the same
run times OpenSim 4 on the same inputs:

* model load: ``Model(file)`` + ``initSystem()``;
* geometry, for each frame: every coordinate's ``setValue`` and
  ``setSpeedValue`` (the same q [rad, m] and qdot as mrsolve's), then
  ``realizeVelocity`` (which realizes the position stage), ``getLength`` and
  ``getLengtheningSpeed`` of every muscle and ``computeMomentArm`` of every
  muscle about every coordinate;
* inverse dynamics: what ``InverseDynamicsTool::run`` does between reading
  and writing files: a copy of the motion ``Storage``, ``pad``,
  ``lowpassIIR(6)``, degrees to radians, ``GCVSplineSet(5, ...)``, then
  ``InverseDynamicsSolver.solve(state, functions, t)`` at every frame, with
  the ExternalLoads in the model and the muscles disabled
  (``forces_to_exclude = muscles``);
* end to end (files in, results out): ``Model(file)`` +
  ``InverseDynamicsTool.run()`` (writes its ``.sto`` to a temporary folder)
  versus ``load_motion`` + ``inverse_dynamics_table`` from the files.

and prints the ratio OpenSim time / mrsolve time, and the largest
differences between the two programs' results (the same quantities: they
agree to round-off).

``--profile`` also prints a cProfile of mrsolve's geometry.
``--muscle-paths FILE`` times another implementation of
:func:`~mrsolve.kinematics.muscle_paths.path_geometry` (a copy of
``kinematics/muscle_paths.py``, e.g. the one before a change) in place of
the installed one, for before/after figures; the results of both are then
compared.

Usage::

    python benchmarks/kinematics_speed.py [--repeats 5] [--opensim-repeats 1]
        [--no-opensim] [--profile] [--data DIR] [--muscle-paths FILE]
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import importlib.util
import io
import os
import pstats
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any
from unittest import mock

import numpy as np
from mrsolve.kinematics import pipeline
from mrsolve.kinematics.external_loads import ExternalLoads, read_external_loads
from mrsolve.kinematics.motion import coordinate_values
from mrsolve.kinematics.pipeline import Motion, geometry_tables, inverse_dynamics_table
from mrsolve.kinematics.skeleton import Skeleton
from mrsolve.kinematics.storage import read_table
from mrsolve.models.osim import read_osim
from mrsolve.models.paths import data_dir

ID_CUTOFF = 6.0  # [Hz]
TARGET = 1.0  # [s], mrsolve's target for (a) and (b)
#: mrsolve's geometry must be this many times faster than OpenSim's.
SPEEDUP_TARGET = 100.0
#: (model, motion, loads, t0 [s], t1 [s]) under the data folder.
CASES = {
    "gait2392": (
        "gait2392/subject01_simbody.osim",
        "gait2392/subject01_walk1_ik.mot",
        "gait2392/subject01_walk1_grf.xml",
        0.5,
        2.5,
    ),
    "rajagopal2016": (
        "rajagopal2016/subject_scaled_walk.osim",
        "rajagopal2016/ik_walk.mot",
        "rajagopal2016/grf_walk.xml",
        0.0,
        2.37,
    ),
}


def best_of(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """Minimum wall-clock time [s] of `repeats` calls of `fn`, and its last result."""
    best, out = np.inf, None
    for _ in range(max(repeats, 1)):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best, out


# ---- mrsolve -------------------------------------------------------------------------
def time_mrsolve(data: Path, repeats: int, case: str) -> dict[str, Any]:
    """mrsolve's timings [s] and results."""
    MODEL, MOTION, LOADS, T0, T1 = CASES[case]
    r: dict[str, Any] = {"case": case}
    r["read_motion"], table = best_of(lambda: read_table(data / MOTION), repeats)
    r["read_loads"], loads = best_of(lambda: read_external_loads(data / LOADS), repeats)
    r["read_osim"], model = best_of(lambda: read_osim(data / MODEL), repeats)
    r["skeleton"], skel = best_of(lambda: Skeleton.from_model(model), repeats)
    r["load"] = r["read_osim"] + r["skeleton"]
    motion = Motion(model, table, coordinate_values(model, table))
    motion.skeleton  # built here, outside the geometry timings  # noqa: B018
    r["motion"] = motion

    r["geometry"], (geo, times) = best_of(lambda: geometry_tables(motion, T0, T1), repeats)
    r["geo"], r["geo_times"] = geo, times

    def preloaded(path: Any) -> ExternalLoads:
        return loads

    with mock.patch.object(pipeline, "read_external_loads", preloaded):
        r["id"], tau = best_of(
            lambda: inverse_dynamics_table(motion, data / LOADS, T0, T1, ID_CUTOFF), repeats
        )
    r["tau"] = tau

    def end_to_end():
        m = pipeline.load_motion(data / MODEL, data / MOTION)
        return inverse_dynamics_table(m, data / LOADS, T0, T1, ID_CUTOFF)

    r["id_end_to_end"], _ = best_of(end_to_end, repeats)
    # Inputs for OpenSim: mrsolve's q and qdot at the geometry frames.
    idx = motion.window(T0, T1)
    _, evaluate = pipeline.coordinate_splines(motion, None)
    r["q"], r["qd"] = motion.q[idx], evaluate(times, 1)
    return r


def profile_geometry(motion: Motion, case: str, n: int = 3, top: int = 15) -> str:
    """cProfile of `n` geometry_tables calls, sorted by own time."""
    _, _, _, t0, t1 = CASES[case]
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(n):
        geometry_tables(motion, t0, t1)
    prof.disable()
    out = io.StringIO()
    pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(top)
    return out.getvalue()


# ---- OpenSim -------------------------------------------------------------------------
def _import_opensim():
    try:
        import opensim
    except ImportError as exc:
        print(f"OpenSim not timed: cannot import opensim ({exc})")
        return None
    opensim.Logger.setLevelString("error")
    opensim.Logger.removeFileSink()  # no opensim.log in the working folder
    return opensim


def _state_slots(state, coords, speeds: bool) -> list[int]:
    """Index in the state's q (or u) of each coordinate's value (or speed),
    found by changing one at a time."""

    def values() -> np.ndarray:
        v = state.getU() if speeds else state.getQ()
        return np.array([v.get(i) for i in range(v.size())])

    def set_value(c, value: float) -> None:
        if speeds:
            c.setSpeedValue(state, value)
        else:
            c.setValue(state, value, False)

    slots = []
    for c in coords:
        before = values()
        old = c.getSpeedValue(state) if speeds else c.getValue(state)
        set_value(c, old + 0.125)
        changed = np.flatnonzero(values() != before)
        set_value(c, old)
        if changed.size != 1:
            raise RuntimeError(f"coordinate {c.getName()} moves {changed.size} state slots")
        slots.append(int(changed[0]))
    return slots


@contextlib.contextmanager
def _quiet_stdout():
    """Send the process's standard output (file descriptor 1, where OpenSim's
    C++ code prints) to /dev/null for the duration."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def time_opensim(osim, data: Path, mr: dict[str, Any], repeats: int) -> dict[str, Any]:
    """OpenSim's timings [s] and results, on mrsolve's frames and inputs."""
    MODEL, MOTION, LOADS, T0, T1 = CASES[mr["case"]]
    r: dict[str, Any] = {}
    model_file = str(data / MODEL)

    def load():
        m = osim.Model(model_file)
        return m, m.initSystem()

    r["load"], (model, state) = best_of(load, repeats)

    # (a) geometry.
    names = mr["motion"].model.coordinate_names
    cset, mset = model.getCoordinateSet(), model.getMuscles()
    coords = [cset.get(n) for n in names]
    muscles = [mset.get(n) for n in mr["motion"].model.muscle_names]
    movable = [k for k, c in enumerate(coords) if not c.getLocked(state)]
    q, qd = mr["q"], mr["qd"]

    def geometry():
        n, nm, nc = q.shape[0], len(muscles), len(coords)
        length, speed = np.zeros((n, nm)), np.zeros((n, nm))
        arm = np.zeros((n, nm, nc))
        for t in range(n):
            for k in movable:
                coords[k].setValue(state, q[t, k], False)
                coords[k].setSpeedValue(state, qd[t, k])
            model.realizeVelocity(state)
            for i, m in enumerate(muscles):
                length[t, i] = m.getLength(state)
                speed[t, i] = m.getLengtheningSpeed(state)
                for k, c in enumerate(coords):
                    arm[t, i, k] = m.computeMomentArm(state, c)
        return length, speed, arm

    r["geometry"], r["geo"] = best_of(geometry, repeats)

    # (b) inverse dynamics: the tool's computation without its file reading.
    id_model = osim.Model(model_file)
    for i in range(id_model.getMuscles().getSize()):
        id_model.getMuscles().get(i).set_appliesForce(False)
    # Locked coordinates have no free state slot to find; the generalized
    # forces are the same unlocked (the motion holds them at their values).
    for i in range(id_model.getCoordinateSet().getSize()):
        id_model.getCoordinateSet().get(i).set_locked(False)
    ext = osim.ExternalLoads(str(data / LOADS), True)
    ext.setDataFileName(str((data / LOADS).parent / ext.getDataFileName().strip()))
    id_model.addModelComponent(ext)
    id_state = id_model.initSystem()
    id_coords = [id_model.getCoordinateSet().get(n) for n in names]
    q_slot = _state_slots(id_state, id_coords, speeds=False)
    u_slot = _state_slots(id_state, id_coords, speeds=True)
    if q_slot != u_slot:
        raise RuntimeError("OpenSim's q and u orders differ; the benchmark assumes qdot = u")
    q_order = [names[k] for k in np.argsort(q_slot)]  # coordinate of each q slot
    motion_storage = osim.Storage(str(data / MOTION))
    frame_times = mr["tau"].times
    solver = osim.InverseDynamicsSolver(id_model)

    def inverse_dynamics():
        sto = osim.Storage(motion_storage)
        sto.pad(sto.getSize() // 2)
        sto.lowpassIIR(ID_CUTOFF)
        id_model.getSimbodyEngine().convertDegreesToRadians(sto)
        splines = osim.GCVSplineSet(5, sto)
        functions = osim.FunctionSet()  # in the state's q order, as the tool orders them
        for name in q_order:
            functions.cloneAndAppend(splines.get(name))
        out = np.zeros((frame_times.size, len(names)))
        for t, time_s in enumerate(frame_times):
            tau = solver.solve(id_state, functions, float(time_s))  # u order
            out[t] = [tau.get(k) for k in u_slot]
        return out

    r["id"], r["tau"] = best_of(inverse_dynamics, repeats)

    # End to end: the InverseDynamicsTool from files to its output file.
    with tempfile.TemporaryDirectory() as tmp:

        def tool_run():
            m = osim.Model(model_file)
            tool = osim.InverseDynamicsTool()
            tool.setModel(m)
            tool.setCoordinatesFileName(str(data / MOTION))
            tool.setExternalLoadsFileName(str(data / LOADS))
            tool.setLowpassCutoffFrequency(ID_CUTOFF)
            tool.setStartTime(T0)
            tool.setEndTime(T1)
            excluded = osim.ArrayStr()
            excluded.append("muscles")
            tool.setExcludedForces(excluded)
            tool.setResultsDir(tmp)
            tool.setOutputGenForceFileName("inverse_dynamics.sto")
            with _quiet_stdout():  # the tool prints the model summary
                ok = tool.run()
            if not ok:
                raise RuntimeError("InverseDynamicsTool.run() failed")

        r["id_end_to_end"], _ = best_of(tool_run, repeats)
    return r


# ---- report --------------------------------------------------------------------------
def _fmt(seconds: float | None) -> str:
    return "-" if seconds is None else f"{seconds:9.4f}"


def report(mr: dict[str, Any], os_: dict[str, Any] | None) -> str:
    n = mr["geo_times"].size
    nm = mr["geo"].length.shape[1]
    nc = mr["geo"].moment_arm.shape[2]
    rows = [
        ("model load (parse + build)", "load", "load"),
        (f"(a) geometry: {nm} muscles x {nc} coords x {n} frames", "geometry", "geometry"),
        (f"(b) inverse dynamics, {mr['tau'].n_rows} frames, 2 GRFs", "id", "id"),
        ("ID end to end (files in, result out)", "id_end_to_end", "id_end_to_end"),
    ]
    width = max(len(r[0]) for r in rows)
    lines = [
        f"{'':{width}s}  {'mrsolve [s]':>11s}  {'OpenSim [s]':>11s}  {'OpenSim/mrsolve':>15s}",
    ]
    for label, km, ko in rows:
        t_mr = mr[km]
        t_os = os_[ko] if os_ else None
        ratio = f"{t_os / t_mr:15.1f}" if t_os else f"{'-':>15s}"
        lines.append(f"{label:{width}s}  {_fmt(t_mr):>11s}  {_fmt(t_os):>11s}  {ratio}")
    lines.append("")
    lines.append(
        f"file reading, excluded above [s]: motion {mr['read_motion']:.4f}, "
        f"loads (xml + mot) {mr['read_loads']:.4f}; model load = read_osim "
        f"{mr['read_osim']:.4f} + Skeleton.from_model {mr['skeleton']:.4f}"
    )
    for key, what in (("geometry", "(a)"), ("id", "(b)")):
        ok = "meets" if mr[key] <= TARGET else "MISSES"
        lines.append(f"mrsolve {what} {mr[key]:.3f} s {ok} the {TARGET:g} s target")
    if os_:
        ratio = os_["geometry"] / mr["geometry"]
        ok = "meets" if ratio >= SPEEDUP_TARGET else "MISSES"
        lines.append(
            f"geometry {ratio:.0f}x faster than OpenSim: {ok} the {SPEEDUP_TARGET:g}x target"
        )
        geo = mr["geo"]
        length, speed, arm = os_["geo"]
        finite = np.isfinite(geo.moment_arm) & np.isfinite(arm)
        lines.append(
            "mrsolve vs OpenSim, max |difference|: "
            f"l_MT {np.abs(geo.length - length).max():.2e} m, "
            f"v_MT {np.abs(geo.velocity - speed).max():.2e} m/s (OpenSim's "
            "getLengtheningSpeed projects like computeMomentArm; ours is dl_MT/dt), "
            f"moment arms {np.abs(geo.moment_arm - arm)[finite].max():.2e} m (OpenSim's "
            "computeMomentArm, which is not -dl/dq for some wrapped muscles: "
            "benchmarks/opensim_moment_arms.md), "
            f"generalized forces {np.abs(mr['tau'].data - os_['tau']).max():.2e} N m or N "
            f"(largest {np.abs(os_['tau']).max():.0f})"
        )
    return "\n".join(lines)


def _load_module(path: Path):
    """Import a copy of muscle_paths.py as a submodule of mrsolve.kinematics
    (so that its relative imports resolve)."""
    name = f"mrsolve.kinematics._timed_{path.stem}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"{path}: not a Python module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="mrsolve runs per figure")
    parser.add_argument(
        "--opensim-repeats", type=int, default=1, help="OpenSim runs per figure (slow)"
    )
    parser.add_argument("--no-opensim", action="store_true", help="time mrsolve only")
    parser.add_argument("--profile", action="store_true", help="cProfile mrsolve's geometry")
    parser.add_argument("--data", type=Path, default=None, help="shared data folder")
    parser.add_argument(
        "--models", default=",".join(CASES), help=f"comma-separated, of {', '.join(CASES)}"
    )
    parser.add_argument(
        "--muscle-paths",
        type=Path,
        default=None,
        help="a copy of kinematics/muscle_paths.py whose path_geometry to time instead",
    )
    args = parser.parse_args(argv)
    data = args.data or data_dir()
    warnings.simplefilter("ignore")

    osim = None if args.no_opensim else _import_opensim()
    for case in args.models.split(","):
        if args.muscle_paths is not None:
            alternative = _load_module(args.muscle_paths)
            reference = time_mrsolve(data, 1, case)["geo"]
            with mock.patch.object(pipeline, "path_geometry", alternative.path_geometry):
                mr = time_mrsolve(data, args.repeats, case)
            diff = max(
                float(np.abs(getattr(mr["geo"], k) - getattr(reference, k)).max())
                for k in ("length", "velocity", "moment_arm")
            )
            print(
                f"path_geometry from {args.muscle_paths}; max |difference| from the installed "
                f"one's results: {diff:.3g}"
            )
        else:
            mr = time_mrsolve(data, args.repeats, case)
        os_ = time_opensim(osim, data, mr, args.opensim_repeats) if osim is not None else None
        _, _, _, t0, t1 = CASES[case]
        print(
            f"\n{case}, frames {t0} s to {t1} s; best of {args.repeats} (mrsolve), "
            f"{args.opensim_repeats if os_ else 0} (OpenSim{'' if os_ else ': not run'})"
        )
        print(report(mr, os_))
        if args.profile:
            print()
            print(profile_geometry(mr["motion"], case))
    return 0


if __name__ == "__main__":
    sys.exit(main())
