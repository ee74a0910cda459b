"""The assembled exact derivatives (:mod:`mrsolve.ocp.derivatives`) against
CasADi's differentiation of the whole NLP graph, and the initial-slope
constraints of the implicit formulations.

- for every formulation and both transcriptions, on gait10dof18musc's right
  leg (9 muscles, 12 intervals), at a random point near the hot guess with
  random multipliers:
  the objective, its gradient, the constraints, their Jacobian and the
  Hessian of the Lagrangian equal CasADi's (same sparsity pattern up to
  explicit zeros), and so do the objective and constraints of the NLP given
  to IPOPT beside them;
- the per-point functions compiled to C equal the interpreted ones, and a
  second build reuses the compiled library;
- the implicit formulations' LGR NLP has one initial-slope row per
  contraction state and none for activations; explicit formulations, the
  trapezoidal rule (which collocates at t0) and an imposed initial state
  have none;
- at the solution (formulation 3, 25 intervals) the slope of the first
  interval's tendon-force polynomial at t0 equals s_F u_F at the first Radau
  point (without the constraint the optimum has a spurious initial transient
  there: slopes up to 628 normalized force per second, 315 from s_F u_F).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from mrsolve.ocp import derivatives
from mrsolve.ocp.derivatives import assemble, c_compiler, compiled, point_derivatives
from mrsolve.ocp.formulations import formulation
from mrsolve.ocp.guess import initial_guess
from mrsolve.ocp.nlp import transcribe
from mrsolve.ocp.solver import SolverOptions, solve
from mrsolve.ocp.transcription import make
from shared_data import example_problem

COORDS = ("hip_flexion_r", "knee_angle_r", "ankle_angle_r")
INTERVALS = 12
#: Same derivatives by two routes (per-point SX derivatives scattered, and
#: CasADi's sweeps over the MX graph): round-off relative to the largest
#: entry.
SAME_DERIVATIVE_RTOL = 1e-9
#: Initial-slope constraint at an IPOPT solution (constr_viol_tol 1e-6
#: scaled): |slope - s_F u_F| in normalized force per second.
SLOPE_TOL = 1e-5


@pytest.fixture(scope="module")
def problem():
    return example_problem("gait10dof18musc", COORDS)


def _casadi_functions(t):
    w, f, g = t.nlp["x"], t.nlp["f"], t.nlp["g"]
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", g.numel())
    lag = lam_f * f + ca.dot(lam_g, g)
    return ca.Function(
        "reference",
        [w, lam_f, lam_g],
        [f, ca.gradient(f, w), g, ca.jacobian(g, w), ca.triu(ca.hessian(lag, w)[0])],
    )


def _dense(m) -> np.ndarray:
    return np.asarray(ca.DM(m).full())


@pytest.mark.parametrize("transcription", ["lgr", "trapezoidal"])
@pytest.mark.parametrize("number", [1, 2, 3, 4])
def test_assembled_equals_casadi(problem, number, transcription):
    t = transcribe(problem, formulation(number), make(transcription, INTERVALS))
    fns = assemble(point_derivatives(t.graph.function), [t])
    rng = np.random.default_rng(number)
    # Near the hot guess: a plausible point, where the explicit formulations'
    # inverse force-velocity curve is finite (far from it CasADi's reverse
    # sweep gives 0 * inf = NaN for derivatives that are structurally 0).
    w = initial_guess(t, "hot") * rng.uniform(0.99, 1.01, t.lbx.size) + rng.normal(
        0.0, 1e-3, t.lbx.size
    )
    w = np.clip(w, t.lbx, t.ubx)
    ng = t.nlp["g"].numel()
    lam_g = rng.normal(size=ng)
    f_ref, grad_ref, g_ref, jac_ref, hess_ref = (
        _dense(v) for v in _casadi_functions(t)(w, 0.7, lam_g)
    )
    f, grad = (_dense(v) for v in fns["grad_f"](w, []))
    g, jac = (_dense(v) for v in fns["jac_g"](w, []))
    hess = _dense(fns["hess_lag"](w, [], 0.7, lam_g))
    nlp = fns["nlp"]
    f_nlp, g_nlp = (_dense(v) for v in ca.Function("nlp", [nlp["x"]], [nlp["f"], nlp["g"]])(w))

    def close(a, b):
        scale = max(np.abs(b).max(), 1.0)
        return np.abs(a - b).max() <= SAME_DERIVATIVE_RTOL * scale

    assert close(f, f_ref) and close(grad.ravel(), grad_ref.ravel())
    assert close(g.ravel(), g_ref.ravel())
    # The NLP IPOPT is given with them: the same f and g from the per-point
    # functions alone.
    assert close(f_nlp, f_ref) and close(g_nlp.ravel(), g_ref.ravel())
    assert jac.shape == jac_ref.shape and close(jac, jac_ref)
    assert hess.shape == hess_ref.shape and close(np.triu(hess), hess_ref)


@pytest.mark.parametrize("number", [1, 2, 3, 4])
def test_initial_slope_rows(problem, number):
    form = formulation(number)
    m = problem.n_muscles
    lgr = transcribe(problem, form, make("lgr", INTERVALS))
    trap = transcribe(problem, form, make("trapezoidal", INTERVALS))
    assert lgr.layout.n_initial == (m if form.implicit else 0)
    held = list(lgr.layout.held)
    assert held == (list(range(m, 2 * m)) if form.implicit else [])
    assert list(form.control_derivative_rows(lgr.layout.x)) == held
    assert trap.layout.n_initial == 0
    # With the initial state imposed (the costate check) nothing is held.
    fixed = transcribe(problem, form, make("lgr", INTERVALS), free_start=False)
    assert fixed.layout.n_initial == 0


def test_initial_slope_held_at_the_solution(problem):
    sol = solve(problem, intervals=25, options=SolverOptions(verbose=False))
    assert sol.converged
    m = problem.n_muscles
    t = sol.transcribed
    tr = t.transcription
    c, _ = tr._matrices()
    h = (problem.solve_t1 - problem.solve_t0) / tr.intervals
    x, u = t.split(sol.w)
    slope = x[m:, : tr.degree + 1] @ c[:, 0] / h
    held = problem.tendon_force_scale * u[m : 2 * m, 0]
    assert np.abs(slope - held).max() < SLOPE_TOL


#: Compiled C and CasADi's virtual machine run the same operations: equal
#: to round-off.
COMPILED_RTOL = 1e-12


@pytest.mark.skipif(c_compiler() is None, reason="no C compiler on this machine")
def test_compiled_functions_equal_interpreted_and_are_cached(problem, tmp_path):
    """The per-point functions compiled to C give the interpreted values,
    and a second build of the same functions reuses the library (no
    compilation)."""
    t = transcribe(problem, formulation(3), make("lgr", INTERVALS))
    d = point_derivatives(t.graph.function)
    builds = []
    c = compiled(t.graph.function, tmp_path, on_compile=lambda: builds.append(1))
    assert c.library is not None and c.library.exists() and builds == [1]
    assert c.jac_sparsity == d.jac_sparsity and c.hess_sparsity == d.hess_sparsity
    rng = np.random.default_rng(1)
    args = [rng.uniform(0.1, 0.9, d.hess.size1_in(i)) for i in range(d.hess.n_in())]
    for name in ("fn", "jac", "hess"):
        ours, theirs = getattr(c, name), getattr(d, name)
        n = theirs.n_in()
        for a, b in zip(ours.call(args[:n]), theirs.call(args[:n]), strict=True):
            a, b = np.asarray(a), np.asarray(b)
            np.testing.assert_allclose(
                a, b, rtol=COMPILED_RTOL, atol=COMPILED_RTOL * np.abs(b).max()
            )
    again = compiled(t.graph.function, tmp_path, on_compile=lambda: builds.append(2))
    assert again.library == c.library and builds == [1]
    assert again.jac_sparsity == d.jac_sparsity and again.hess_sparsity == d.hess_sparsity


def test_without_a_compiler_the_functions_stay_interpreted(problem, tmp_path, monkeypatch):
    """No C compiler: the same solve, interpreted, nothing written to the
    cache."""
    monkeypatch.setattr(derivatives, "c_compiler", lambda: None)
    t = transcribe(problem, formulation(3), make("lgr", INTERVALS))
    d = compiled(t.graph.function, tmp_path / "codegen")
    assert d.library is None and not (tmp_path / "codegen").exists()
    monkeypatch.setenv("MRSOLVE_CACHE", str(tmp_path / "cache"))
    sol = solve(problem, intervals=INTERVALS, options=SolverOptions(verbose=False))
    assert sol.converged
    assert not (tmp_path / "cache" / "codegen").exists() or not list(
        (tmp_path / "cache" / "codegen").glob("*.so")
    )
    reference = solve(
        problem, intervals=INTERVALS, options=SolverOptions(verbose=False, codegen=False)
    )
    assert sol.objective == reference.objective
