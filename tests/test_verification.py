"""The verification checks (:mod:`mrsolve.ocp.verification`, :mod:`mrsolve.ocp.costate`).

Most tests use a hand-built problem where the answers are known: two
muscles (a flexor and an extensor) about one joint rotating as
q = 0.3 sin(2 pi t / 0.4) rad, lengths l_MT = l_Ts + l_M0 cos(alpha0) - r q
[m] and their velocities, constant moment arms r = 0.04 and -0.05 m, and a
torque of 4 + 15 sin(2 pi t / 0.4) N m; solved over 0 to 0.4 s, reported
from 0.05 to 0.35 s, activations in [0, 1]; 20 intervals. Solves take
~0.1 s.

- the costate at the initial time is the NLP's sensitivity to the initial
  state: equal to -lam_x of the fixed initial state and to the Lagrangian's
  gradient, for both transcriptions (exact, up to IPOPT's tolerance);
- it matches finite differences of the re-solved cost (central ones to
  1e-6 relative), so the check passes; with its sign flipped it fails;
- the LGR collocation-point costate joins the initial-time one;
- the limit parameters (5 ms, kT = 1000) lower the static-dynamic RMS
  (seen: 0.028 to 0.0004);
- the mesh accuracy check passes at 20 intervals (seen RMS 0.0014) and
  fails against a threshold below that;
- static optimization with tendon force bounds and tendon lengths;
- ``mrsolve verify`` on a small solve of the simple model writes its files,
  reports what the JSON says and exits 1 (10 intervals: the costate check
  passes, mesh accuracy does not; seen RMS 0.036) or 2 on bad input.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from mrsolve.muscles import MuscleParameters
from mrsolve.ocp.costate import costate, initial_costate, lagrangian_initial_state_gradient
from mrsolve.ocp.output import add_files
from mrsolve.ocp.problem import Bounds, MuscleRedundancyProblem, ProblemData
from mrsolve.ocp.solver import SolverOptions, solve
from mrsolve.ocp.static_optimization import static_optimization
from mrsolve.ocp.verification import (
    costate_check,
    limit_check,
    mesh_accuracy_check,
    tail_problem,
    verify,
)
from mrsolve.viz.cli import main

INTERVALS = 20
QUIET = SolverOptions(verbose=False)
#: IPOPT's tolerance (1e-6) bounds how exactly the KKT identities hold.
KKT_RTOL, KKT_ATOL = 1e-5, 1e-7  # [-], [s]


def synthetic_problem() -> MuscleRedundancyProblem:
    """The hand-built two-muscle, one-joint problem of the module docstring."""
    t = np.linspace(0.0, 0.4, 41)  # [s]
    omega = 2 * np.pi / 0.4  # [rad/s]
    q, qd = 0.3 * np.sin(omega * t), 0.3 * omega * np.cos(omega * t)  # [rad], [rad/s]
    arm = np.array([0.04, -0.05])  # [m]
    params = MuscleParameters(
        names=("flexor", "extensor"),
        F_M0=[1000.0, 1500.0],
        l_M0=[0.1, 0.09],
        l_Ts=[0.2, 0.25],
        alpha0=[0.0, 0.1],
        v_Mmax=[1.0, 0.9],
    )
    neutral = params.l_Ts + params.l_M0 * np.cos(params.alpha0)  # [m]
    data = ProblemData(
        t,
        neutral - q[:, None] * arm,
        -qd[:, None] * arm,
        np.broadcast_to(arm[None, :, None], (t.size, 2, 1)).copy(),
        (4.0 + 15.0 * np.sin(omega * t))[:, None],
    )
    return MuscleRedundancyProblem(
        params, ("joint",), data, 0.05, 0.35, bounds=Bounds(activation=(0.0, 1.0))
    )


@pytest.fixture(scope="module")
def problem():
    return synthetic_problem()


@pytest.fixture(scope="module")
def solved(problem):
    cache = {}

    def get(transcription: str = "lgr", number: int = 3):
        if (transcription, number) not in cache:
            sol = solve(
                problem,
                formulation=number,
                transcription=transcription,
                intervals=INTERVALS,
                options=QUIET,
            )
            assert sol.converged
            cache[transcription, number] = sol
        return cache[transcription, number]

    return get


@pytest.fixture(scope="module")
def checked(solved):
    cache = {}

    def get(transcription: str = "lgr", number: int = 3):
        if (transcription, number) not in cache:
            cache[transcription, number] = costate_check(solved(transcription, number))
        return cache[transcription, number]

    return get


# ---- the mapping ------------------------------------------------------------------------


@pytest.mark.parametrize("transcription", ["lgr", "trapezoidal"])
def test_initial_costate_is_the_sensitivity_to_the_fixed_initial_state(
    problem, solved, transcription
):
    free = solved(transcription)
    nx = free.layout.nx
    x0 = free.states()[:, 0].copy()
    x0[0] -= 0.05  # a flexor activation away from the free optimum's
    fixed = solve(
        problem,
        formulation=3,
        transcription=transcription,
        intervals=INTERVALS,
        guess=free.w,
        options=QUIET,
        fixed_initial_state=x0,
    )
    assert fixed.converged
    lam = initial_costate(fixed)
    assert abs(lam[0]) > 1e-3  # imposed, so not zero
    np.testing.assert_allclose(lam, -fixed.lam_x[:nx], rtol=KKT_RTOL, atol=KKT_ATOL)
    np.testing.assert_allclose(
        lam, lagrangian_initial_state_gradient(fixed), rtol=KKT_RTOL, atol=KKT_ATOL
    )
    # Free initial state: lambda(t0) = -lam_x, zero inside the bounds.
    np.testing.assert_allclose(
        initial_costate(free), -free.lam_x[:nx], rtol=KKT_RTOL, atol=KKT_ATOL
    )


def test_lgr_collocation_costate_joins_the_initial_one(solved):
    sol = solved("lgr")
    times, lam = costate(sol)
    assert times.size == lam.shape[0] == 1 + INTERVALS * 3
    np.testing.assert_allclose(lam[0], initial_costate(sol))
    assert np.all(np.diff(times) > 0)
    # The first collocation points (h = 0.02 s, tau = 0.155, 0.645, 1)
    # continue the initial value: a smooth costate, not a factor or a sign
    # off.
    scale = np.abs(lam[:, :2]).max()
    assert np.abs(lam[1, :2] - lam[0, :2]).max() < 0.1 * scale
    np.testing.assert_allclose(costate(sol, sign=-1.0)[1], -lam)


def test_tail_problem_samples_the_same_data(problem):
    tail = tail_problem(problem, 0.06)
    assert tail.solve_t0 == pytest.approx(0.06) and tail.solve_t1 == problem.solve_t1
    t = np.linspace(0.06, 0.4, 17)
    np.testing.assert_array_equal(tail.data.sample(t).length, problem.data.sample(t).length)


# ---- the costate check ------------------------------------------------------------------


@pytest.mark.parametrize("number", [3, 4])
def test_costate_matches_finite_differences(checked, number):
    check = checked("lgr", number)
    f = check.figures
    lam, fd, cd = (
        np.array(f[k], dtype=float) for k in ("costate", "finite_difference", "central_difference")
    )
    assert check.passed, check.to_markdown()
    assert f["t0"] == pytest.approx(0.06)  # the first mesh point of the reported window
    assert np.abs(lam).max() > 10 * f["allowed"] / 2  # a flipped sign cannot pass
    np.testing.assert_allclose(lam, cd, rtol=1e-5)  # the known answer
    assert np.all(np.abs(lam - fd) <= f["allowed"])
    # The free solution's multipliers at that mesh point give the same.
    np.testing.assert_allclose(f["costate_from_free_solution"], lam, rtol=0.02)


def test_costate_check_trapezoidal(checked):
    check = checked("trapezoidal", 3)
    assert check.passed, check.to_markdown()
    lam = np.array(check.figures["costate"])
    cd = np.array(check.figures["central_difference"], dtype=float)
    # The flexor's cost is smooth in its activation: central differences
    # agree to 1e-5; the weakly active extensor's is strongly curved.
    assert lam[0] == pytest.approx(cd[0], rel=1e-5)


@pytest.mark.parametrize("transcription", ["lgr", "trapezoidal"])
def test_flipped_costate_is_caught(solved, transcription):
    check = costate_check(solved(transcription), sign=-1.0, central=False)
    assert not check.passed
    assert not any(row[-1] for row in check.rows)  # every muscle fails
    assert "FAIL" in check.to_markdown()


# ---- the limit and mesh checks -------------------------------------------------------------


def test_limit_parameters_lower_the_static_dynamic_rms(solved):
    check = limit_check(solved("lgr"))
    f = check.figures
    assert check.passed, check.to_markdown()
    assert f["rms_limit"] < f["rms_original"] / 5
    assert f["rms_original"] > 0.01  # compliant tendons and 15/60 ms time constants
    lo, hi = f["limit_tendon_length_range"]
    assert 0.995 < lo <= hi < 0.9975  # f_t^-1 of the paper's curve with kT = 1000
    assert check.passed is (f["ratio"] >= 5)


def test_limit_check_fails_when_the_factor_is_out_of_reach(solved):
    check = limit_check(solved("lgr"), factor=1e6)
    assert not check.passed


def test_mesh_accuracy(solved):
    check = mesh_accuracy_check(solved("lgr"))
    assert check.passed, check.to_markdown()
    rms = check.figures["rms"]
    assert 0 < rms < 0.005
    assert not mesh_accuracy_check(solved("lgr"), threshold=rms / 2).passed


def test_verify_report(problem, solved, tmp_path):
    sol = solved("lgr")
    report = verify(problem, checks=("mesh",), solutions={3: sol})
    assert report.passed and [c.name for c in report.checks] == ["mesh"]
    paths = add_files(tmp_path, report.files())
    data = json.loads(paths[0].read_text())
    assert data["passed"] is True and data["checks"][0]["name"] == "mesh"
    assert "PASS" in paths[1].read_text()


# ---- static optimization options -------------------------------------------------------------


def test_static_optimization_tendon_options(problem):
    times = np.linspace(0.05, 0.35, 16)
    plain = static_optimization(problem, times)
    same = static_optimization(problem, times, tendon_length=np.ones((16, 2)))
    np.testing.assert_allclose(same.activations, plain.activations, atol=1e-8)
    assert plain.tendon_forces.min() < -1.0  # [N]: negative passive fiber force (seen -4.4)
    bounded = static_optimization(problem, times, tendon_force_bounds=(0.0, 5.0))
    assert bounded.tendon_forces.min() > -1e-4  # [N]: bound_relax_factor 1e-8 of a ~700 N
    assert np.all(bounded.activations >= plain.activations - 1e-8)
    shorter = static_optimization(problem, times, tendon_length=np.full((16, 2), 0.99))
    assert not np.allclose(shorter.activations, plain.activations, atol=1e-4)


# ---- the command ----------------------------------------------------------------------------


def test_cli_verify_a_small_solve(tmp_path, capsys):
    out = tmp_path / "solve"
    run = ["run", "--example", "gait10dof18musc", "--intervals", "10", "--quiet"]
    assert main([*run, "--min-activation", "0", "--out", str(out)]) == 0
    capsys.readouterr()
    code = main(["verify", str(out), "--quiet", "--no-central"])
    printed = capsys.readouterr().out
    report = json.loads((out / "verification.json").read_text())
    md = (out / "verification.md").read_text()
    assert code == (0 if report["passed"] else 1)
    assert code == 1  # 10 intervals are too few for mesh accuracy
    by_name = {c["name"]: c for c in report["checks"]}
    assert set(by_name) == {"costate", "limit", "mesh"}
    assert by_name["costate"]["passed"] is True
    assert by_name["mesh"]["passed"] is False and by_name["mesh"]["figures"]["rms"] > 0.005
    assert report["setup"]["summary_objective"] == pytest.approx(
        report["setup"]["solutions"][0]["objective"], rel=1e-8
    )
    for name in ("costate check", "limit check", "mesh accuracy", "verification FAILED"):
        assert name in printed
    assert "## Post-optimality" in md and "FAIL" in md


def test_cli_verify_bad_input(tmp_path, capsys):
    assert main(["verify", str(tmp_path)]) == 2  # no summary.json
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "summary.json" in err
    with pytest.raises(SystemExit) as e:
        main(["verify", str(tmp_path), "--example", "gait10dof18musc"])
    assert e.value.code == 2
    with pytest.raises(SystemExit):
        main(["verify", str(tmp_path), "--intervals", "50"])
