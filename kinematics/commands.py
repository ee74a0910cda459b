"""The kinematics layer's commands: ``mrsolve geometry``, ``id`` and ``fk``."""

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

    from .pipeline import write_tables

    tables = {k: v for k, v in files.items() if not isinstance(v, str)}
    texts = {k: v for k, v in files.items() if isinstance(v, str)}
    written = write_tables(a.out, tables)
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
