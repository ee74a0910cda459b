"""The muscle redundancy problem of De Groote et al. (2016) on the paper's
simple model (gait10dof18musc, one right gait cycle, 0.618 to 1.853 s).

- problem: :func:`build_problem` picks the 9 right-leg muscles, extends the
  solved window by 5 IK frames at each end, and balances the inverse
  dynamics torques of :func:`inverse_dynamics_table` at those frames (and
  nearly those of OpenSim's ID file when given ``id_file``);
- solves, on 50 LGR-3 intervals instead of the paper's 100 (behaviour, not
  the paper's numbers): formulations 1, 3, 4 converge from the arbitrary
  guess and 3, 4 from the hot start; reserves stay below 1 N m; equally
  bounded formulations (1 and 3) give the same excitations; 3 and 4 (bounded
  in tendon force and in fiber length respectively) are compared and their
  difference is explained; the moment balance (eq. 11) holds at the
  reported mesh points; the activations obey activation dynamics (eq. 2)
  under the excitations; without the 5-frame extension the initial Radau
  mesh point (states only) is not reported; formulation 2 from the
  arbitrary guess is run and its outcome recorded (the paper's finding is
  that it fails);
- static optimization: converges, balances every frame, respects the bounds;
- result files: :func:`mrsolve.ocp.output.write_solution` and the ``run``, ``solve`` (with
  ``--id``) and ``static`` commands, and a bad coordinate on the command
  line (exit code 2, one line).

Solutions are computed once per module and shared (see :func:`solved`).

The problem is not convex: with the initial and final states free, the
optimum near the ends of the solved window is only weakly determined (the
paper: "except for a short time interval of about 50 ms at the beginning
and end"), and different formulations or guesses can settle there at
slightly different local optima, which one depends even on round-off in
the geometry. Agreement is therefore required tightly in the interior of
the reported window (INTERIOR_MARGIN from its ends) and loosely over all of
it.

Figures observed when these tests were written (50 intervals, IPOPT with
MUMPS, monotone barrier update, METIS ordering): iterations 126 (F1), 40
(F3), 139 (F4) from the arbitrary guess, 53 (F3) and 39 (F4) from the hot
start; objectives 0.32240 (F1, F3) and 0.28822 (F4); max |reserve| 0.47 N m
(F1, F3), 0.46 N m (F4, 0.43 in the reported window); moment balance
residual <= 1e-12 N m. Excitation RMS differences: F1 vs F3 1.4e-7, hot vs
arbitrary 5e-12 (F3) and 1.1e-8 (F4), F3 vs F4 0.020. Formulation 2 from
the arbitrary guess: Restoration_Failed after 181 iterations. With IPOPT's
adaptive barrier update instead (the earlier setting) F1 from the
arbitrary guess settled at another optimum near t0 (objective 0.32266
against 0.32234 for F3; excitation RMS 7.3e-4 over the reported window,
3.5e-6 in its interior), hence the interior/whole-window split above, and
formulation 2 used up 2000 iterations uncapped (~100 s), hence its cap.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from mrsolve.kinematics.pipeline import (
    generalized_force_label,
    inverse_dynamics_table,
    load_motion,
)
from mrsolve.kinematics.storage import read_table
from mrsolve.muscles import activation_derivative
from mrsolve.ocp.examples import example
from mrsolve.ocp.output import static_tables, write_solution
from mrsolve.ocp.problem import MOMENT_ARM_THRESHOLD, build_problem
from mrsolve.ocp.solver import SolverOptions, solve
from mrsolve.ocp.static_optimization import static_optimization
from mrsolve.viz.cli import main

EXAMPLE = "gait10dof18musc"
RIGHT_LEG = (
    "hamstrings_r",
    "bifemsh_r",
    "glut_max_r",
    "iliopsoas_r",
    "rect_fem_r",
    "vasti_r",
    "gastroc_r",
    "soleus_r",
    "tib_ant_r",
)
#: The paper's number of IK frames added at each end of the window.
EXTEND_FRAMES = 5
#: Mesh intervals of the solves here (the paper's 100 take twice as long and
#: change nothing these tests look at).
INTERVALS = 50
#: Mesh intervals of the command-line runs (they only check the plumbing).
CLI_INTERVALS = 30
#: Formulation 2's iteration budget: more than the slowest converging
#: formulation needs from the same guess (F4: 139 to 160), a tenth of the
#: 2000 it can use up uncapped (~100 s).
F2_MAX_ITERATIONS = 200

#: The paper chose w = 1000 so that the reserves stay below 1 N m in walking
#: (it reports < 0.7 N m); we see 0.47 N m.
MAX_RESERVE = 1.0  # [N m]
#: Moment balance (eq. 11) at the solution: an equality constraint that IPOPT
#: satisfies to round-off once converged (seen: 3e-14 for F3, 1e-12 to 2.5e-9
#: for F4, whose tendon forces pass through the fiber length); 1e-6 N m.
BALANCE_TOL = 1e-6  # [N m]
#: Collocation of activation dynamics: da/dt reaches ~30 1/s; IPOPT leaves
#: defects of ~2e-7 1/s (its tol is 1e-6 on the scaled problem).
ACTIVATION_RATE_TOL = 1e-5  # [1/s]
#: IPOPT relaxes bounds by bound_relax_factor 1e-8 (relative, at least 1e-8).
BOUND_TOL = 1e-7
#: Excitations are compared in the interior of the reported window, this far
#: from its ends [s]: past the ~50 ms end effect of the free initial and
#: final states that the paper notes, beyond the 83 ms (5 frames) extension.
INTERIOR_MARGIN = 0.1
#: Same NLP optimum reached two ways (formulations 1 and 3, or hot and
#: arbitrary guesses), in the interior: differences are those of IPOPT's
#: tolerance 1e-6 (seen: <= 6.4e-6, 1e-8 with the monotone barrier); the
#: paper's "robustness" RMS values reach 1.2e-4.
SAME_OPTIMUM_RMS = 1e-4
#: The same over the whole reported window, end effects included (seen: up
#: to 7.3e-4, all of it within 0.1 s of t0, with the adaptive barrier; the
#: paper's mesh accuracy is 2.4e-3).
END_EFFECT_RMS = 3e-3
#: Relative objective difference between two routes to the same optimum: the
#: end effects above change the cost by up to 1e-3 (seen); < 1e-9 when the
#: same local optimum is found.
SAME_OPTIMUM_OBJECTIVE = 3e-3
#: Formulations 3 and 4 do not share their state bounds (F~T in [0, 5] versus
#: l~M in [0.2, 1.8]); "nearly identical" in the sense of the paper's Figure 4
#: (seen: 0.020).
F3_F4_RMS = 0.05
#: A result file keeps 10 significant digits (``.10g``) and times with 8
#: decimals.
FILE_RTOL, FILE_TIME_TOL = 1e-9, 1e-8


def _rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


def _interior(sol) -> np.ndarray:
    """Mask of the reported mesh points at least INTERIOR_MARGIN from the
    ends of the reported window."""
    p = sol.problem
    return (sol.times >= p.t0 + INTERIOR_MARGIN) & (sol.times <= p.t1 - INTERIOR_MARGIN)


def _assert_same_optimum(one, other, record_property=None) -> None:
    np.testing.assert_allclose(one.times, other.times)
    keep = _interior(one)
    assert keep.sum() > 0.7 * keep.size
    interior = _rms(one.excitations[keep], other.excitations[keep])
    whole = _rms(one.excitations, other.excitations)
    if record_property is not None:
        record_property("rms_interior", interior)
        record_property("rms_whole", whole)
    assert interior < SAME_OPTIMUM_RMS
    assert whole < END_EFFECT_RMS
    assert _rms(one.activations[keep], other.activations[keep]) < SAME_OPTIMUM_RMS
    assert one.objective == pytest.approx(other.objective, rel=SAME_OPTIMUM_OBJECTIVE)


# ---- fixtures ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ex():
    return example(EXAMPLE)


@pytest.fixture(scope="module")
def motion(ex):
    return load_motion(ex.path("model"), ex.path("ik"))


@pytest.fixture(scope="module")
def problem(ex, motion):
    return build_problem(ex.spec(), motion)


@pytest.fixture(scope="module")
def solved(problem):
    """``solved(formulation, guess)``: the solution on INTERVALS LGR-3
    intervals, computed on first use and shared by the module's tests."""
    cache = {}

    def get(number: int, guess: str = "arbitrary"):
        if (number, guess) not in cache:
            cache[number, guess] = solve(
                problem,
                formulation=number,
                intervals=INTERVALS,
                guess=guess,
                options=SolverOptions(verbose=False),
            )
        return cache[number, guess]

    return get


