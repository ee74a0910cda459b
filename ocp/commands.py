"""The ocp layer's commands: ``mrsolve solve``, ``static``, ``run``,
``verify`` and ``batch``."""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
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


def _coordinates(a: argparse.Namespace) -> tuple[str, ...] | None:
    text = getattr(a, "coordinates", None)
    return tuple(c.strip() for c in text.split(",") if c.strip()) if text else None


def _spec_fields(a: argparse.Namespace) -> dict:
    """The ProblemSpec fields every problem command's options give."""
    return {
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
        **_informed(a),
    }


def problem_spec(a: argparse.Namespace):
    """The problem spec of the solve/static/run arguments."""
    common = _spec_fields(a)
    if getattr(a, "example", None):
        from .examples import example

        ex = example(a.example)
        # The example's own settings stand where the command line keeps
        # the defaults.
        keep = {k: v for k, v in common.items() if k not in ex.options or v != _DEFAULTS.get(k)}
        spec = ex.spec(**keep)
    else:
        from .problem import ProblemSpec

        coords = tuple(c.strip() for c in a.coordinates.split(",") if c.strip())
        spec = ProblemSpec(
            model=a.model,
            motion=a.ik,
            coordinates=coords,
            t0=a.t0,
            t1=a.t1,
            loads=a.loads,
            id_file=a.id,
            **common,
        )
    # The --emg-* options change the EMG of the command line or the
    # example's; without EMG they would be ignored.
    given = _emg_options_given(a)
    if given and spec.emg is None:
        from mrsolve.models.exceptions import OptionError

        name = next(iter(given))
        raise OptionError(
            f"emg-{name}",
            getattr(a, f"emg_{name}"),
            "EMG to apply it to: --emg and --emg-map, or an example with EMG",
        )
    return spec.with_(emg=replace(spec.emg, **given)) if given else spec


def _pair_option(name: str, text: str) -> tuple[float, float]:
    from mrsolve.models.exceptions import OptionError

    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise OptionError(name, text, "MIN,MAX (two numbers)") from None
    return lo, hi


def _informed(a: argparse.Namespace) -> dict:
    """The ProblemSpec fields of the EMG, ultrasound, estimation and cost
    options (only those given a value other than the default)."""
    from .parameters import parse_group
    from .tracking import EMGSpec, FiberLengthSpec, read_emg_map

    out = {
        "effort_weight": a.effort_weight,
        "activation_weight": a.activation_weight,
        "averaged_cost": a.averaged_cost,
    }
    if (a.emg is None) != (a.emg_map is None):
        raise UsageError("--emg and --emg-map go together (the EMG file and its channel map)")
    if a.emg is not None:
        out["emg"] = EMGSpec(
            a.emg,
            read_emg_map(a.emg_map),
            mode=a.emg_mode,
            bound=a.emg_bound,
            scale=_pair_option("emg-scale", a.emg_scale),
            weight=a.emg_weight,
        )
    if a.us is not None:
        out["fiber_lengths"] = FiberLengthSpec(a.us, a.us_weight)
    if a.estimate:
        out["estimate"] = tuple(parse_group(text) for text in a.estimate)
    return out


#: The defaults of the EMG options (an example's EMG settings stand where
#: the command line keeps them).
_EMG_DEFAULTS = {"mode": "track", "bound": 0.1, "scale": "0.01,5", "weight": 1.0}


def _emg_options_given(a: argparse.Namespace) -> dict:
    """The EMGSpec fields of the --emg-* options given a value other than
    the default (scale as a pair)."""
    given = {k: getattr(a, f"emg_{k}") for k in _EMG_DEFAULTS}
    given = {k: v for k, v in given.items() if v != _EMG_DEFAULTS[k]}
    if "scale" in given:
        given["scale"] = _pair_option("emg-scale", given["scale"])
    return given


#: The defaults of the problem options (an example's own settings replace
#: those not given on the command line).
_DEFAULTS = {
    "effort_weight": 1.0,
    "activation_weight": 0.0,
    "averaged_cost": False,
    "weight": 1000.0,
}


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


