"""The kinematics layer's commands: ``mrsolve geometry``, ``id``, ``fk``,
``ik`` and ``scale``."""

from __future__ import annotations

import argparse
import json
import time

from mrsolve.models.commandline import add_flags, output_folder, report_written

__all__ = ["register"]


def _motion(a: argparse.Namespace):
    from .pipeline import load_motion

    return load_motion(a.model, a.ik, ignore_unsupported=a.ignore_unsupported)


def _write(a: argparse.Namespace, files: dict, started: float) -> int:
    """Write tables (and text files, by name) into --out."""
    from mrsolve.models.files import ensure_folder, write_atomic

    from .storage import write_sto_files

    tables = {k: v for k, v in files.items() if not isinstance(v, str)}
    texts = {k: v for k, v in files.items() if isinstance(v, str)}
    written = write_sto_files(a.out, tables)
    written += [write_atomic(ensure_folder(a.out) / k, v) for k, v in texts.items()]
    report_written(written, started)
    return 0


def _geometry(a: argparse.Namespace) -> int:
    from .filtering import cutoff_frequency
    from .path_switches import describe_switches, switch_report
    from .pipeline import geometry_files, geometry_tables

    started = time.perf_counter()
    output_folder(a.out)
    cutoff = cutoff_frequency(a.cutoff)
    motion = _motion(a)
    geo, times = geometry_tables(motion, a.t0, a.t1, cutoff)
    print(f"{len(times)} frames, {len(motion.model.muscles)} muscles")
    rows = describe_switches(geo.switches, times, motion.model.coordinate_names)
    for line in switch_report(rows):
        print(line)
    files = geometry_files(motion, geo, times)
    if rows:
        files["path_switches.json"] = json.dumps(rows, indent=1) + "\n"
    return _write(a, files, started)


def _id(a: argparse.Namespace) -> int:
    from .filtering import cutoff_frequency
    from .pipeline import inverse_dynamics_table

    started = time.perf_counter()
    output_folder(a.out)
    cutoff = cutoff_frequency(a.cutoff)
    motion = _motion(a)
    table = inverse_dynamics_table(motion, a.loads, a.t0, a.t1, cutoff)
    print(f"{table.n_rows} frames, {len(table.labels)} coordinates")
    return _write(a, {"inverse_dynamics.sto": table}, started)


def _fk(a: argparse.Namespace) -> int:
    from .pipeline import body_tables

    started = time.perf_counter()
    output_folder(a.out)
    origins, rotations = body_tables(_motion(a), a.t0, a.t1)
    return _write(a, {"body_origins.sto": origins, "body_rotations.sto": rotations}, started)


class _Progress:
    """Prints the frames done, at most once a second."""

    def __init__(self, what: str) -> None:
        self.what, self.last = what, 0.0

    def __call__(self, done: int, total: int) -> None:
        now = time.perf_counter()
        if now - self.last >= 1.0 or done == total:
            self.last = now
            print(f"{self.what}: {done} of {total} frames", flush=True)


def _ik(a: argparse.Namespace) -> int:
    from mrsolve.models.commandline import UsageError

    from .ik_output import write_ik_results
    from .ik_setup import read_ik_setup
    from .inverse_kinematics import inverse_kinematics

    started = time.perf_counter()
    out = output_folder(a.out)
    setup = read_ik_setup(a.setup) if a.setup else None
    model = a.model or (setup.model_file if setup else None)
    markers = a.markers or (setup.marker_file if setup else None)
    if model is None or markers is None:
        raise UsageError("give --model and --markers (or a --setup that names them)")
    progress = None if a.quiet else _Progress("inverse kinematics")
    result = inverse_kinematics(model, markers, setup, a.t0, a.t1, progress)
    name = setup.output_motion_file.name if setup and setup.output_motion_file else "ik.mot"
    locations = bool(setup and setup.report_marker_locations)
    written = write_ik_results(out, result, name, marker_locations=locations)
    print(
        f"{result.times.size} frames: marker RMS error {1e3 * result.rms_error.mean():.2f} mm on "
        f"average, largest marker error {1e3 * result.max_error.max():.2f} mm"
    )
    report_written(written, started)
    return 0


