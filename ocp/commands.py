"""The ocp layer's commands: ``mrsolve solve``, ``static``, ``run``,
``verify`` and ``batch``."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from mrsolve.models.commandline import DefaultsFormatter, UsageError, add_flags, output_folder

__all__ = ["register"]

FORMULATION_HELP = (
    "1: tendon force state, explicit; 2: fiber length state, explicit; "
    "3: tendon force state, implicit (the default: fastest and robust); "
    "4: fiber length state, implicit"
)


def _bounds(a: argparse.Namespace):
    """The Bounds of --min-activation and the --bound options."""
    from dataclasses import fields

    from mrsolve.models.exceptions import OptionError

    from .problem import Bounds

    known = {f.name for f in fields(Bounds)}
    changes = {"activation": (a.min_activation, 1.0)}
    for text in a.bound:
        name, _, pair = text.partition("=")
        if name not in known:
            raise OptionError("bound", text, f"NAME=MIN,MAX with NAME one of {', '.join(known)}")
        try:
            lo, hi = (float(v) for v in pair.split(","))
        except ValueError:
            raise OptionError("bound", text, "NAME=MIN,MAX with two numbers") from None
        changes[name] = (lo, hi)
    return Bounds(**changes)


def _spec(a: argparse.Namespace):
    """The problem spec of the solve/static/run arguments."""

    common = {
        "muscles": tuple(m.strip() for m in (a.muscles or "").split(",") if m.strip()) or None,
        "cutoff_hz": a.cutoff,
        "curves": a.curves,
        "pad_frames": a.pad,
        "bounds": _bounds(a),
        "weight": a.weight,
        "max_reserve": a.max_reserve,
        "tau_a": a.tau_a,
        "tau_d": a.tau_d,
        "rigid_tendons": a.rigid_tendons,
        "ignore_unsupported": a.ignore_unsupported,
    }
    if getattr(a, "example", None):
        from .examples import example

        return example(a.example).spec(**common)
    from .problem import ProblemSpec

    coords = tuple(c.strip() for c in a.coordinates.split(",") if c.strip())
    return ProblemSpec(
        model=a.model,
        motion=a.ik,
        coordinates=coords,
        t0=a.t0,
        t1=a.t1,
        loads=a.loads,
        id_file=a.id,
        **common,
    )


#: With --quiet, IPOPT's progress at most once in this many seconds [s].
QUIET_PROGRESS_SECONDS = 5.0


class _QuietProgress:
    """IPOPT's progress in one line at most every QUIET_PROGRESS_SECONDS."""

    def __init__(self) -> None:
        self.started = self.last = time.perf_counter()

    def __call__(self, iteration: int, objective: float, violation: float) -> None:
        now = time.perf_counter()
        if now - self.last >= QUIET_PROGRESS_SECONDS:
            self.last = now
            print(
                f"IPOPT iteration {iteration} after {now - self.started:.0f} s: objective "
                f"{objective:.6g}, largest constraint violation {violation:.2g}",
                flush=True,
            )


def _describe(problem, quiet: bool = False) -> None:
    from mrsolve.kinematics.path_switches import switch_report

    if quiet:
        return
    print(
        f"problem: {problem.n_muscles} muscles, {problem.n_coordinates} coordinates "
        f"({', '.join(problem.coordinates)}), {problem.t0} s to {problem.t1} s "
        f"(solved {problem.solve_t0:.4f} s to {problem.solve_t1:.4f} s)"
    )
    for line in switch_report(list(problem.path_switches)):
        print(line)


def _solver_options(a: argparse.Namespace, **changes):
    from .solver import SolverOptions

    return SolverOptions(
        linear_solver=a.linear_solver,
        tolerance=a.tolerance,
        max_iterations=a.max_iterations,
        **changes,
    )