def solver_options(a: argparse.Namespace, **changes):
    """The SolverOptions of the parsed solver options (IPOPT tolerance,
    iterations, linear solver, ...), with `changes` on top."""
    from .solver import SolverOptions

    return SolverOptions(
        linear_solver=a.linear_solver,
        tolerance=a.tolerance,
        max_iterations=a.max_iterations,
        codegen=not getattr(a, "no_compile", False),
        **changes,
    )


def _study(a: argparse.Namespace) -> int:
    """An estimation example."""
    from .examples import STUDIES

    return _run_study(a, STUDIES[a.example](), Path("out") / a.example)


#: Keys of an ``mrsolve estimate --trial`` value.
TRIAL_KEYS = ("ik", "id", "loads", "us", "emg", "t0", "t1", "name")


def _trial(a: argparse.Namespace, text: str, number: int, what: str):
    """(name, ProblemSpec) of one --trial/--validate value."""
    from mrsolve.models.exceptions import OptionError

    from .problem import ProblemSpec
    from .tracking import EMGSpec, FiberLengthSpec, read_emg_map

    given = {}
    for item in text.split(","):
        key, sep, value = (x.strip() for x in item.partition("="))
        if not sep or key not in TRIAL_KEYS or not value:
            raise OptionError(what, text, f"KEY=VALUE,... with KEY one of {', '.join(TRIAL_KEYS)}")
        given[key] = value
    if "ik" not in given:
        raise OptionError(what, text, "an ik=MOTION.mot entry")
    fields = _spec_fields(a)
    if "emg" in given:
        if a.emg_map is None:
            raise OptionError(what, text, "emg= with --emg-map (the channels' muscles)")
        fields["emg"] = EMGSpec(
            given["emg"],
            read_emg_map(a.emg_map),
            mode=a.emg_mode,
            bound=a.emg_bound,
            scale=_pair_option("emg-scale", a.emg_scale),
            weight=a.emg_weight,
        )
    if "us" in given:
        fields["fiber_lengths"] = FiberLengthSpec(given["us"], a.us_weight)
    try:
        window = {k: float(given[k]) for k in ("t0", "t1") if k in given}
    except ValueError:
        raise OptionError(what, text, "t0= and t1= in seconds") from None
    spec = ProblemSpec(
        model=a.model,
        motion=given["ik"],
        coordinates=_coordinates(a),
        loads=given.get("loads"),
        id_file=given.get("id"),
        **window,
        **fields,
    )
    return given.get("name", f"trial_{number}"), spec


def _estimate(a: argparse.Namespace) -> int:
    from mrsolve.models.exceptions import OptionError

    from .study import Study

    if a.emg is not None:
        raise OptionError("emg", a.emg, "each trial's EMG as emg=FILE in its --trial")
    trials = tuple(_trial(a, t, k, "trial") for k, t in enumerate(a.trial, 1))
    held = tuple(_trial(a, t, k, "validate") for k, t in enumerate(a.validate, len(trials) + 1))
    names = [n for n, _ in trials + held]
    if len(set(names)) != len(names):
        raise OptionError("trial", ", ".join(names), "trials of different names")
    if not trials[0][1].estimate:
        raise OptionError("estimate", "none", "the parameters to estimate, P:MUSCLES=MIN,MAX")
    for name, spec in held:
        if spec.fiber_lengths is None:
            raise OptionError("validate", name, "a held-out trial with us=FILE to compare with")
    study = Study(trials, held, formulation=a.formulation or 3, guess=a.guess)
    return _run_study(a, study, Path("out") / "estimate")