# ---- the problem ------------------------------------------------------------------------


def test_selects_the_nine_right_leg_muscles(problem, motion):
    assert tuple(problem.muscles.names) == RIGHT_LEG
    assert problem.coordinates == ("hip_flexion_r", "knee_angle_r", "ankle_angle_r")
    n = problem.data.times.size
    assert problem.data.length.shape == (n, 9)
    assert problem.data.velocity.shape == (n, 9)
    assert problem.data.moment_arm.shape == (n, 9, 3)
    assert problem.data.torque.shape == (n, 3)
    # Each selected muscle spans a coordinate; the left leg's nine do not.
    span = np.abs(problem.data.moment_arm).max(axis=(0, 2))
    assert np.all(span > MOMENT_ARM_THRESHOLD)
    left = [m for m in motion.model.muscle_names if m.endswith("_l")]
    assert len(left) == 9 and not set(left) & set(problem.muscles.names)


def test_window_extended_by_five_frames(problem, motion, ex):
    frames = motion.table.times
    inside = np.flatnonzero((frames >= ex.t0) & (frames <= ex.t1))
    i0, i1 = inside[0] - EXTEND_FRAMES, inside[-1] + EXTEND_FRAMES
    np.testing.assert_array_equal(problem.data.times, frames[i0 : i1 + 1])
    assert problem.solve_t0 == pytest.approx(frames[i0])
    assert problem.solve_t1 == pytest.approx(frames[i1])
    assert (problem.t0, problem.t1) == (ex.t0, ex.t1)
    assert problem.solve_t0 < problem.t0 and problem.solve_t1 > problem.t1