def _solve(a: argparse.Namespace) -> int:
    from .output import check_output_folder, write_solution
    from .problem import build_problem
    from .solver import solve
    from .transcription import make

    started = time.perf_counter()
    out = output_folder(a.out, Path("out") / (getattr(a, "example", None) or "solve"))
    check_output_folder(out)
    spec = _spec(a)
    tr = make(a.transcription, a.intervals, a.degree)
    options = _solver_options(
        a,
        verbose=not a.quiet,
        decompose=not a.whole,
        infeasible=a.infeasible,
        progress=_QuietProgress() if a.quiet else None,
    )
    problem = build_problem(spec)
    _describe(problem, a.quiet)
    sol = solve(
        problem, formulation=a.formulation, transcription=tr, guess=a.guess, options=options
    )
    written = write_solution(out, sol)
    for p in written if not a.quiet else ():
        print(f"wrote {p}")
    if not sol.converged:
        print(f"{sol.status}: the largest violations and active bounds of the last iterate:")
        for line in sol.diagnosis.lines(3):
            print(f"  {line}")
        print(f"its iterate is in {out / 'failed_iterate'} (summary.json lists more)")
    blocks = f" (blocks: {'+'.join(str(b.iterations) for b in sol.blocks)})" if sol.blocks else ""
    print(
        f"formulation {a.formulation}, {a.transcription} {a.intervals} intervals, guess {a.guess}: "
        f"{sol.status} in {sol.iterations} iterations{blocks}, objective {sol.objective:.6g}, "
        f"max |reserve| {abs(sol.reserves).max():.3g} N m, build {sol.build_seconds:.2f} s, "
        f"solve {sol.solve_seconds:.2f} s (total {time.perf_counter() - started:.2f} s); "
        f"results in {out}"
    )
    a.result_folder = out
    return 0 if sol.converged else 1


def _static(a: argparse.Namespace) -> int:
    from .output import check_output_folder, write_static
    from .problem import build_problem
    from .static_optimization import static_optimization

    started = time.perf_counter()
    name = (getattr(a, "example", None) or "static") + "_static"
    out = check_output_folder(output_folder(a.out, Path("out") / name))
    problem = build_problem(_spec(a))
    _describe(problem, a.quiet)
    times = problem.data.times
    keep = (times >= problem.t0 - 1e-9) & (times <= problem.t1 + 1e-9)
    so = static_optimization(problem, times[keep], verbose=not a.quiet)
    written = write_static(out, so, problem)
    for p in written if not a.quiet else ():
        print(f"wrote {p}")
    print(
        f"static optimization: {so.status}, {so.times.size} frames in {so.solve_seconds:.2f} s "
        f"(total {time.perf_counter() - started:.2f} s); results in {out}"
    )
    a.result_folder = out
    return 0 if so.converged else 1


def _verify_folder(a: argparse.Namespace):
    """(problem, settings, output folder, summary) of a solve's output folder."""
    from .output import SUMMARY, problem_from_summary, read_result, solve_settings

    given = [
        "--" + k.replace("_", "-")
        for k in ("formulations", "intervals", "min_activation", "transcription", "guess")
        if getattr(a, k) is not None
    ]
    if given:
        raise UsageError(
            f"{', '.join(given)} only with --example (a folder's settings are its summary.json's)"
        )
    folder = Path(a.folder)
    result = read_result(folder)
    where = str(folder / SUMMARY)
    problem = problem_from_summary(result.summary, where=where)
    settings = solve_settings(result.summary, where=where)
    settings["formulations"] = (settings.pop("formulation"),)
    return problem, settings, output_folder(a.out, folder), result.summary


def _verify_example(a: argparse.Namespace):
    from .examples import example
    from .problem import Bounds, build_problem

    try:
        numbers = tuple(int(f) for f in (a.formulations or "3,4").split(",") if f.strip())
    except ValueError:
        raise UsageError(f"--formulations: expected e.g. 3,4, not {a.formulations}") from None
    if not numbers or any(n not in (1, 2, 3, 4) for n in numbers):
        raise UsageError(f"--formulations: numbers 1 to 4, got {a.formulations!r}")
    out = output_folder(a.out, Path("out") / f"{a.example}_verification")
    low = 0.0 if a.min_activation is None else a.min_activation
    problem = build_problem(example(a.example).spec(bounds=Bounds(activation=(low, 1.0))))
    settings = {
        "formulations": numbers,
        "transcription": a.transcription or "lgr",
        "intervals": a.intervals or 100,
        "degree": 3,
        "guess": a.guess or "arbitrary",
    }
    return problem, settings, out, None