def _run_study(a: argparse.Namespace, study, default_out: Path) -> int:
    """Estimate, validate, write the folder (:mod:`mrsolve.ocp.study`)."""
    from .output import check_output_folder, replace_output
    from .study import run_study, study_files

    started = time.perf_counter()
    out = check_output_folder(output_folder(a.out, default_out))
    if a.formulation is not None:
        study = replace(study, formulation=a.formulation)
    study = replace(study, guess=a.guess)
    options = solver_options(a, verbose=False, infeasible=a.infeasible)

    def progress(line: str) -> None:
        if not a.quiet:
            print(f"[{time.perf_counter() - started:6.1f} s] {line}", flush=True)

    result = run_study(study, options, progress)
    written = replace_output(out, study_files(out, result))
    if not a.quiet:
        for p in written:
            print(f"wrote {p}")
    for row in result.parameters():
        print(
            f"  {row['muscle']:12s} {row['parameter']:5s} {row['generic']:.5g} -> "
            f"{row['estimated']:.5g} (x {row['factor']:.4f})"
        )
    for name, v in result.validation_record().items():
        print(
            f"  held-out {name}: fiber length RMS {v['fiber_length_rms_generic']:.2f} mm "
            f"generic, {v['fiber_length_rms_estimated']:.2f} mm estimated"
        )
    est = result.estimate
    print(
        f"estimation from {len(study.trials)} trials: {est.status} in {est.iterations} "
        f"iterations, build {est.build_seconds:.2f} s, solve {est.solve_seconds:.2f} s "
        f"(total {time.perf_counter() - started:.2f} s); results in {out}"
    )
    a.result_folder = out
    converged = est.converged and all(v["converged"] for v in result.validation_record().values())
    return 0 if converged else 1


def _from_markers(a: argparse.Namespace, trial) -> int:
    """Scale, IK, ID and solve (:mod:`mrsolve.ocp.from_markers`)."""
    from .from_markers import run_from_markers
    from .output import check_output_folder

    started = time.perf_counter()
    name = (a.example or "from_markers") + ("_from_markers" if a.example else "")
    out = check_output_folder(output_folder(a.out, Path("out") / name))
    spec = _spec_fields(a)
    spec.pop("cutoff_hz")  # the trial's, for inverse dynamics and the problem alike
    options = solver_options(
        a,
        verbose=False,
        decompose=not a.whole,
        infeasible=a.infeasible,
        progress=_QuietProgress(),
    )
    say = (lambda line: None) if a.quiet else (lambda line: print(line, flush=True))
    result = run_from_markers(
        trial,
        out,
        spec=spec,
        solve_options={
            "formulation": a.formulation or 3,
            "transcription": _transcription(a),
            "guess": a.guess,
        },
        options=options,
        say=say,
    )
    sol = result.solution
    times = ", ".join(f"{s['stage']} {s['seconds']:.1f} s" for s in result.stages)
    print(
        f"from markers: {sol.status} in {sol.iterations} iterations, objective "
        f"{sol.objective:.6g}, max |reserve| {abs(sol.reserves).max():.3g} N m; {times} "
        f"(total {time.perf_counter() - started:.1f} s); results in {out}"
    )
    a.result_folder = out / "solve"
    return 0 if sol.converged else 1