def test_torques_are_inverse_dynamics_at_those_frames(problem, motion, ex):
    table = inverse_dynamics_table(motion, ex.path("loads"), problem.solve_t0, problem.solve_t1)
    labels = [generalized_force_label(motion.model, c) for c in problem.coordinates]
    expected = np.column_stack([table.column(lab) for lab in labels])
    # One row per frame. The ID table reports at OpenSim's resampled grid,
    # which is offset from the IK frame times by ~1e-6 s; the torques differ
    # by at most that offset times their rate of change (the ground reaction
    # forces are not filtered, so the rate is large: ~1600 N m/s).
    assert table.n_rows == problem.data.times.size
    offset = np.abs(table.times - problem.data.times).max()
    assert offset < 2e-6
    rate = np.abs(np.gradient(expected, table.times, axis=0)).max()
    tol = 2.0 * rate * offset + 1e-9  # [N m]; 2x: the gradient underestimates peaks
    assert tol < 1e-2
    np.testing.assert_allclose(problem.data.torque, expected, rtol=0, atol=tol)


def test_torques_from_an_id_file(problem, motion, ex):
    """With OpenSim's ID file instead of the loads, the torques agree with
    ours to the parity of the kinematics layer (seen: 2e-4 N m)."""
    id_file = ex.path("model").parent / "subject01_walk_ID.sto"
    other = build_problem(ex.spec(loads=None, id_file=id_file), motion)
    np.testing.assert_array_equal(other.data.times, problem.data.times)
    np.testing.assert_allclose(other.data.torque, problem.data.torque, rtol=0, atol=1e-3)


# ---- solves ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("number", "guess"),
    [(1, "arbitrary"), (3, "arbitrary"), (4, "arbitrary"), (3, "hot"), (4, "hot")],
)
def test_converges(solved, number, guess, record_property):
    sol = solved(number, guess)
    record_property("iterations", sol.iterations)
    record_property("objective", sol.objective)
    assert sol.converged, f"formulation {number} from {guess}: {sol.status}"
    assert sol.status == "Solve_Succeeded"
    assert 0 < sol.iterations < 2000
    assert math.isfinite(sol.objective) and sol.objective > 0
    assert sol.guess == guess


@pytest.mark.parametrize("number", [1, 3, 4])
def test_reserves_below_one_newton_metre(solved, number):
    sol = solved(number)
    # Everywhere the controls live (the extension included), not just in
    # the reported window.
    every = np.abs(sol.controls()[-sol.problem.n_coordinates :]) * sol.problem.max_reserve
    assert every.max() < MAX_RESERVE
    assert np.abs(sol.reserves).max() < MAX_RESERVE


