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


def _problem_inputs(a: argparse.Namespace):
    """(motion, coordinates, t0, t1, loads, id_file) from the solve/static
    arguments or from an example."""
    from mrsolve.kinematics.pipeline import load_motion

    if getattr(a, "example", None):
        from .examples import example

        ex = example(a.example)
        motion = load_motion(ex.path("model"), ex.path("ik"))
        return motion, ex.coordinates, ex.t0, ex.t1, ex.path("loads"), None
    if not a.loads and not a.id:
        raise _UsageError("give --loads LOADS.xml or --id ID.sto")
    motion = load_motion(a.model, a.ik, ignore_unsupported=a.ignore_unsupported)
    times = motion.table.times
    coords = tuple(c.strip() for c in a.coordinates.split(",") if c.strip())
    t0 = times[0] if a.t0 is None else a.t0
    t1 = times[-1] if a.t1 is None else a.t1
    return motion, coords, t0, t1, a.loads, a.id


def _build(a: argparse.Namespace):
    from mrsolve.models.exceptions import DataFileError

    from .problem import Bounds, build_problem

    motion, coords, t0, t1, loads, id_file = _problem_inputs(a)
    muscles = tuple(m for m in (a.muscles or "").split(",") if m) or None
    try:
        problem = build_problem(
            motion,
            coords,
            t0,
            t1,
            loads=loads,
            id_file=id_file,
            muscles=muscles,
            cutoff_hz=None if a.cutoff < 0 else a.cutoff,
            curves=a.curves,
            bounds=Bounds(activation=(a.min_activation, 1.0)),
        )
    except KeyError as e:
        raise DataFileError(motion.model.source, str(e.args[0])) from None
    print(
        f"problem: {problem.n_muscles} muscles, {problem.n_coordinates} coordinates "
        f"({', '.join(problem.coordinates)}), {t0} s to {t1} s "
        f"(solved {problem.solve_t0:.4f} s to {problem.solve_t1:.4f} s)"
    )
    return problem


def _cmd_solve(a: argparse.Namespace) -> int:
    from .solver import SolverOptions, solve

    started = time.perf_counter()
    problem = _build(a)
    sol = solve(
        problem,
        formulation_number=a.formulation,
        transcription=a.transcription,
        intervals=a.intervals,
        degree=a.degree,
        guess=a.guess,
        options=SolverOptions(
            linear_solver=a.linear_solver, verbose=not a.quiet, decompose=not a.whole
        ),
    )
    out = Path(a.out or Path("out") / (a.example or "solve"))
    paths = sol.write(out, {"guess": a.guess})
    for p in paths:
        print(f"wrote {p}")
    print(
        f"formulation {a.formulation}, {a.transcription} {a.intervals} intervals, guess {a.guess}: "
        f"{sol.status} in {sol.iterations} iterations"
        + (f" (blocks: {'+'.join(str(b['iterations']) for b in sol.blocks)})" if sol.blocks else "")
        + f", objective {sol.objective:.6g}, "
        f"max |reserve| {abs(sol.reserves).max():.3g} N m, build {sol.build_seconds:.2f} s, "
        f"solve {sol.solve_seconds:.2f} s (total {time.perf_counter() - started:.2f} s)"
    )
    print(f"results in {out.resolve()}")
    code = 0 if sol.converged else 1
    if getattr(a, "view", False):
        _show_folder(out, wait=not a.no_wait)
    return code


