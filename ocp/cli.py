"""The ``mrsolve`` command line.

Every command reads its inputs fully and computes its results before writing
any file, so bad input never leaves half-written output. Errors in the
input print one line (file, element, what is wrong, what would be right) and
exit with code 2; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

from mrsolve.models.exceptions import MrsolveError

__all__ = ["main", "build_parser"]


def _cmd_convert(a: argparse.Namespace) -> int:
    from mrsolve.models.convert import convert

    c = convert(
        a.model,
        a.out,
        geometry_dirs=tuple(Path(p) for p in a.geometry),
        ignore_unsupported=a.ignore_unsupported,
    )
    print(f"wrote {c.urdf}")
    print(f"wrote {c.muscles}")
    print(f"wrote {len(c.meshes)} meshes in {c.urdf.parent / 'meshes'}")
    if c.missing_meshes:
        print(f"{len(c.missing_meshes)} mesh files not found (no visual for them)")
    return 0


def _motion(a: argparse.Namespace):
    from mrsolve.kinematics.pipeline import load_motion

    return load_motion(a.model, a.ik, ignore_unsupported=a.ignore_unsupported)


def _finish(a: argparse.Namespace, tables: dict, started: float) -> int:
    from mrsolve.kinematics.pipeline import write_tables

    paths = write_tables(a.out, tables)
    for p in paths:
        print(f"wrote {p}")
    print(f"done in {time.perf_counter() - started:.2f} s")
    return 0


def _cmd_geometry(a: argparse.Namespace) -> int:
    from mrsolve.kinematics.pipeline import geometry_files, geometry_tables

    started = time.perf_counter()
    motion = _motion(a)
    geo, times = geometry_tables(motion, a.t0, a.t1, a.cutoff)
    print(f"{len(times)} frames, {len(motion.model.muscles)} muscles")
    return _finish(a, geometry_files(motion, geo, times), started)


def _cmd_id(a: argparse.Namespace) -> int:
    from mrsolve.kinematics.pipeline import inverse_dynamics_table

    started = time.perf_counter()
    motion = _motion(a)
    cutoff = None if a.cutoff is not None and a.cutoff < 0 else a.cutoff
    table = inverse_dynamics_table(motion, a.loads, a.t0, a.t1, cutoff)
    print(f"{table.n_rows} frames, {len(table.labels)} coordinates")
    return _finish(a, {"inverse_dynamics.sto": table}, started)


def _cmd_fk(a: argparse.Namespace) -> int:
    from mrsolve.kinematics.pipeline import body_tables

    started = time.perf_counter()
    origins, rotations = body_tables(_motion(a), a.t0, a.t1)
    return _finish(a, {"body_origins.sto": origins, "body_rotations.sto": rotations}, started)


def _cmd_run(a: argparse.Namespace) -> int:
    from mrsolve.kinematics.pipeline import (
        geometry_files,
        geometry_tables,
        inverse_dynamics_table,
        load_motion,
    )
    from mrsolve.models.convert import cached_conversion

    from .examples import example

    started = time.perf_counter()
    ex = example(a.example)
    out = Path(a.out or Path("out") / ex.name)
    conv = cached_conversion(ex.path("model"))
    print(f"model {ex.path('model')} (converted: {conv.urdf})")
    motion = load_motion(ex.path("model"), ex.path("ik"))
    geo, times = geometry_tables(motion, ex.t0, ex.t1, cutoff_hz=6.0)
    tables = geometry_files(motion, geo, times)
    tables["inverse_dynamics.sto"] = inverse_dynamics_table(
        motion, ex.path("loads"), ex.t0, ex.t1, 6.0
    )
    print(f"{len(times)} frames from {ex.t0} s to {ex.t1} s, {len(motion.model.muscles)} muscles")
    a.out = out
    return _finish(a, tables, started)


def _common(p: argparse.ArgumentParser, loads: bool = False) -> None:
    p.add_argument("--model", required=True, help="OpenSim model (.osim)")
    p.add_argument("--ik", required=True, help="inverse kinematics motion (.mot/.sto)")
    if loads:
        p.add_argument("--loads", help="ExternalLoads (.xml) with its data file")
    p.add_argument("--t0", type=float, help="start time [s] (default: first frame)")
    p.add_argument("--t1", type=float, help="end time [s] (default: last frame)")
    p.add_argument("--out", required=True, help="output folder")


def _flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.add_argument(
        "--ignore-unsupported",
        action="store_true",
        help="drop wrap objects, constraints and passive forces with a warning",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mrsolve",
        description="Muscle redundancy solver for OpenSim models, without OpenSim.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("convert", help="convert an .osim model to URDF + muscle file + meshes")
    p.add_argument("model", help="OpenSim model (.osim)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument(
        "--geometry", action="append", default=[], help="extra folder to search for meshes"
    )
    _flags(p)
    p.set_defaults(run=_cmd_convert)

    p = sub.add_parser("geometry", help="muscle-tendon lengths, velocities and moment arms")
    _common(p)
    p.add_argument(
        "--cutoff",
        type=float,
        default=None,
        help="low-pass cutoff [Hz] of the coordinates for velocities (default: none)",
    )
    _flags(p)
    p.set_defaults(run=_cmd_geometry)

    p = sub.add_parser("id", help="inverse dynamics generalized forces")
    _common(p, loads=True)
    p.add_argument(
        "--cutoff",
        type=float,
        default=6.0,
        help="low-pass cutoff [Hz] of the coordinates (default 6; negative: no filter)",
    )
    _flags(p)
    p.set_defaults(run=_cmd_id)

    p = sub.add_parser("run", help="run an example end to end from the shared data")
    p.add_argument("--example", required=True, help="gait10dof18musc or gait2392")
    p.add_argument("--out", help="output folder (default: out/<example>)")
    _flags(p)
    p.set_defaults(run=_cmd_run)

    p = sub.add_parser("fk", help="body origins and rotations in ground")
    _common(p)
    _flags(p)
    p.set_defaults(run=_cmd_fk)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    a = parser.parse_args(argv)
    if a.command != "convert" and getattr(a, "cutoff", None) == 0:
        parser.error("--cutoff 0 Hz would flatten the motion; use a negative value for no filter")
    # Warnings go to stderr as one "warning: ..." line each, also when main()
    # runs inside a program (or test runner) that records warnings; the
    # caller's warning settings are restored afterwards.
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        warnings.showwarning = _show_warning
        try:
            return a.run(a)
        except MrsolveError as e:
            if a.debug:
                raise
            print(f"mrsolve {a.command}: error: {e}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return 130


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"warning: {message}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