def test_equally_bounded_formulations_agree(solved, record_property):
    """Formulations 1 and 3 share their state bounds (F~T in [0, 5]); the
    bounds on u_F are not active, so they have the same optimum (up to the
    end effects, see the module's docstring)."""
    _assert_same_optimum(solved(1), solved(3), record_property)


@pytest.mark.parametrize("number", [3, 4])
def test_hot_and_arbitrary_guesses_agree(solved, number, record_property):
    _assert_same_optimum(solved(number, "hot"), solved(number), record_property)


def test_formulations_3_and_4_compared(solved, record_property):
    """Reported rather than required to match: F3 bounds the normalized tendon
    force below by 0, while F4's tendon force follows from the fiber length
    and may go slightly negative (the paper's f_pas is negative below the
    optimal fiber length, so a slack fiber pushes). F4 uses that freedom and
    reaches a lower cost; its excitations still nearly coincide with F3's."""
    three, four = solved(3), solved(4)
    rms = _rms(three.excitations, four.excitations)
    record_property("rms_excitations_3_vs_4", rms)
    record_property("objectives_3_4", (three.objective, four.objective))
    assert rms < F3_F4_RMS
    assert three.normalized_tendon_forces.min() > -BOUND_TOL
    assert four.normalized_tendon_forces.min() < 0.0
    assert four.objective < three.objective


@pytest.mark.parametrize("number", [1, 3, 4])
def test_moment_balance_at_mesh_points(solved, number):
    """Eq. 11 at the reported mesh points from the reported tendon forces and
    reserves and the problem's moment arms and torques."""
    sol = solved(number)
    p = sol.problem
    assert sol.times.size > 0
    assert sol.times[0] >= p.t0 and sol.times[-1] <= p.t1
    data = p.data.sample(sol.times)
    muscle = np.einsum("nmk,nm->nk", data.moment_arm, sol.tendon_forces)
    residual = muscle + sol.reserves - data.torque
    assert np.abs(residual).max() < BALANCE_TOL
    # The muscles, not the reserves, carry the torques.
    assert np.abs(data.torque).max() > 50.0
    assert np.abs(sol.reserves).max() < 0.01 * np.abs(data.torque).max()


def test_no_extension_reports_only_collocated_mesh_points(motion, ex):
    """Without the extension the solved window starts at t0, where Radau
    collocation has states but no controls and imposes no moment balance
    (the free initial state is off by ~90 N m there). That mesh point is not
    reported; every reported row balances."""
    frames = motion.table.times
    t0, t1 = frames[frames >= ex.t0][0], frames[frames <= ex.t1][-1]
    p = build_problem(ex.spec(t0=t0, t1=t1, pad_frames=0), motion)
    assert p.solve_t0 == t0
    sol = solve(p, intervals=CLI_INTERVALS, options=SolverOptions(verbose=False))
    assert sol.converged
    h = (p.solve_t1 - p.solve_t0) / CLI_INTERVALS
    assert sol.times[0] == pytest.approx(t0 + h)
    assert sol.times[-1] == pytest.approx(t1)
    assert sol.times.size == CLI_INTERVALS
    data = p.data.sample(sol.times)
    residual = (
        np.einsum("nmk,nm->nk", data.moment_arm, sol.tendon_forces) + sol.reserves - data.torque
    )
    assert np.abs(residual).max() < BALANCE_TOL


@pytest.mark.parametrize("number", [1, 3, 4])
def test_activation_dynamics_on_the_grid(solved, number):
    """The activation states interpolated on each interval (a polynomial
    through its d + 1 states, fitted here independently of the
    transcription's matrices) have at the collocation points the slope that
    eq. 2 gives for the excitations there."""
    sol = solved(number)
    t = sol.transcribed
    p = sol.problem
    m, d = p.n_muscles, t.transcription.degree
    a, e = sol.states()[:m], sol.controls()[:m]
    assert a.min() > p.bounds.activation[0] - BOUND_TOL and a.max() < 1.0 + BOUND_TOL
    assert e.min() > p.bounds.excitation[0] - BOUND_TOL and e.max() < 1.0 + BOUND_TOL
    ts = t.state_times
    worst = 0.0
    for k in range(t.transcription.intervals):
        cols = slice(k * d, k * d + d + 1)
        tau = ts[cols] - ts[k * d]
        coef = np.polynomial.polynomial.polyfit(tau, a[:, cols].T, d)
        slope = np.polynomial.polynomial.polyval(tau[1:], np.polynomial.polynomial.polyder(coef))
        # Control j of the interval sits at its state j + 1.
        ej, aj = e[:, k * d : (k + 1) * d], a[:, k * d + 1 : k * d + d + 1]
        rate = activation_derivative(p.muscles, ej.T, aj.T).T
        worst = max(worst, float(np.abs(slope - rate).max()))
    assert worst < ACTIVATION_RATE_TOL