def _scale(a: argparse.Namespace) -> int:
    from mrsolve.models.commandline import output_file
    from mrsolve.models.files import ensure_folder
    from mrsolve.models.osim_writer import write_osim

    from .scaling import scale_model

    started = time.perf_counter()
    out = output_file(a.out, ".osim")
    say = (lambda _line: None) if a.quiet else (lambda line: print(line, flush=True))
    result = scale_model(a.setup, a.model, say, static_pose=a.static_pose)
    ensure_folder(out.resolve().parent)
    report_written([write_osim(result.document, out)], started)
    return 0


def _common(p: argparse.ArgumentParser, loads: bool = False) -> None:
    p.add_argument("--model", required=True, help="OpenSim model (.osim)")
    p.add_argument("--ik", required=True, help="inverse kinematics motion (.mot/.sto)")
    if loads:
        p.add_argument("--loads", help="ExternalLoads (.xml) with its data file")
    p.add_argument("--t0", type=float, help="start time [s] (default: first frame)")
    p.add_argument("--t1", type=float, help="end time [s] (default: last frame)")
    p.add_argument("--out", required=True, help="output folder")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("geometry", help="muscle-tendon lengths, velocities and moment arms")
    _common(p)
    p.add_argument(
        "--cutoff",
        type=float,
        default=None,
        help="low-pass cutoff [Hz] of the coordinates for velocities (default: none)",
    )
    add_flags(p)
    p.set_defaults(run=_geometry)

    p = sub.add_parser("id", help="inverse dynamics generalized forces")
    _common(p, loads=True)
    p.add_argument(
        "--cutoff",
        type=float,
        default=6.0,
        help="low-pass cutoff [Hz] of the coordinates (default 6; negative: no filter)",
    )
    add_flags(p)
    p.set_defaults(run=_id)

    p = sub.add_parser("fk", help="body origins and rotations in ground")
    _common(p)
    add_flags(p)
    p.set_defaults(run=_fk)

    p = sub.add_parser(
        "ik",
        help="marker inverse kinematics (as OpenSim's IK tool): .trc in, .mot out",
        description="Solve, frame by frame, the weighted least squares OpenSim's "
        "InverseKinematicsTool solves (marker weights and coordinate tasks of the setup; "
        "locked, clamped and coupled coordinates). Writes the motion in OpenSim's .mot "
        "layout and the marker errors per frame.",
    )
    p.add_argument("--model", help="OpenSim model (.osim; default: the setup's)")
    p.add_argument("--markers", help="marker trajectories (.trc; default: the setup's)")
    p.add_argument("--setup", help="OpenSim IK setup (.xml): tasks, weights, time range")
    p.add_argument("--t0", type=float, help="start time [s] (default: the setup's, else first)")
    p.add_argument("--t1", type=float, help="end time [s] (default: the setup's, else last)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--quiet", action="store_true", help="do not show the frames done")
    add_flags(p, unsupported=False)
    p.set_defaults(run=_ik)

    p = sub.add_parser(
        "scale",
        help="scale a generic model to a subject (as OpenSim's ScaleTool): .osim out",
        description="Run an OpenSim scale setup: the marker set on the generic model, "
        "measurement-based and manual scale factors (body masses, inertias, joint frames, path "
        "points, wrap surfaces, markers; muscle fiber and tendon slack lengths by the path "
        "length ratio at the default pose), then marker placement on the static trial (its "
        "pose solved by inverse kinematics). Writes the scaled model, which OpenSim opens.",
    )
    p.add_argument("--model", help="generic OpenSim model (.osim; default: the setup's)")
    p.add_argument("--setup", required=True, help="OpenSim scale setup (.xml)")
    p.add_argument("--out", required=True, help="the scaled model to write (.osim)")
    p.add_argument(
        "--static-pose",
        help="place the markers at this pose (.mot/.sto: coordinates, or OpenSim's static "
        "pose states) instead of solving it",
    )
    p.add_argument("--quiet", action="store_true", help="do not show the steps")
    add_flags(p, unsupported=False)
    p.set_defaults(run=_scale)
