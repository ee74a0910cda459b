"""Rigid tendons per muscle (OpenSim's ``ignore_tendon_compliance``): such a
muscle has an activation and an excitation but no contraction state, in
every formulation; its tendon force is a f_act f_v + f_pas along the tendon
with the fiber length given by l_MT.

On the simple model's right leg with some muscles made rigid: the layout
leaves them out of the contraction parts, the solution balances the moments
with their rigid forces, and with every tendon rigid and activation time
constants of 5 ms the dynamic solution approaches static optimization."""

from __future__ import annotations

import numpy as np
import pytest
from mrsolve.muscles import equilibrium
from mrsolve.ocp import SolverOptions, solve, static_optimization
from mrsolve.ocp.formulations import formulation
from mrsolve.ocp.nlp import transcribe
from mrsolve.ocp.transcription import make
from shared_data import example_problem, needs_data

INTERVALS = 30
QUIET = SolverOptions(verbose=False)
#: Moment balance at the mesh points [N m]: IPOPT's constraint tolerance
#: (1e-6, scaled) on torques of up to ~100 N m.
BALANCE_TOL = 1e-3
#: Every tendon rigid and tau_a = tau_d = 5 ms: activations within this RMS
#: of static optimization's (the dynamics lag by a few ms only; seen 0.006).
STATIC_LIMIT_RMS = 0.02
RIGID = ("glut_max_r", "iliopsoas_r", "tib_ant_r")


@pytest.fixture(scope="module")
def problem():
    p = example_problem("gait10dof18musc")
    rigid = np.isin(p.muscles.names, RIGID)
    return p.with_(muscles=p.muscles.with_(rigid_tendon=rigid))


@needs_data
@pytest.mark.parametrize("number", [1, 2, 3, 4])
def test_rigid_muscles_have_no_contraction_state(problem, number):
    form = formulation(number)
    t = transcribe(problem, form, make("lgr", 5))
    compliant = np.flatnonzero(~problem.muscles.rigid_tendon)
    assert t.layout.x.part(form.contraction_state).members.tolist() == compliant.tolist()
    assert t.layout.x.part("activation").size == problem.n_muscles
    if form.implicit:
        assert t.layout.u.part(form.extra_control).members.tolist() == compliant.tolist()
        assert t.layout.path.part("equilibrium").members.tolist() == compliant.tolist()
        assert t.layout.n_initial == compliant.size


@needs_data
@pytest.mark.parametrize("number", [3, 4])
def test_rigid_forces_balance_the_moments(problem, number):
    sol = solve(problem, formulation=number, intervals=INTERVALS, options=QUIET)
    assert sol.converged
    data = problem.data.sample(sol.times)
    forces = sol.tendon_forces
    residual = np.einsum("nmk,nm->nk", data.moment_arm, forces) + sol.reserves - data.torque
    assert np.abs(residual).max() < BALANCE_TOL
    r = np.flatnonzero(problem.muscles.rigid_tendon)
    pr = problem.muscles.subset(r)
    active, passive = equilibrium.rigid_tendon_forces(pr, data.length[:, r], data.velocity[:, r])
    np.testing.assert_allclose(forces[:, r], sol.activations[:, r] * active + passive, atol=1e-9)
    fiber, _, _ = equilibrium.rigid_tendon_kinematics(pr, data.length[:, r], data.velocity[:, r])
    np.testing.assert_allclose(sol.fiber_lengths[:, r], fiber * pr.l_M0, atol=1e-12)


@needs_data
def test_all_rigid_with_fast_activation_approaches_static_optimization(problem):
    fast = problem.with_(muscles=problem.muscles.with_(rigid_tendon=True, tau_a=0.005, tau_d=0.005))
    sol = solve(fast, formulation=3, intervals=INTERVALS, options=QUIET)
    assert sol.converged
    assert sol.layout.x.names == ("activation",)
    so = static_optimization(fast, sol.times)
    rms = float(np.sqrt(np.mean((so.activations - sol.activations) ** 2)))
    assert rms < STATIC_LIMIT_RMS, rms