def _verify(a: argparse.Namespace) -> int:
    from .output import add_files
    from .solver import SolverOptions
    from .verification import CHECKS, verify

    started = time.perf_counter()
    if (a.folder is None) == (a.example is None):
        raise UsageError("give a solve's output folder or --example NAME, not both")
    checks = tuple(c.strip() for c in a.checks.split(",") if c.strip())
    for c in checks:
        if c not in CHECKS:
            raise UsageError(f"unknown check {c!r}; choose from {', '.join(CHECKS)}")
    options = SolverOptions(linear_solver=a.linear_solver, verbose=False)
    if a.folder is not None:
        problem, settings, out, summary = _verify_folder(a)
    else:
        problem, settings, out, summary = _verify_example(a)
    _describe(problem)

    def progress(line: str) -> None:
        if not (a.quiet and line.startswith("  ")):
            print(f"[{time.perf_counter() - started:6.1f} s] {line}", flush=True)

    report = verify(
        problem,
        checks=checks,
        central=not a.no_central,
        options=options,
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
    for p in add_files(out, report.files()):
        print(f"wrote {p}")
    for c in report.checks:
        print(f"  {'pass' if c.passed else 'FAIL'}  {c.name:8s} formulation {c.formulation}")
    print(
        f"verification {'passed' if report.passed else 'FAILED'}: "
        f"{sum(c.passed for c in report.checks)} of {len(report.checks)} checks in "
        f"{time.perf_counter() - started:.1f} s"
    )
    return 0 if report.passed else 1


def _problem_args(p: argparse.ArgumentParser, example: bool) -> None:
    if example:
        from .examples import EXAMPLES

        p.add_argument("--example", required=True, help=f"one of {', '.join(EXAMPLES)}")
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
    p.add_argument(
        "--cutoff", type=float, default=6.0, help="low-pass cutoff [Hz] (negative: no filter)"
    )
    p.add_argument(
        "--pad",
        type=int,
        default=5,
        help="motion frames the solved window adds at each end, where the motion has them "
        "(the paper's 5)",
    )
    p.add_argument(
        "--curves",
        default="paper",
        choices=("paper", "opensim"),
        help="muscle curves: the paper's, or OpenSim's DeGrooteFregly2016Muscle",
    )
    p.add_argument("--min-activation", type=float, default=0.01, help="lower activation bound")
    p.add_argument("--weight", type=float, default=1000.0, help="weight of squared reserves")
    p.add_argument("--max-reserve", type=float, default=150.0, help="reserve torque T_max [N m]")
    p.add_argument(
        "--tau-a", type=float, help="activation time constant [s] (default: the paper's 0.015)"
    )
    p.add_argument(
        "--tau-d", type=float, help="deactivation time constant [s] (default: the paper's 0.060)"
    )
    p.add_argument(
        "--bound",
        action="append",
        default=[],
        metavar="NAME=MIN,MAX",
        help="a variable bound of the paper to change (repeatable): excitation, activation, "
        "reserve, tendon_force, fiber_length, u_f, u_v; e.g. --bound tendon_force=0,3",
    )
    p.add_argument(
        "--rigid-tendons",
        default="model",
        choices=("model", "all", "none"),
        help="which muscles have a rigid tendon: those whose model says "
        "ignore_tendon_compliance (default), all, none",
    )
    p.add_argument("--out", help="output folder (default: out/EXAMPLE, out/solve or out/static)")
    p.add_argument(
        "--quiet",
        action="store_true",
        help="print only the result line (and, for a long solve, a progress line at most "
        f"every {QUIET_PROGRESS_SECONDS:g} s)",
    )
    p.add_argument("--linear-solver", default="mumps", help="IPOPT linear solver")
    p.add_argument("--tolerance", type=float, default=1e-6, help="IPOPT tolerance")
    p.add_argument("--max-iterations", type=int, default=2000, help="IPOPT iterations")


def _solver_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--formulation", type=int, default=3, choices=(1, 2, 3, 4), help=FORMULATION_HELP
    )
    p.add_argument(
        "--guess",
        default="arbitrary",
        choices=("arbitrary", "hot", "paper"),
        help="initial guess: arbitrary (constants; the default), hot (from static "
        "optimization), paper (the paper's arbitrary guess as printed)",
    )
    p.add_argument(
        "--transcription",
        default="lgr",
        choices=("lgr", "trapezoidal"),
        help="Radau collocation (lgr) or the trapezoidal rule",
    )
    p.add_argument("--intervals", type=int, default=100, help="mesh intervals")
    p.add_argument("--degree", type=int, default=3, help="collocation degree")
    p.add_argument(
        "--infeasible",
        default="relax",
        choices=("error", "relax", "drop"),
        help="bounds that cannot hold at some frame (checked before solving): relax (the "
        "default) widens only those of the muscles concerned, with a warning; drop leaves "
        "those muscles out, with a warning; error stops",
    )
    p.add_argument(
        "--whole",
        action="store_true",
        help="one NLP for the whole problem (default: its independent blocks, e.g. the "
        "two legs, one after the other; same optimum)",
    )