def test_formulation_2_from_the_arbitrary_guess(problem, solved):
    """From the default arbitrary guess (fiber lengths kept where the tendon
    force is within its bounds) formulation 2 converges, to formulation 4's
    optimum (the same state bounds; F4's bound on u_v is not active)."""
    sol = solve(problem, formulation=2, intervals=INTERVALS, options=SolverOptions(verbose=False))
    assert sol.converged, sol.status
    _assert_same_optimum(sol, solved(4))


def test_formulation_2_from_the_papers_guess(problem, solved, record_property):
    """The paper's formulation 2 did not converge from its arbitrary guess.
    Recorded, not required: the outcome is an xfail with IPOPT's status, or,
    should it converge, it must agree with formulation 4."""
    sol = solve(
        problem,
        formulation=2,
        intervals=INTERVALS,
        guess="paper",
        options=SolverOptions(verbose=False, max_iterations=F2_MAX_ITERATIONS),
    )
    record_property("status", sol.status)
    record_property("iterations", sol.iterations)
    if not sol.converged:
        pytest.xfail(
            f"formulation 2, the paper's guess: {sol.status} after {sol.iterations} iterations "
            "(the paper's finding: it does not converge)"
        )
    _assert_same_optimum(sol, solved(4))


# ---- static optimization ------------------------------------------------------------------


@pytest.fixture(scope="module")
def static(problem):
    times = problem.data.times
    return static_optimization(problem, times[(times >= problem.t0) & (times <= problem.t1)])


def test_static_optimization(problem, static):
    so = static
    assert so.converged, so.status
    assert so.times.size == 74  # the IK frames within 0.618 to 1.853 s
    assert so.times[0] >= problem.t0 and so.times[-1] <= problem.t1
    assert so.muscles == tuple(problem.muscles.names)
    lo, hi = problem.bounds.activation
    assert so.activations.min() > lo - BOUND_TOL and so.activations.max() < hi + BOUND_TOL
    data = problem.data.sample(so.times)
    residual = (
        np.einsum("nmk,nm->nk", data.moment_arm, so.tendon_forces) + so.reserves - data.torque
    )
    assert np.abs(residual).max() < BALANCE_TOL
    assert np.abs(so.reserves).max() < MAX_RESERVE
    assert set(static_tables(so)) == {"activations.sto", "tendon_forces.sto", "reserves.sto"}


def test_static_optimization_default_times(problem):
    so = static_optimization(problem)
    assert so.converged
    np.testing.assert_array_equal(so.times, problem.data.times)


# ---- result files ---------------------------------------------------------------------------

RESULT_FILES = (
    "excitations.sto",
    "activations.sto",
    "tendon_forces.sto",
    "normalized_tendon_forces.sto",
    "fiber_lengths.sto",
    "reserves.sto",
)
SUMMARY_KEYS = {
    "formulation",
    "transcription",
    "intervals",
    "guess",
    "converged",
    "ipopt_status",
    "iterations",
    "objective",
    "build_seconds",
    "solve_seconds",
    "max_abs_reserve",
    "muscles",
    "coordinates",
}


def _check_results(out, muscles, coordinates, t0, t1) -> dict:
    """The six tables and the summary in `out`; returns the summary."""
    for name in RESULT_FILES:
        table = read_table(out / name)
        if name == "reserves.sto":
            assert table.labels == tuple(f"{c}_reserve" for c in coordinates)
        else:
            assert table.labels == tuple(muscles), name
        assert table.n_rows > 0 and np.all(np.isfinite(table.data))
        assert table.times[0] >= t0 - FILE_TIME_TOL and table.times[-1] <= t1 + FILE_TIME_TOL
    summary = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(summary)
    assert summary["muscles"] == list(muscles)
    assert summary["coordinates"] == list(coordinates)
    return summary