def _cmd_static(a: argparse.Namespace) -> int:
    import json

    from mrsolve.kinematics.pipeline import write_tables

    from .static_optimization import static_optimization

    started = time.perf_counter()
    problem = _build(a)
    times = problem.data.times
    keep = (times >= problem.t0 - 1e-9) & (times <= problem.t1 + 1e-9)
    so = static_optimization(problem, times[keep], verbose=not a.quiet)
    out = Path(a.out or Path("out") / ((a.example or "static") + "_static"))
    paths = write_tables(out, so.tables())
    summary = {
        "method": "static optimization",
        "converged": so.converged,
        "ipopt_status": so.status,
        "iterations": so.iterations,
        "objective": so.objective,
        "solve_seconds": round(so.solve_seconds, 4),
        "max_abs_reserve": float(abs(so.reserves).max()),
        "muscles": list(so.muscles),
        "coordinates": list(so.coordinates),
        "source": problem.source,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    for p in [*paths, out / "summary.json"]:
        print(f"wrote {p}")
    print(
        f"static optimization: {so.status}, {so.times.size} frames in {so.solve_seconds:.2f} s "
        f"(total {time.perf_counter() - started:.2f} s); results in {out.resolve()}"
    )
    return 0 if so.converged else 1


def _show_folder(folder: Path, wait: bool, open_browser: bool = False, **scene_options) -> int:
    """Build the scene of a solve's output folder, send it to a new local
    Meshcat server, print its URL and (with `wait`) serve until Ctrl-C."""
    from mrsolve.viz.live import show, stop
    from mrsolve.viz.scene import scene_for

    started = time.perf_counter()
    scene = scene_for(folder, legend=True, **scene_options)
    vis = show(scene, open_browser=open_browser)
    st = scene.stats
    print(
        f"scene of {folder}: {st['frames']} frames, {st['muscles']} muscles "
        f"({st['solved_muscles']} solved), built in {time.perf_counter() - started:.2f} s"
    )
    print(f"open {vis.url()}")
    if wait:
        print("serving until Ctrl-C")
        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            print("stopped")
    stop(vis)
    return 0


def _cmd_view(a: argparse.Namespace) -> int:
    options = {"frames": a.frames, "thickness": not a.no_thickness}
    if not a.html:
        return _show_folder(Path(a.folder), not a.no_wait, a.open, **options)
    from mrsolve.viz.html import write_html
    from mrsolve.viz.scene import scene_for

    started = time.perf_counter()
    scene = scene_for(a.folder, **options)
    path = write_html(scene, a.html)
    st = scene.stats
    print(
        f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB: {st['frames']} frames, "
        f"{st['muscles']} muscles, {st['meshes']} meshes) in {time.perf_counter() - started:.2f} s"
    )
    return 0


def _cmd_plot(a: argparse.Namespace) -> int:
    from mrsolve.viz.plots import plot_results

    started = time.perf_counter()
    folders = [*a.folders, *a.compare]
    out = Path(a.out) if a.out else Path(folders[0]) / "plots"
    static = False if a.no_static else a.static
    formats = tuple(f.strip() for f in a.format.split(",") if f.strip())
    for p in plot_results(folders, out, static=static, formats=formats):
        print(f"wrote {p}")
    print(f"done in {time.perf_counter() - started:.2f} s")
    return 0


def _verify_settings_from_folder(a: argparse.Namespace):
    """(problem, verify settings, output folder) of a solve's output folder."""
    import json

    from mrsolve.models.exceptions import DataFileError

    from .guess import GUESSES
    from .verification import problem_from_summary

    given = [
        "--" + k.replace("_", "-")
        for k in ("formulations", "intervals", "min_activation", "transcription", "guess")
        if getattr(a, k) is not None
    ]
    if given:
        raise _UsageError(
            f"{', '.join(given)} only with --example (a folder's settings are its summary.json's)"
        )
    folder = Path(a.folder)
    path = folder / "summary.json"
    try:
        summary = json.loads(path.read_text())
    except FileNotFoundError:
        raise DataFileError(
            str(path), "not found; give the output folder of `mrsolve solve` or `mrsolve run`"
        ) from None
    except (OSError, json.JSONDecodeError) as e:
        raise DataFileError(str(path), f"cannot be read as JSON ({e})") from None
    problem = problem_from_summary(
        summary, where=str(path), ignore_unsupported=a.ignore_unsupported
    )
    try:
        settings = {
            "formulations": (int(summary["formulation"]),),
            "transcription": str(summary["transcription"]),
            "intervals": int(summary["intervals"]),
            "degree": int(summary.get("degree") or 3),
            "guess": summary["guess"] if summary.get("guess") in GUESSES else "arbitrary",
        }
    except (KeyError, TypeError, ValueError) as e:
        raise DataFileError(str(path), f"no valid {e} entry") from None
    print(
        f"problem: {problem.n_muscles} muscles, {problem.n_coordinates} coordinates "
        f"({', '.join(problem.coordinates)}), {problem.t0} s to {problem.t1} s "
        f"(solved {problem.solve_t0:.4f} s to {problem.solve_t1:.4f} s)"
    )
    return problem, settings, Path(a.out) if a.out else folder, summary


def _cmd_verify(a: argparse.Namespace) -> int:
    from .solver import SolverOptions
    from .verification import CHECKS, verify

    started = time.perf_counter()
    if (a.folder is None) == (a.example is None):
        raise _UsageError("give a solve's output folder or --example NAME, not both")
    checks = tuple(c.strip() for c in a.checks.split(",") if c.strip())
    for c in checks:
        if c not in CHECKS:
            raise _UsageError(f"unknown check {c!r}; choose from {', '.join(CHECKS)}")
    summary = None
    if a.folder is not None:
        problem, settings, out, summary = _verify_settings_from_folder(a)
    else:
        try:
            numbers = tuple(int(f) for f in (a.formulations or "3,4").split(",") if f.strip())
        except ValueError:
            raise _UsageError(f"--formulations: expected e.g. 3,4, not {a.formulations}") from None
        if not numbers or any(n not in (1, 2, 3, 4) for n in numbers):
            raise _UsageError(f"--formulations: numbers 1 to 4, got {a.formulations!r}")
        a.muscles, a.cutoff, a.curves = None, 6.0, "paper"
        a.min_activation = 0.0 if a.min_activation is None else a.min_activation
        problem = _build(a)
        settings = {
            "formulations": numbers,
            "transcription": a.transcription or "lgr",
            "intervals": a.intervals or 100,
            "degree": 3,
            "guess": a.guess or "arbitrary",
        }
        out = Path(a.out or Path("out") / f"{a.example}_verification")

    def progress(line: str) -> None:
        if not (a.quiet and line.startswith("  ")):
            print(f"[{time.perf_counter() - started:6.1f} s] {line}", flush=True)

    report = verify(
        problem,
        checks=checks,
        central=not a.no_central,
        options=SolverOptions(linear_solver=a.linear_solver, verbose=False),
        progress=progress,
        **settings,
    )
    if summary is not None and report.setup["solutions"]:
        again, before = report.setup["solutions"][0]["objective"], summary.get("objective")
        report.setup["summary_objective"] = before
        if before is not None and abs(again - before) > 1e-6 * max(1.0, abs(before)):
            print(
                f"warning: the re-solve's objective {again:.8g} differs from the summary's "
                f"{before:.8g}",
                file=sys.stderr,
            )
    for p in report.write(out):
        print(f"wrote {p}")
    for c in report.checks:
        print(f"  {'pass' if c.passed else 'FAIL'}  {c.name:8s} formulation {c.formulation}")
    print(
        f"verification {'passed' if report.passed else 'FAILED'}: "
        f"{sum(c.passed for c in report.checks)} of {len(report.checks)} checks in "
        f"{time.perf_counter() - started:.1f} s"
    )
    return 0 if report.passed else 1


class _UsageError(Exception):
    pass


def _ocp_args(p: argparse.ArgumentParser, example: bool) -> None:
    if example:
        p.add_argument("--example", required=True, help="gait10dof18musc or gait2392")
    else:
        p.add_argument("--model", required=True, help="OpenSim model (.osim)")
        p.add_argument("--ik", required=True, help="inverse kinematics motion (.mot/.sto)")
        p.add_argument("--loads", help="ExternalLoads (.xml) for inverse dynamics")
        p.add_argument("--id", help="inverse dynamics (.sto) to use instead of --loads")
        p.add_argument("--t0", type=float, help="start of the reported window [s]")
        p.add_argument("--t1", type=float, help="end of the reported window [s]")
        p.add_argument(
            "--coordinates", required=True, help="comma-separated coordinates to balance"
        )
    p.add_argument("--muscles", help="comma-separated muscles (default: all that span them)")
    p.add_argument("--cutoff", type=float, default=6.0, help="low-pass cutoff [Hz] (-1: none)")
    p.add_argument("--curves", default="paper", choices=("paper", "opensim"))
    p.add_argument("--min-activation", type=float, default=0.01, help="lower activation bound")
    p.add_argument("--out", help="output folder")
    p.add_argument("--quiet", action="store_true", help="do not show IPOPT's progress")


def _solver_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--formulation", type=int, default=3, choices=(1, 2, 3, 4))
    p.add_argument("--guess", default="arbitrary", choices=("arbitrary", "hot"))
    p.add_argument("--transcription", default="lgr", choices=("lgr", "trapezoidal"))
    p.add_argument("--intervals", type=int, default=100, help="mesh intervals (default 100)")
    p.add_argument("--degree", type=int, default=3, help="collocation degree (default 3)")
    p.add_argument("--linear-solver", default="mumps", help="IPOPT linear solver")
    p.add_argument(
        "--whole",
        action="store_true",
        help="one NLP for the whole problem (default: its independent blocks, e.g. the "
        "two legs, one after the other; same optimum)",
    )
    p.add_argument(
        "--view", action="store_true", help="show the result in a Meshcat viewer when solved"
    )
    p.add_argument("--no-wait", action="store_true", help="with --view: do not serve until Ctrl-C")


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

    p = sub.add_parser("solve", help="solve the muscle redundancy problem")
    _ocp_args(p, example=False)
    _solver_args(p)
    _flags(p)
    p.set_defaults(run=_cmd_solve, example=None)

    p = sub.add_parser("static", help="static optimization (rigid tendon)")
    _ocp_args(p, example=False)
    _flags(p)
    p.set_defaults(run=_cmd_static, example=None)

    p = sub.add_parser("run", help="solve an example end to end from the shared data")
    _ocp_args(p, example=True)
    _solver_args(p)
    _flags(p)
    p.set_defaults(run=_cmd_solve)

    p = sub.add_parser(
        "verify",
        help="check a solution: costate (Table 5), static-dynamic limit, mesh accuracy",
        description="Re-solve a solve's problem (its output folder's summary.json) or an "
        "example and run the paper's verification checks; writes verification.json and "
        "verification.md; exit code 0 when every check passes, 1 when one fails.",
    )
    p.add_argument("folder", nargs="?", help="output folder of `mrsolve solve` or `mrsolve run`")
    p.add_argument("--example", choices=("gait10dof18musc", "gait2392"), help="verify an example")
    p.add_argument(
        "--checks", default="costate,limit,mesh", help="comma-separated checks (default: all)"
    )
    p.add_argument("--formulations", help="with --example: comma-separated (default 3,4)")
    p.add_argument("--intervals", type=int, help="with --example: mesh intervals (default 100)")
    p.add_argument(
        "--min-activation", type=float, help="with --example: lower activation bound (default 0)"
    )
    p.add_argument("--transcription", choices=("lgr", "trapezoidal"), help="with --example")
    p.add_argument("--guess", choices=("arbitrary", "hot"), help="with --example")
    p.add_argument(
        "--no-central",
        action="store_true",
        help="costate check: skip the diagnostic central differences (2 of its 3 re-solves)",
    )
    p.add_argument("--linear-solver", default="mumps", help="IPOPT linear solver")
    p.add_argument("--out", help="output folder (default: the folder verified)")
    p.add_argument("--quiet", action="store_true", help="show only which check is running")
    _flags(p)
    p.set_defaults(run=_cmd_verify)

    p = sub.add_parser("fk", help="body origins and rotations in ground")
    _common(p)
    _flags(p)
    p.set_defaults(run=_cmd_fk)

    p = sub.add_parser(
        "view",
        help="show a solve's result: skeleton, muscles colored by activation, forces",
        description="Show a solve's output folder (model and motion from its summary.json) "
        "in a Meshcat viewer, or write it as one self-contained HTML file.",
    )
    p.add_argument("folder", help="a solve's output folder")
    p.add_argument("--html", metavar="FILE.html", help="write a self-contained HTML page instead")
    p.add_argument("--no-wait", action="store_true", help="print the URL and exit (no serving)")
    p.add_argument("--open", action="store_true", help="open the viewer in a web browser")
    p.add_argument(
        "--frames", type=int, help="resample the window at N frames (default: the solve's times)"
    )
    p.add_argument(
        "--no-thickness", action="store_true", help="one tube radius (not by tendon force)"
    )
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.set_defaults(run=_cmd_view)

    p = sub.add_parser(
        "plot",
        help="figures of solutions: excitations, static vs dynamic activations, forces, reserves",
    )
    p.add_argument("folders", nargs="+", help="solve output folders (overlaid)")
    p.add_argument(
        "--compare", action="append", default=[], metavar="DIR", help="another solution to overlay"
    )
    p.add_argument("--out", help="folder for the figures (default: FIRST_DIR/plots)")
    p.add_argument(
        "--static", metavar="DIR", help="static optimization output folder (default: computed)"
    )
    p.add_argument("--no-static", action="store_true", help="no static optimization curves")
    p.add_argument("--format", default="png,pdf", help="comma-separated file types (png,pdf)")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.set_defaults(run=_cmd_plot)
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
        except _UsageError as e:
            parser.error(str(e))
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return 130


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"warning: {message}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