class _Given(argparse.Action):
    """Stores an option's value and notes that it was given (``<dest>_given``):
    a default may stand where the option means nothing, a value given may not."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        setattr(namespace, f"{self.dest}_given", True)


def _transcription(a: argparse.Namespace):
    """The Transcription of --transcription, --intervals and --degree; a
    --degree given with the trapezoidal rule, which has none, is refused."""
    from mrsolve.models.exceptions import OptionError

    from .transcription import make

    if a.transcription == "trapezoidal" and getattr(a, "degree_given", False):
        raise OptionError(
            "degree",
            a.degree,
            "no --degree with --transcription trapezoidal (the trapezoidal rule has no "
            "degree; --degree is lgr's)",
        )
    return make(a.transcription, a.intervals, a.degree)


def _solve(a: argparse.Namespace) -> int:
    from .examples import STUDIES, example

    if getattr(a, "from_markers", False):
        trial = replace(example(a.example).marker_trial(), cutoff_hz=a.cutoff)
        return _from_markers(a, trial)
    if getattr(a, "example", None) in STUDIES:
        return _study(a)
    from .output import check_output_folder, write_solution
    from .problem import build_problem
    from .solver import solve

    started = time.perf_counter()
    out = output_folder(a.out, Path("out") / (getattr(a, "example", None) or "solve"))
    check_output_folder(out)
    spec = problem_spec(a)
    if a.formulation is None:
        from .examples import example

        a.formulation = example(a.example).formulation if a.example else 3
    tr = _transcription(a)
    options = solver_options(
        a,
        verbose=not a.quiet,
        decompose=not a.whole,
        infeasible=a.infeasible,
        progress=_QuietProgress() if a.quiet else None,
    )
    problem = build_problem(spec)
    _describe(problem, a.quiet)
    extra, subfolders = {}, {}
    if problem.emg is not None and (a.compare or a.example):
        # The same problem without its EMG, to show what the EMG changed.
        if not a.quiet:
            print("solving without the EMG first (for the comparison)", flush=True)
        baseline = solve(
            build_problem(spec.with_(emg=None)),
            formulation=a.formulation,
            transcription=tr,
            guess=a.guess,
            options=options,
        )
        subfolders[WITHOUT_EMG] = baseline
    sol = solve(
        problem, formulation=a.formulation, transcription=tr, guess=a.guess, options=options
    )
    if subfolders and sol.converged and subfolders[WITHOUT_EMG].converged:
        from .tracking import emg_comparison

        extra["emg_comparison"] = emg_comparison(sol, subfolders[WITHOUT_EMG])
        _print_comparison(extra["emg_comparison"])
    written = write_solution(out, sol, extra, subfolders)
    for p in written if not a.quiet else ():
        print(f"wrote {p}")
    if not sol.converged:
        print(f"{sol.status}: the largest violations and active bounds of the last iterate:")
        for line in sol.diagnosis.lines(3):
            print(f"  {line}")
        print(f"its iterate is in {out / 'failed_iterate'} (summary.json lists more)")
        if sol.diagnosis.advice:
            print(f"advice: {sol.diagnosis.advice}")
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


#: Subfolder of an EMG-informed solve's folder with the solution without EMG.
WITHOUT_EMG = "without_emg"


def _print_comparison(c: dict) -> None:
    def reserves(d):
        return ", ".join(f"{k} {v:.3g}" for k, v in d.items())

    def number(v):
        return "undefined" if v is None else f"{v:.3f}"

    print(
        f"EMG vs excitations: mean correlation {number(c['mean_correlation_without_emg'])} "
        f"without EMG, {number(c['mean_correlation_with_emg'])} with; mean RMS "
        f"{c['mean_rms_without_emg']:.3f} -> {c['mean_rms_with_emg']:.3f}; RMS reserves "
        f"[N m] {reserves(c['reserve_rms_without_emg'])} -> {reserves(c['reserve_rms_with_emg'])}"
    )


def _static(a: argparse.Namespace) -> int:
    from .output import FAILED_ITERATE, check_output_folder, write_static
    from .problem import build_problem
    from .static_optimization import static_optimization

    started = time.perf_counter()
    name = (getattr(a, "example", None) or "static") + "_static"
    out = check_output_folder(output_folder(a.out, Path("out") / name))
    spec = problem_spec(a)
    if spec.informed:
        raise UsageError(
            "static optimization takes no --emg, --us or --estimate (use mrsolve solve)"
        )
    # --tolerance, --max-iterations and --linear-solver are IPOPT's on the QP.
    options = solver_options(a)
    problem = build_problem(spec)
    _describe(problem, a.quiet)
    times = problem.data.times
    keep = (times >= problem.t0 - 1e-9) & (times <= problem.t1 + 1e-9)
    so = static_optimization(problem, times[keep], options=options, verbose=not a.quiet)
    written = write_static(out, so, problem)
    for p in written if not a.quiet else ():
        print(f"wrote {p}")
    if not so.converged:
        print(f"{so.status}: its iterate is in {out / FAILED_ITERATE} (not results)")
        for line in so.diagnosis.lines(3):
            print(f"  {line}")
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
        print(f"  {c.outcome}  {c.name:8s} formulation {c.formulation}")
    print(
        f"verification {'passed' if report.passed else 'FAILED'}: "
        f"{sum(c.passed for c in report.checks)} of {len(report.checks)} checks in "
        f"{time.perf_counter() - started:.1f} s"
    )
    return 0 if report.passed else 1


def _from_markers_files(a: argparse.Namespace) -> int:
    from .from_markers import MarkerTrial

    trial = MarkerTrial(
        scale_setups=tuple(a.scale_setup),
        markers=a.markers,
        ik_setup=a.ik_setup,
        loads=a.loads,
        coordinates=_coordinates(a),
        t0=a.t0,
        t1=a.t1,
        model=a.model,
        cutoff_hz=a.cutoff,
    )
    return _from_markers(a, trial)


def add_problem_options(p: argparse.ArgumentParser, example: bool | str) -> None:
    """The problem's options (files, window, coordinates, muscles, bounds,
    weights, EMG, ultrasound, estimation) on parser `p`: the input files
    when `example` is false, ``--example`` when it is true, the motion
    capture files for ``"markers"``, none for ``"estimate"`` (that command
    has its own). mrsolve batch reads its trials with these definitions."""
    if example == "markers":
        p.add_argument(
            "--scale-setup",
            action="append",
            required=True,
            metavar="SETUP.xml",
            help="an OpenSim ScaleTool setup; repeat to apply several in order (e.g. scaling, "
            "then marker placement), each to the model the one before wrote",
        )
        p.add_argument("--model", help="generic model (.osim; default: the first setup's)")
        p.add_argument("--markers", required=True, help="the trial's marker trajectories (.trc)")
        p.add_argument("--ik-setup", help="OpenSim IK setup (.xml): marker weights, tasks")
        p.add_argument("--loads", help="ExternalLoads (.xml) for inverse dynamics")
        p.add_argument("--t0", type=float, help="start of the reported window [s]")
        p.add_argument("--t1", type=float, help="end of the reported window [s]")
        p.add_argument(
            "--coordinates", required=True, help="comma-separated coordinates to balance"
        )
    elif example == "estimate":
        pass  # the model, coordinates and trials are the command's own
    elif example:
        from .examples import EXAMPLES, STUDIES

        p.add_argument(
            "--example", required=True, help=f"one of {', '.join([*EXAMPLES, *STUDIES])}"
        )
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
    _informed_args(p)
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
    p.add_argument(
        "--no-compile",
        action="store_true",
        help="evaluate the NLP's per-instant functions interpreted (default: compiled to C "
        "with the system's compiler, once per problem shape, kept in the cache)",
    )


def _informed_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("EMG, ultrasound and parameter estimation")
    g.add_argument("--emg", metavar="EMG.mot", help="processed EMG envelopes (.mot/.sto)")
    g.add_argument(
        "--emg-map",
        metavar="MAP",
        help="channel -> muscles, one 'CHANNEL = muscle[, copy...]' line each",
    )
    g.add_argument(
        "--emg-mode",
        default=_EMG_DEFAULTS["mode"],
        choices=("track", "bound", "driven"),
        help="track: weighted (excitation - scaled EMG)^2 in the cost; bound: activation "
        "within +-EMG-BOUND of the scaled EMG; driven: bound with 0",
    )
    g.add_argument(
        "--emg-bound",
        type=float,
        default=_EMG_DEFAULTS["bound"],
        help="the band's half-width [-]",
    )
    g.add_argument(
        "--emg-scale",
        default=_EMG_DEFAULTS["scale"],
        metavar="MIN,MAX",
        help="each channel's scale factor",
    )
    g.add_argument(
        "--emg-weight",
        type=float,
        default=_EMG_DEFAULTS["weight"],
        help="weight of EMG tracking",
    )
    g.add_argument("--us", metavar="US.mot", help="measured fiber lengths [mm], columns = muscles")
    g.add_argument("--us-weight", type=float, default=1.0, help="weight of fiber length tracking")
    g.add_argument(
        "--estimate",
        action="append",
        default=[],
        metavar="P:MUSCLES[=MIN,MAX]",
        help="estimate a scale factor of parameter P (l_M0, l_Ts or kT) shared by the "
        "comma-separated muscles, within MIN,MAX (default 0.5,1.5); repeatable, e.g. "
        "--estimate kT:med_gas_l,lat_gas_l=0.2,1.2",
    )
    g.add_argument("--effort-weight", type=float, default=1.0, help="weight of squared excitations")
    g.add_argument(
        "--activation-weight", type=float, default=0.0, help="weight of squared activations"
    )
    g.add_argument(
        "--averaged-cost",
        action="store_true",
        help="each cost term divided by its number of entries and by the window's duration "
        "(the MuscleRedundancySolver's weights then mean the same)",
    )


def add_solver_options(p: argparse.ArgumentParser) -> None:
    """The formulation, transcription, guess and IPOPT options on parser `p`."""
    p.add_argument(
        "--formulation",
        type=int,
        choices=(1, 2, 3, 4),
        help=FORMULATION_HELP + " (default: 3, or the example's)",
    )
    p.add_argument(
        "--compare",
        action="store_true",
        help="with --emg: also solve without the EMG (in the folder's without_emg/) and "
        "report how correlation, RMS and reserves change (examples with EMG always do)",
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
    p.add_argument(
        "--degree", type=int, default=3, action=_Given, help="collocation degree (lgr only)"
    )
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
    add_problem_options(p, example=False)
    add_solver_options(p)
    add_flags(p)
    p.set_defaults(run=_solve, example=None)

    p = sub.add_parser(
        "static", help="static optimization (rigid tendon)", formatter_class=defaults
    )
    add_problem_options(p, example=False)
    add_flags(p)
    # Static optimization's own IPOPT settings (static_optimization.py), tighter
    # than a dynamic solve's: --tolerance and --max-iterations change them.
    p.set_defaults(run=_static, example=None, tolerance=1e-10, max_iterations=200)

    p = sub.add_parser(
        "run", help="solve an example end to end from the shared data", formatter_class=defaults
    )
    add_problem_options(p, example=True)
    add_solver_options(p)
    p.add_argument(
        "--from-markers",
        action="store_true",
        help="start from the example's raw motion capture: scale, inverse kinematics, "
        "inverse dynamics, then solve (rajagopal2016)",
    )
    add_flags(p)
    p.set_defaults(run=_solve)

    p = sub.add_parser(
        "estimate",
        help="estimate muscle parameters from several trials in one NLP, check held-out ones",
        description="Muscle parameter factors (--estimate) estimated from the --trial trials "
        "at once (parameters shared, each trial its own states and controls), informed by "
        "their measured fiber lengths (us=) and/or EMG (emg=, with --emg-map); each "
        "--validate trial is then solved with the generic and the estimated parameters and "
        "its fiber lengths compared with its us= file. Writes estimation/, validation/, "
        "model_estimated.osim and summary.json (parameters, validation).",
        formatter_class=defaults,
    )
    p.add_argument("--model", required=True, help="OpenSim model (.osim)")
    p.add_argument("--coordinates", required=True, help="comma-separated coordinates to balance")
    p.add_argument(
        "--trial",
        action="append",
        required=True,
        metavar="ik=IK.mot,id=ID.sto,us=US.mot[,emg=EMG.mot,loads=X.xml,t0=S,t1=S,name=N]",
        help="an estimation trial (repeatable)",
    )
    p.add_argument(
        "--validate",
        action="append",
        default=[],
        metavar="ik=IK.mot,id=ID.sto,us=US.mot[,...]",
        help="a held-out trial (repeatable)",
    )
    add_problem_options(p, example="estimate")
    add_solver_options(p)
    add_flags(p)
    p.set_defaults(run=_estimate, example=None)

    p = sub.add_parser(
        "from-markers",
        help="scale, inverse kinematics, inverse dynamics and solve, from raw motion capture",
        description="From your motion capture to muscle forces, no OpenSim needed: each "
        "ScaleTool setup in turn, inverse kinematics of the trial, inverse dynamics with "
        "its loads, the muscle redundancy problem; each stage's output in its own folder "
        "(scale/, ik/, id/, solve/) and summary.json with each stage's time.",
        formatter_class=defaults,
    )
    add_problem_options(p, example="markers")
    add_solver_options(p)
    add_flags(p)
    p.set_defaults(run=_from_markers_files, example=None)

    p = sub.add_parser(
        "verify",
        help="check a solution: costate (Table 5), static-dynamic limit, mesh accuracy",
        description="Re-solve a solve's problem (its output folder's summary.json) or an "
        "example and run the paper's verification checks; writes verification.json and "
        "verification.md; exit code 0 when every check passes, 1 when one fails. A check that "
        "cannot be carried out fails with its reason; the others still run. A folder whose "
        "solve did not converge is refused (exit 2): there is no solution to verify.",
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


# ---- mrsolve batch (ocp/batch/) -----------------------------------------------------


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