def test_solution_write(solved, tmp_path):
    sol = solved(3)
    paths = write_solution(tmp_path, sol)
    assert sorted(p.name for p in paths) == sorted([*RESULT_FILES, "summary.json"])
    p = sol.problem
    summary = _check_results(tmp_path, p.muscles.names, p.coordinates, p.t0, p.t1)
    assert summary["formulation"] == 3
    assert summary["transcription"] == "lgr"
    assert summary["intervals"] == INTERVALS
    assert summary["guess"] == "arbitrary"
    assert summary["converged"] is True
    assert summary["ipopt_status"] == sol.status
    assert summary["iterations"] == sol.iterations
    assert summary["objective"] == pytest.approx(sol.objective)
    assert summary["max_abs_reserve"] == pytest.approx(np.abs(sol.reserves).max())
    # The files hold the solution's values at its mesh points.
    for name, values in [
        ("excitations.sto", sol.excitations),
        ("activations.sto", sol.activations),
        ("tendon_forces.sto", sol.tendon_forces),
        ("normalized_tendon_forces.sto", sol.normalized_tendon_forces),
        ("fiber_lengths.sto", sol.fiber_lengths),
        ("reserves.sto", sol.reserves),
    ]:
        table = read_table(tmp_path / name)
        np.testing.assert_allclose(table.times, sol.times, rtol=0, atol=FILE_TIME_TOL)
        np.testing.assert_allclose(table.data, values, rtol=FILE_RTOL, atol=1e-12)
    assert not list(tmp_path.glob(".*"))  # no temporary file left


def _paths(ex) -> list[str]:
    return ["--model", str(ex.path("model")), "--ik", str(ex.path("ik"))]


def _window(ex) -> list[str]:
    return ["--coordinates", ",".join(ex.coordinates), "--t0", str(ex.t0), "--t1", str(ex.t1)]


def test_cli_run_example(ex, tmp_path, capsys):
    out = tmp_path / "run"
    args = ["run", "--example", EXAMPLE, "--quiet", "--intervals", str(CLI_INTERVALS)]
    assert main([*args, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "Solve_Succeeded" in printed
    summary = _check_results(out, RIGHT_LEG, ex.coordinates, ex.t0, ex.t1)
    assert summary["intervals"] == CLI_INTERVALS
    assert summary["formulation"] == 3 and summary["guess"] == "arbitrary"
    assert summary["converged"] is True
    assert summary["max_abs_reserve"] < MAX_RESERVE
    assert summary["problem"]["loads"].endswith(ex.loads)
    assert summary["schema"] == "mrsolve-output" and summary["version"] == 1


def test_cli_solve_with_id_file(ex, tmp_path):
    out = tmp_path / "solve"
    id_file = ex.path("model").parent / "subject01_walk_ID.sto"
    args = ["solve", *_paths(ex), "--id", str(id_file), *_window(ex), "--quiet"]
    assert main([*args, "--intervals", str(CLI_INTERVALS), "--out", str(out)]) == 0
    summary = _check_results(out, RIGHT_LEG, ex.coordinates, ex.t0, ex.t1)
    assert summary["converged"] is True
    assert summary["problem"]["id_file"] == str(id_file.resolve())
    assert summary["problem"]["loads"] is None


def test_cli_static(ex, tmp_path):
    out = tmp_path / "static"
    args = ["static", *_paths(ex), "--loads", str(ex.path("loads")), *_window(ex), "--quiet"]
    assert main([*args, "--out", str(out)]) == 0
    for name in ("activations.sto", "tendon_forces.sto", "reserves.sto"):
        table = read_table(out / name)
        assert table.times[0] >= ex.t0 and table.times[-1] <= ex.t1
    assert read_table(out / "activations.sto").labels == RIGHT_LEG
    summary = json.loads((out / "summary.json").read_text())
    assert summary["converged"] is True
    assert summary["muscles"] == list(RIGHT_LEG)
    assert summary["max_abs_reserve"] < MAX_RESERVE


def test_cli_bad_coordinate(ex, tmp_path, capsys):
    out = tmp_path / "bad"
    args = [
        "solve",
        *_paths(ex),
        "--loads",
        str(ex.path("loads")),
        "--coordinates",
        "hip_flexion_r,knee_angel_r",
        "--quiet",
        "--out",
        str(out),
    ]
    assert main(args) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("mrsolve solve: error: ")
    assert "knee_angel_r" in lines[0] and "Traceback" not in err
    assert not out.exists()