def register(sub: argparse._SubParsersAction) -> None:
    defaults = DefaultsFormatter
    p = sub.add_parser(
        "solve", help="solve the muscle redundancy problem", formatter_class=defaults
    )
    _problem_args(p, example=False)
    _solver_args(p)
    add_flags(p)
    p.set_defaults(run=_solve, example=None)

    p = sub.add_parser(
        "static", help="static optimization (rigid tendon)", formatter_class=defaults
    )
    _problem_args(p, example=False)
    add_flags(p)
    p.set_defaults(run=_static, example=None)

    p = sub.add_parser(
        "run", help="solve an example end to end from the shared data", formatter_class=defaults
    )
    _problem_args(p, example=True)
    _solver_args(p)
    add_flags(p)
    p.set_defaults(run=_solve)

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
    p.add_argument("--formulations", help="with --example: comma-separated")
    p.add_argument("--intervals", type=int, help="with --example: mesh intervals")
    p.add_argument("--min-activation", type=float, help="with --example: lower activation bound")
    p.add_argument("--transcription", choices=("lgr", "trapezoidal"), help="with --example")
    p.add_argument("--guess", choices=("arbitrary", "hot", "paper"), help="with --example")
    p.add_argument(
        "--no-central",
        action="store_true",
        help="costate check: skip the diagnostic central differences (2 of its 3 re-solves)",
    )
    p.add_argument("--linear-solver", default="mumps", help="IPOPT linear solver")
    p.add_argument("--out", help="output folder (default: the folder verified)")
    p.add_argument("--quiet", action="store_true", help="show only which check is running")
    add_flags(p)
    p.set_defaults(run=_verify)

    _register_batch(sub)


# ---- mrsolve batch (ocp/batch.py) ---------------------------------------------------


def _batch(a: argparse.Namespace) -> int:
    from .batch import read_trials, run_batch

    out = output_folder(a.out)
    report = run_batch(
        read_trials(a.trials), out, workers=a.workers, scheduler=a.scheduler, force=a.force
    )
    failed = [r.trial for r in report.rows if r.status != "ok"]
    ran = sum(1 for r in report.rows if r.worker and not r.reused)
    listed = f" ({', '.join(failed[:5])}{' ...' if len(failed) > 5 else ''})" if failed else ""
    print(
        f"batch: {report.ok} of {len(report.rows)} trials ok, {len(failed)} failed{listed}, "
        f"{report.reused} from an earlier run; {ran} run in {report.seconds:.1f} s on "
        f"{report.workers} worker(s) ({60.0 * ran / report.seconds:.1f} trials per minute); "
        f"summary in {out / 'summary.csv'}"
    )
    return 0 if not failed else 1


def _register_batch(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "batch",
        help="solve many trials in parallel (dask.distributed)",
        formatter_class=DefaultsFormatter,
        description="Solve the trials of a batch file in parallel worker processes: a "
        "LocalCluster here, or the workers of a dask scheduler. TRIALS.toml has a [defaults] "
        "table and [[trial]] entries with a name and mrsolve solve's options by their long "
        "names (model, ik, loads or id, t0, t1, coordinates as a list, formulation = 4, ...); "
        "a trial's keys override the defaults. Each trial's results go to OUT/NAME/, a "
        "summary to OUT/summary.csv and .json as trials finish; trials whose results are "
        "complete are skipped (--force redoes them). Exit code 0 when every trial is ok, 1 "
        'when one failed. Needs dask: pip install "mrsolve[batch]".',
    )
    p.add_argument("trials", metavar="TRIALS.toml", help="the batch file")
    p.add_argument("--out", required=True, metavar="DIR", help="the batch's output folder")
    p.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="worker processes of the local cluster (default: one per core); with "
        "--scheduler, the workers to wait for (default 1)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="address of a running dask scheduler (tcp://HOST:PORT) instead of a local cluster",
    )
    p.add_argument("--force", action="store_true", help="redo trials that are complete already")
    add_flags(p, unsupported=False)
    p.set_defaults(run=_batch)
