"""Tests for mrsolve.muscles: curve identities and key points, consistency of
the four contraction-dynamics formulations with each other and with time
derivatives, dimensional analysis, NumPy/CasADi agreement, CasADi Jacobians
against central differences, parameters from models, and parity with
OpenSim 4.6's DeGrooteFregly2016Muscle (stored numbers, and live when the
``opensim`` package is installed).

The ``opensim`` wheel bundles its own ``libcasadi.so.3.7``, which cannot share
a process with the ``casadi`` wheel's (whichever loads second fails to
import). So live OpenSim numbers come from a subprocess running
``_OPENSIM_SCRIPT``; CasADi is imported here (tests/conftest.py imports it
first in every test session).
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from mrsolve.models.exceptions import DataFileError
from mrsolve.models.model import Model, Muscle
from mrsolve.models.osim import read_osim
from mrsolve.models.paths import data_dir
from mrsolve.muscles import (
    OPENSIM,
    PAPER,
    CurveSet,
    MuscleParameters,
    activation_derivative,
    activation_dynamics,
    active_force_length,
    cos_pennation,
    curve_set,
    f1,
    f2,
    f3,
    f4,
    fiber_length_from_tendon_force,
    fiber_length_from_tendon_length,
    force_velocity,
    force_velocity_inverse,
    passive_force_length,
    rigid_tendon_forces,
    rigid_tendon_kinematics,
    steady_tendon_force,
    tendon_force_from_fiber_length,
    tendon_force_length,
    tendon_force_length_derivative,
    tendon_force_length_inverse,
    tendon_length_from_fiber_length,
    tendon_stiffness_from_strain,
)
from mrsolve.muscles.backend import is_casadi

# Inverse pairs and exact identities, |error| in the curve's own units.
ROUNDTRIP_TOL = 1e-12
# Key points of curves built to pass through them (OpenSim), |error|.
KEY_POINT_TOL = 1e-12
# Paper's rounded Table 1 constants miss their key points by up to this
# (f_v(-1) = 0.012, f_t(1) = -0.012).
PAPER_KEY_POINT_TOL = 0.02
# The active force-length curve peaks this close to (1, 1) [-].
PEAK_LOCATION_TOL = 0.02
PEAK_VALUE_TOL = 2e-3
# One formulation's residual at another's state derivative, in normalized
# force (F_T / F_M0); rounding only.
CONSISTENCY_TOL = 1e-10
# Central differences in time: step [s]; allowed error relative to max(1, |d/dt|).
TIME_FD_STEP = 1e-6
TIME_FD_TOL = 1e-6
# Central differences of inputs: step relative to max(1, |x|) (1e-6 leaves
# a truncation error of 4e-6 on d f2 / d l_MT, ~2e4 for a 6 cm tendon);
# allowed |Jacobian - difference| relative to max(1, max |Jacobian|).
FD_STEP = 1e-7
FD_TOL = 1e-6
# NumPy against CasADi evaluation of the same formula, relative to max(1, |value|).
BACKEND_TOL = 1e-12
# Parity with OpenSim, relative to max(1, |OpenSim|): the curves, and the
# muscle-state quantities (which chain several curves and their inverses).
PARITY_TOL = 1e-12
PARITY_STATE_TOL = 1e-10

RNG_SEED = 20160101

import casadi as ca  # noqa: E402 (after the constants above)


def _close(ours, theirs, tol) -> float:
    """max |ours - theirs| / max(1, |theirs|); asserts it is within tol."""
    ours, theirs = np.asarray(ours, dtype=float), np.asarray(theirs, dtype=float)
    err = float(np.max(np.abs(ours - theirs) / np.maximum(1.0, np.abs(theirs))))
    assert err <= tol, f"relative error {err:.3e} > {tol:.1e}"
    return err


def _params(curves: CurveSet | str = PAPER) -> MuscleParameters:
    """Three muscles spanning pennation angles and tendon-to-fiber ratios."""
    return MuscleParameters(
        names=("short_tendon", "pennate", "long_tendon"),
        F_M0=[1000.0, 2500.0, 3500.0],  # [N]
        l_M0=[0.12, 0.05, 0.044],  # [m]
        l_Ts=[0.06, 0.12, 0.28],  # [m]
        alpha0=[0.0, 0.35, 0.17],  # [rad]
        v_Mmax=[1.2, 0.5, 0.44],  # [m/s]
        curves=curves,
    )


def _states(p: MuscleParameters, count: int, seed: int = RNG_SEED) -> dict[str, np.ndarray]:
    """`count` equilibrium states per muscle, arrays (count, n): built from
    the fiber (a, lM~, vM~) so they lie inside the curves' domains."""
    rng = np.random.default_rng(seed)
    shape = (count, len(p))
    a = rng.uniform(0.1, 1.0, shape)  # [-]
    lM = rng.uniform(0.6, 1.4, shape)  # [-]
    vM = rng.uniform(-0.6, 0.6, shape)  # [-]
    cos = cos_pennation(p, lM)
    c = p.curves
    FT = (
        a * active_force_length(lM, c) * force_velocity(vM, c) + passive_force_length(lM, c)
    ) * cos
    lMT = p.l_Ts * tendon_force_length_inverse(FT, c) + p.l_M0 * lM * cos  # [m]
    vMT = rng.uniform(-0.3, 0.3, shape)  # [m/s]
    return dict(a=a, lM=lM, vM=vM, FT=FT, lMT=lMT, vMT=vMT, cos=cos)


# --- Curves -------------------------------------------------------------------


def test_paper_constants_are_table_1() -> None:
    assert (PAPER.kT, PAPER.c1, PAPER.c2, PAPER.c3) == (35.0, 0.2, 0.995, 0.25)
    assert PAPER.gaussians[0] == (0.815, 1.055, 0.162, 0.063)
    assert PAPER.gaussians[1] == (0.433, 0.717, -0.030, 0.200)
    assert PAPER.gaussians[2] == (0.100, 1.000, 0.354, 0.000)
    assert (PAPER.kpe, PAPER.e0) == (4.0, 0.6)
    assert (PAPER.d1, PAPER.d2, PAPER.d3, PAPER.d4) == (-0.318, -8.149, -0.374, 0.886)


def test_curve_set_by_name() -> None:
    assert curve_set("paper") is PAPER
    assert curve_set("OpenSim") is OPENSIM
    assert curve_set(OPENSIM) is OPENSIM
    with pytest.raises(ValueError, match="paper, opensim"):
        curve_set("thelen")


@pytest.mark.parametrize("curves", [PAPER, OPENSIM], ids=lambda c: c.name)
def test_active_force_length_peaks_at_optimal_length(curves: CurveSet) -> None:
    # With the supplement's unsquared denominator the curve would peak at
    # 1.26 near lM~ = 0.94; squared, it peaks at 1.0005 (paper) or 1.0011
    # (OpenSim) at lM~ = 1.013.
    lM = np.linspace(0.5, 1.5, 100001)
    f = active_force_length(lM, curves)
    assert abs(lM[np.argmax(f)] - 1.0) < PEAK_LOCATION_TOL
    assert abs(f.max() - 1.0) < PEAK_VALUE_TOL
    assert abs(active_force_length(1.0, curves) - 1.0) < PAPER_KEY_POINT_TOL


@pytest.mark.parametrize("curves", [PAPER, OPENSIM], ids=lambda c: c.name)
def test_inverse_curves_round_trip(curves: CurveSet) -> None:
    F = np.linspace(-0.15, 5.0, 501)  # normalized tendon force
    _close(tendon_force_length(tendon_force_length_inverse(F, curves), curves), F, ROUNDTRIP_TOL)
    fv = np.linspace(0.02, 1.75, 501)  # force-velocity multiplier
    _close(force_velocity(force_velocity_inverse(fv, curves), curves), fv, ROUNDTRIP_TOL)
    v = np.linspace(-1.0, 1.0, 501)
    _close(force_velocity_inverse(force_velocity(v, curves), curves), v, ROUNDTRIP_TOL)


@pytest.mark.parametrize("curves", [PAPER, OPENSIM], ids=lambda c: c.name)
def test_tendon_derivative_matches_differences(curves: CurveSet) -> None:
    lT = np.linspace(0.95, 1.08, 131)
    h = FD_STEP
    diff = (tendon_force_length(lT + h, curves) - tendon_force_length(lT - h, curves)) / (2 * h)
    _close(tendon_force_length_derivative(lT, curves), diff, FD_TOL)


def test_opensim_curves_pass_through_key_points() -> None:
    c = OPENSIM
    assert abs(tendon_force_length(1.0, c)) < KEY_POINT_TOL
    assert abs(tendon_force_length(1.049, c) - 1.0) < KEY_POINT_TOL
    assert abs(active_force_length(1.0, c) - 1.0) < KEY_POINT_TOL
    assert abs(passive_force_length(0.2, c)) < KEY_POINT_TOL
    assert abs(passive_force_length(1.6, c) - 1.0) < KEY_POINT_TOL
    assert abs(force_velocity(0.0, c) - 1.0) < KEY_POINT_TOL
    assert abs(force_velocity(-1.0, c)) < KEY_POINT_TOL


def test_paper_curves_near_key_points() -> None:
    c = PAPER
    assert abs(passive_force_length(1.0, c)) < KEY_POINT_TOL  # S3 is zero at lM~ = 1
    assert abs(passive_force_length(1.6, c) - 1.0) < KEY_POINT_TOL
    assert abs(force_velocity(0.0, c) - 1.0) < PAPER_KEY_POINT_TOL
    assert abs(force_velocity(-1.0, c)) < PAPER_KEY_POINT_TOL
    assert abs(tendon_force_length(1.0, c)) < PAPER_KEY_POINT_TOL  # c2 = 0.995


def test_opensim_constants_follow_from_their_conditions() -> None:
    # kT: f_t(1 + 0.049) = 1, evaluated as OpenSim does.
    assert OPENSIM.kT == math.log((1.0 + 0.2) / 0.2) / (1.0 + 0.049 - 1.0)
    assert tendon_stiffness_from_strain(0.049) == OPENSIM.kT
    # d1, d4: f_v(0) = 1 and f_v(-1) = 0, i.e. d1 asinh(d3) + d4 = 1 and
    # d1 asinh(-d2 + d3) + d4 = 0.
    d2, d3 = OPENSIM.d2, OPENSIM.d3
    d1 = 1.0 / (math.asinh(d3) - math.asinh(-d2 + d3))
    assert abs(d1 - OPENSIM.d1) < KEY_POINT_TOL
    assert abs(1.0 - d1 * math.asinh(d3) - OPENSIM.d4) < KEY_POINT_TOL
    # b11: f_act(1) = 1 given the other constants.
    g = [
        b1 * math.exp(-0.5 * (1 - b2) ** 2 / (b3 + b4) ** 2) for b1, b2, b3, b4 in OPENSIM.gaussians
    ]
    assert abs((1.0 - g[1] - g[2]) / (g[0] / OPENSIM.gaussians[0][0]) - OPENSIM.gaussians[0][0]) < (
        KEY_POINT_TOL
    )


def test_active_width_scale_widens_about_optimum() -> None:
    wide = OPENSIM.with_(active_width_scale=2.0)
    assert active_force_length(1.4, wide) == pytest.approx(active_force_length(1.2, OPENSIM))
    assert active_force_length(1.0, wide) == pytest.approx(1.0)


# --- Activation dynamics ---------------------------------------------------------


def test_activation_dynamics_limits() -> None:
    e = np.array([0.9, 0.1, 0.5])
    a = np.array([0.3, 0.6, 0.5])
    adot = activation_dynamics(e, a)
    assert adot[0] > 0 and adot[1] < 0 and adot[2] == 0.0
    # A sharp switch (large b) selects one time constant (eq. 2).
    sharp = activation_dynamics(e, a, 0.015, 0.060, 1e4)
    z = 0.5 + 1.5 * a
    _close(sharp[0], (e[0] - a[0]) / (0.015 * z[0]), ROUNDTRIP_TOL)
    _close(sharp[1], (e[1] - a[1]) * z[1] / 0.060, ROUNDTRIP_TOL)


def test_activation_dynamics_per_muscle_constants() -> None:
    p = _params().with_(tau_a=[0.01, 0.02, 0.03], tau_d=0.05)
    e, a = np.full((4, 3), 0.8), np.full((4, 3), 0.2)
    adot = activation_derivative(p, e, a)
    assert adot.shape == (4, 3)
    for i in range(3):
        assert adot[0, i] == activation_dynamics(0.8, 0.2, p.tau_a[i], 0.05, 0.1)


# --- Geometry and formulation consistency ------------------------------------------


@pytest.mark.parametrize("curves", [PAPER, OPENSIM], ids=lambda c: c.name)
def test_geometry_round_trips(curves: CurveSet) -> None:
    p = _params(curves)
    s = _states(p, 50)
    lT = tendon_length_from_fiber_length(p, s["lM"], s["lMT"])
    _close(fiber_length_from_tendon_length(p, lT, s["lMT"]), s["lM"], ROUNDTRIP_TOL)
    _close(tendon_force_from_fiber_length(p, s["lM"], s["lMT"]), s["FT"], ROUNDTRIP_TOL)
    _close(fiber_length_from_tendon_force(p, s["FT"], s["lMT"]), s["lM"], ROUNDTRIP_TOL)
    # eq. 5: l_MT = l_T + l_M cos(alpha); eq. 6: constant fiber width.
    _close(p.l_Ts * lT + p.l_M0 * s["lM"] * s["cos"], s["lMT"], ROUNDTRIP_TOL)
    _close(cos_pennation(p, 1.0), np.cos(p.alpha0), ROUNDTRIP_TOL)


@pytest.mark.parametrize("curves", [PAPER, OPENSIM], ids=lambda c: c.name)
def test_implicit_residuals_vanish_at_explicit_derivatives(curves: CurveSet) -> None:
    p = _params(curves)
    s = _states(p, 200)
    sF = 10.0
    dFT = f1(p, s["a"], s["FT"], s["lMT"], s["vMT"])  # [1/s]
    r3 = f3(p, s["a"], s["FT"], dFT / sF, s["lMT"], s["vMT"], sF, normalized=True)
    assert np.max(np.abs(r3)) < CONSISTENCY_TOL
    dlM = f2(p, s["a"], s["lM"], s["lMT"], s["vMT"])  # [1/s]
    _close(dlM * p.l_M0 / p.v_Mmax, s["vM"], ROUNDTRIP_TOL)
    r4 = f4(p, s["a"], s["lM"], dlM * p.l_M0 / p.v_Mmax, s["lMT"], normalized=True)
    assert np.max(np.abs(r4)) < CONSISTENCY_TOL
    # Residuals in newtons are F_M0 times the normalized ones.
    _close(
        f4(p, s["a"], s["lM"], 0.1, s["lMT"]),
        p.F_M0 * f4(p, s["a"], s["lM"], 0.1, s["lMT"], normalized=True),
        ROUNDTRIP_TOL,
    )


def test_fiber_damping_adds_to_the_fiber_force() -> None:
    # OpenSim's DGF: F_M = F_M0 (a f_act f_v + f_pas + beta vM~), along the
    # tendon times cos(alpha); the implicit residuals and the rigid-tendon
    # passive force gain beta vM~ cos(alpha); the explicit formulations,
    # which invert f_v, refuse it.
    p = _params(OPENSIM)
    damped = p.with_(fiber_damping=[0.1, 0.0, 0.05])
    s = _states(p, 50)
    uv = s["vM"]
    extra = damped.fiber_damping * uv * s["cos"]
    _close(
        f4(damped, s["a"], s["lM"], uv, s["lMT"], normalized=True),
        f4(p, s["a"], s["lM"], uv, s["lMT"], normalized=True) + extra,
        ROUNDTRIP_TOL,
    )
    # f3 at the tendon force rate of the undamped equilibrium: same fiber
    # velocity, so the damped residual is the damping force alone.
    dFT = f1(p, s["a"], s["FT"], s["lMT"], s["vMT"])
    _close(
        f3(damped, s["a"], s["FT"], dFT / 10.0, s["lMT"], s["vMT"], 10.0, normalized=True),
        extra,
        CONSISTENCY_TOL,
    )
    lM, vM, cos = rigid_tendon_kinematics(p, s["lMT"], s["vMT"])
    _close(
        rigid_tendon_forces(damped, s["lMT"], s["vMT"])[1],
        rigid_tendon_forces(p, s["lMT"], s["vMT"])[1] + p.F_M0 * damped.fiber_damping * vM * cos,
        ROUNDTRIP_TOL,
    )
    with pytest.raises(ValueError, match="fiber damping"):
        f1(damped, s["a"], s["FT"], s["lMT"], s["vMT"])
    with pytest.raises(ValueError, match="fiber damping"):
        f2(damped, s["a"], s["lM"], s["lMT"])
    with pytest.raises(ValueError, match="fiber_damping"):
        p.with_(fiber_damping=-0.1)


@pytest.mark.parametrize("curves", [PAPER, OPENSIM], ids=lambda c: c.name)
def test_tendon_force_rate_is_time_derivative_along_fiber_dynamics(curves: CurveSet) -> None:
    # Move l_MT at v_MT and l~M at f2; F~T(l~M, l_MT) must change at f1.
    p = _params(curves)
    s = _states(p, 100)
    dlM = f2(p, s["a"], s["lM"], s["lMT"])
    h = TIME_FD_STEP

    def force(t: float) -> np.ndarray:
        return tendon_force_from_fiber_length(p, s["lM"] + t * dlM, s["lMT"] + t * s["vMT"])

    _close(
        f1(p, s["a"], s["FT"], s["lMT"], s["vMT"]), (force(h) - force(-h)) / (2 * h), TIME_FD_TOL
    )


@pytest.mark.parametrize("curves", [PAPER, OPENSIM], ids=lambda c: c.name)
def test_rigid_tendon(curves: CurveSet) -> None:
    p = _params(curves)
    s = _states(p, 100)
    lM, vM, cos = rigid_tendon_kinematics(p, s["lMT"], s["vMT"])
    _close(tendon_length_from_fiber_length(p, lM, s["lMT"]), np.ones_like(lM), ROUNDTRIP_TOL)
    _close(cos, cos_pennation(p, lM), ROUNDTRIP_TOL)
    h = TIME_FD_STEP
    lM_rate = (
        rigid_tendon_kinematics(p, s["lMT"] + h * s["vMT"], s["vMT"])[0]
        - rigid_tendon_kinematics(p, s["lMT"] - h * s["vMT"], s["vMT"])[0]
    ) / (2 * h)
    _close(vM, lM_rate * p.l_M0 / p.v_Mmax, TIME_FD_TOL)
    # F_T = a active + passive is the fiber force along the tendon at
    # l~T = 1: formulation 4's residual plus F_M0 f_t(1).
    active, passive = rigid_tendon_forces(p, s["lMT"], s["vMT"])
    fiber = f4(p, s["a"], lM, vM, s["lMT"]) + p.F_M0 * tendon_force_length(1.0, curves)
    _close(s["a"] * active + passive, fiber, ROUNDTRIP_TOL)


#: Bisection on the tendon force within [0, 5], 60 halvings (5 / 2^60 ~
#: 4e-18); dF~T/dt multiplies the rounding of the fiber force's balance by
#: the tendon stiffness over l_T^s [1/s].
STEADY_TOL = 1e-10


@pytest.mark.parametrize("curves", [PAPER, OPENSIM], ids=lambda c: c.name)
def test_steady_tendon_force_keeps_the_tendon_still(curves: CurveSet) -> None:
    """Within the bounds the fiber balances the tendon with the tendon not
    lengthening: formulation 1's dF~T/dt is zero there, and formulation 2's
    fiber velocity is all of v_MT along the fiber."""
    p = _params(curves)
    s = _states(p, 200)
    FT = steady_tendon_force(p, s["a"], s["lMT"], s["vMT"], (0.0, 5.0))
    inside = (FT > 0.0) & (FT < 5.0)
    assert inside.mean() > 0.9
    rate = np.asarray(f1(p, s["a"], FT, s["lMT"], s["vMT"]))
    _close(np.where(inside, rate, 0.0), np.zeros_like(rate), STEADY_TOL)
    lM = fiber_length_from_tendon_force(p, FT, s["lMT"])
    vM = np.asarray(f2(p, s["a"], lM, s["lMT"])) * p.l_M0  # [m/s]
    along = s["vMT"] * cos_pennation(p, lM)
    _close(np.where(inside, vM, 0.0), np.where(inside, along, 0.0), STEADY_TOL)


def test_steady_tendon_force_at_its_bounds() -> None:
    """A slack unit gets the lower bound, a fiber pulling past the upper
    bound the upper bound."""
    p = _params()
    a = np.full((2, 3), 0.5)
    slack = 0.9 * p.l_Ts  # [m]: shorter than the tendon alone
    stretched = p.l_Ts * 1.2 + p.l_M0 * 2.0  # [m]: a tendon at 20 % strain
    lMT = np.stack([slack, stretched])
    FT = steady_tendon_force(p, a, lMT, np.zeros((2, 3)), (0.0, 5.0))
    assert (FT[0] == 0.0).all() and (FT[1] == 5.0).all()


def test_dimensional_analysis() -> None:
    p = _params(OPENSIM)
    s = _states(p, 20)
    args1 = (s["a"], s["FT"], s["lMT"], s["vMT"])
    args2 = (s["a"], s["lM"], s["lMT"])
    uF, uv = 0.3, 0.2
    base = (
        f1(p, *args1),
        f2(p, *args2),
        f3(p, s["a"], s["FT"], uF, s["lMT"], s["vMT"], normalized=True),
        f4(p, s["a"], s["lM"], uv, s["lMT"], normalized=True),
    )
    # Lengths [m] x k: normalized quantities and rates [1/s] unchanged.
    k = 2.5
    pl = p.with_(l_M0=k * p.l_M0, l_Ts=k * p.l_Ts, v_Mmax=k * p.v_Mmax)
    _close(f1(pl, s["a"], s["FT"], k * s["lMT"], k * s["vMT"]), base[0], ROUNDTRIP_TOL)
    _close(f2(pl, s["a"], s["lM"], k * s["lMT"]), base[1], ROUNDTRIP_TOL)
    r3 = f3(pl, s["a"], s["FT"], uF, k * s["lMT"], k * s["vMT"], normalized=True)
    _close(r3, base[2], ROUNDTRIP_TOL)
    _close(f4(pl, s["a"], s["lM"], uv, k * s["lMT"], normalized=True), base[3], ROUNDTRIP_TOL)
    # Time [s] / k (velocities x k): rates [1/s] x k; residuals unchanged
    # when s_F [1/s] scales with them.
    pt = p.with_(v_Mmax=k * p.v_Mmax)
    _close(f1(pt, s["a"], s["FT"], s["lMT"], k * s["vMT"]), k * base[0], ROUNDTRIP_TOL)
    _close(f2(pt, s["a"], s["lM"], s["lMT"]), k * base[1], ROUNDTRIP_TOL)
    r3 = f3(pt, s["a"], s["FT"], uF, s["lMT"], k * s["vMT"], 10.0 * k, normalized=True)
    _close(r3, base[2], ROUNDTRIP_TOL)
    # Forces [N] x k: residuals [N] x k, rigid forces [N] x k.
    pf = p.with_(F_M0=k * p.F_M0)
    _close(f4(pf, s["a"], s["lM"], uv, s["lMT"]), k * p.F_M0 * base[3], ROUNDTRIP_TOL)
    _close(
        rigid_tendon_forces(pf, s["lMT"], s["vMT"])[0],
        k * rigid_tendon_forces(p, s["lMT"], s["vMT"])[0],
        ROUNDTRIP_TOL,
    )


def test_numpy_broadcasts_over_leading_axes() -> None:
    p = _params()
    s = _states(p, 7)
    assert f1(p, s["a"], s["FT"], s["lMT"], s["vMT"]).shape == (7, 3)
    assert f4(p, 0.5, 1.0, 0.0, s["lMT"][0]).shape == (3,)
    assert not is_casadi(f3(p, 0.5, 0.3, 0.0, s["lMT"][0], 0.0))


# --- NumPy and CasADi -----------------------------------------------------------------

# (function, its argument names after params) for the formulations.
FUNCTIONS = {
    "f1": (f1, ("a", "FT", "lMT", "vMT")),
    "f2": (f2, ("a", "lM", "lMT")),
    "f3": (f3, ("a", "FT", "uF", "lMT", "vMT")),
    "f4": (f4, ("a", "lM", "uv", "lMT")),
    "tendon_force_from_fiber_length": (tendon_force_from_fiber_length, ("lM", "lMT")),
    "fiber_length_from_tendon_force": (fiber_length_from_tendon_force, ("FT", "lMT")),
    "activation_derivative": (activation_derivative, ("e", "a")),
}


def _point(p: MuscleParameters, index: int = 0) -> dict[str, np.ndarray]:
    s = {k: v[index] for k, v in _states(p, index + 1).items()}
    rng = np.random.default_rng(RNG_SEED + index)
    s["uF"] = rng.uniform(-2.0, 2.0, len(p))
    s["uv"] = rng.uniform(-0.5, 0.5, len(p))
    s["e"] = rng.uniform(0.0, 1.0, len(p))
    return s


@pytest.mark.parametrize("sym", ["SX", "MX"])
@pytest.mark.parametrize("name", list(FUNCTIONS))
def test_casadi_matches_numpy(name: str, sym: str) -> None:
    p = _params(OPENSIM)
    fun, names = FUNCTIONS[name]
    xs = [getattr(ca, sym).sym(n, len(p)) for n in names]
    function = ca.Function(name, xs, [fun(p, *xs)])
    for index in range(3):
        s = _point(p, index)
        expected = fun(p, *(s[n] for n in names))
        got = np.asarray(function(*(s[n] for n in names))).ravel()
        _close(got, expected, BACKEND_TOL)


def test_casadi_rigid_tendon_and_curves_match_numpy() -> None:
    p = _params(PAPER)
    s = _point(p)
    lMT, vMT = ca.SX.sym("lMT", 3), ca.SX.sym("vMT", 3)
    out = [*rigid_tendon_kinematics(p, lMT, vMT), *rigid_tendon_forces(p, lMT, vMT)]
    got = ca.Function("rigid", [lMT, vMT], out)(s["lMT"], s["vMT"])
    expected = [
        *rigid_tendon_kinematics(p, s["lMT"], s["vMT"]),
        *rigid_tendon_forces(p, s["lMT"], s["vMT"]),
    ]
    for g, e in zip(got, expected, strict=True):
        _close(np.asarray(g).ravel(), e, BACKEND_TOL)
    x = ca.SX.sym("x")
    grid = np.linspace(0.3, 1.7, 57)
    for curve in (
        tendon_force_length,
        tendon_force_length_inverse,
        tendon_force_length_derivative,
        active_force_length,
        passive_force_length,
        force_velocity,
        force_velocity_inverse,
    ):
        for curves in (PAPER, OPENSIM):
            f = ca.Function("c", [x], [curve(x, curves)])
            arg = grid - 0.6 if curve in (force_velocity,) else grid
            _close(np.asarray(f.map(arg.size)(arg)).ravel(), curve(arg, curves), BACKEND_TOL)


def test_casadi_broadcasts_muscle_columns_over_time() -> None:
    p = _params()
    a, lM = ca.SX.sym("a", 3, 4), ca.SX.sym("lM", 3, 4)
    lMT = ca.SX.sym("lMT", 3, 4)
    out = f2(p, a, lM, lMT)
    assert out.shape == (3, 4)
    s = _states(p, 4)
    got = ca.Function("f", [a, lM, lMT], [out])(s["a"].T, s["lM"].T, s["lMT"].T)
    _close(np.asarray(got), f2(p, s["a"], s["lM"], s["lMT"]).T, BACKEND_TOL)


@pytest.mark.parametrize("name", list(FUNCTIONS))
@pytest.mark.parametrize("curves", [PAPER, OPENSIM], ids=lambda c: c.name)
def test_casadi_jacobian_matches_differences(name: str, curves: CurveSet) -> None:
    p = _params(curves)
    fun, names = FUNCTIONS[name]
    xs = [ca.SX.sym(n, len(p)) for n in names]
    jac = ca.Function("j", xs, [ca.jacobian(fun(p, *xs), ca.vertcat(*xs))])
    s = _point(p, 1)
    x0 = [s[n].astype(float) for n in names]
    J = np.asarray(jac(*x0))
    numeric = np.zeros_like(J)
    column = 0
    for i, x in enumerate(x0):
        for m in range(x.size):
            h = FD_STEP * max(1.0, abs(x[m]))
            plus = [v.copy() for v in x0]
            minus = [v.copy() for v in x0]
            plus[i][m] += h
            minus[i][m] -= h
            numeric[:, column] = (fun(p, *plus) - fun(p, *minus)) / (2 * h)
            column += 1
    scale = max(1.0, float(np.max(np.abs(J))))
    assert np.max(np.abs(J - numeric)) / scale < FD_TOL


# --- Parameters -------------------------------------------------------------------------


def _muscle(name: str, **overrides) -> Muscle:
    values = dict(
        name=name,
        type="Millard2012EquilibriumMuscle",
        max_isometric_force=1000.0,
        optimal_fiber_length=0.1,
        tendon_slack_length=0.2,
        pennation_angle_at_optimal=0.1,
        max_contraction_velocity=10.0,
        activation_time_constant=0.01,
        deactivation_time_constant=0.04,
        path=(),
    )
    values.update(overrides)
    return Muscle(**values)


def _model(*muscles: Muscle) -> Model:
    return Model("m", "memory", 40000, np.array([0, -9.81, 0]), (), (), (), muscles)


def test_parameters_from_model() -> None:
    model = _model(
        _muscle("soleus", optimal_fiber_length=0.05, max_contraction_velocity=8.0),
        _muscle("tibant", max_isometric_force=900.0, activation_time_constant=None),
    )
    p = MuscleParameters.from_model(model)
    assert p.names == ("soleus", "tibant")
    _close(p.v_Mmax, [8.0 * 0.05, 10.0 * 0.1], ROUNDTRIP_TOL)  # [m/s]
    assert list(p.tau_a) == [0.015, 0.015] and list(p.tau_d) == [0.060, 0.060]
    assert p.curves is PAPER and list(p.F_M0) == [1000.0, 900.0]
    q = MuscleParameters.from_model(model, ["tibant"], curves="opensim", time_constants="model")
    assert q.names == ("tibant",) and q.curves is OPENSIM
    assert list(q.tau_a) == [0.015] and list(q.tau_d) == [0.04]  # file lacks tau_a
    r = MuscleParameters.from_model(
        model, tau_a=0.005, tau_d=0.005, kT=1000.0, max_contraction_velocity=10.0
    )
    assert r.curves.kT == 1000.0 and r.curves.c2 == PAPER.c2
    assert list(r.tau_a) == [0.005, 0.005]
    _close(r.v_Mmax, 10.0 * r.l_M0, ROUNDTRIP_TOL)
    with pytest.raises(KeyError, match="soleus, tibant"):
        MuscleParameters.from_model(model, ["gastroc"])
    with pytest.raises(ValueError, match="time_constants"):
        MuscleParameters.from_model(model, time_constants="file")


def test_parameters_replace_and_validate() -> None:
    p = _params()
    q = p.with_(tau_a=0.005, tau_d=0.005, kT=1000.0)
    assert q.curves.kT == 1000.0 and p.curves.kT == 35.0
    assert q.tau_a.shape == (3,) and np.all(q.tau_a == 0.005)
    assert dataclasses.replace(p, curves="opensim").curves is OPENSIM
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.F_M0 = np.ones(3)  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        p.F_M0[0] = 1.0
    with pytest.raises(ValueError, match="'pennate': l_M0"):
        p.with_(l_M0=[0.1, -0.1, 0.1])
    with pytest.raises(ValueError, match="alpha0"):
        p.with_(alpha0=2.0)
    with pytest.raises(ValueError, match="shape"):
        p.with_(F_M0=[1.0, 2.0])
    sub = p.subset(["long_tendon", 0])
    assert sub.names == ("long_tendon", "short_tendon") and list(sub.l_Ts) == [0.28, 0.06]
    assert p.optimal_fiber_length is p.l_M0
    assert not hasattr(p, "max_contraction_velocity")  # [l_M0/s] in files, v_Mmax is [m/s]


def test_parameters_from_gait10dof18musc() -> None:
    try:
        path = data_dir() / "gait10dof18musc" / "subject01.osim"
    except DataFileError:
        pytest.skip("shared data not found")
    if not path.is_file():
        pytest.skip("shared data not found")
    model = read_osim(path)
    p = MuscleParameters.from_model(model)
    assert len(p) == 18
    m = model.muscle("soleus_r")
    i = p.index("soleus_r")
    assert p.l_M0[i] == m.optimal_fiber_length
    assert p.v_Mmax[i] == pytest.approx(m.max_contraction_velocity * m.optimal_fiber_length)
    assert MuscleParameters.from_model(model, time_constants="model").tau_a[i] == (
        m.activation_time_constant
    )


# --- Parity with OpenSim 4.6 -----------------------------------------------------------

# Reads the request (JSON) on stdin and prints OpenSim's numbers (JSON): the
# curves of a default DeGrooteFregly2016Muscle at given points, and, for each
# case, the state quantities of a muscle spanning a slider joint from the
# ground origin to a body origin (so l_MT is the coordinate, v_MT its speed).
_OPENSIM_SCRIPT = r"""
import json, sys
import opensim as osim
osim.Logger.setLevelString("error")
request = json.load(sys.stdin)
m = osim.DeGrooteFregly2016Muscle()
c = request["curves"]
cls = osim.DeGrooteFregly2016Muscle
curves = {
    "tendon_force_length": [m.calcTendonForceMultiplier(x) for x in c["lT"]],
    "tendon_force_length_derivative": [m.calcTendonForceMultiplierDerivative(x) for x in c["lT"]],
    "tendon_force_length_inverse": [m.calcTendonForceLengthInverseCurve(x) for x in c["FT"]],
    "active_force_length": [m.calcActiveForceLengthMultiplier(x) for x in c["lM"]],
    "passive_force_length": [m.calcPassiveForceMultiplier(x) for x in c["lM"]],
    "force_velocity": [cls.calcForceVelocityMultiplier(x) for x in c["vM"]],
    "force_velocity_inverse": [cls.calcForceVelocityInverseCurve(x) for x in c["fv"]],
}
cases = []
for mp, group in zip(request["muscles"], request["cases"]):
    model = osim.Model()
    body = osim.Body("b", 1.0, osim.Vec3(0), osim.Inertia(1))
    model.addBody(body)
    joint = osim.SliderJoint("s", model.getGround(), body)
    model.addJoint(joint)
    mus = osim.DeGrooteFregly2016Muscle()
    mus.setName("m")
    mus.set_max_isometric_force(mp["F_M0"])
    mus.set_optimal_fiber_length(mp["l_M0"])
    mus.set_tendon_slack_length(mp["l_Ts"])
    mus.set_pennation_angle_at_optimal(mp["alpha0"])
    mus.set_max_contraction_velocity(mp["vmax"])
    mus.addNewPathPoint("o", model.getGround(), osim.Vec3(0))
    mus.addNewPathPoint("i", body, osim.Vec3(0))
    model.addForce(mus)
    s = model.initSystem()
    q = joint.getCoordinate()
    out = []
    for k in group:
        q.setValue(s, k["lMT"])
        q.setSpeedValue(s, k["vMT"])
        mus.setActivation(s, k["a"])
        mus.setNormalizedTendonForce(s, k["FT"])
        model.realizeVelocity(s)
        model.setControls(s, osim.Vector(1, k["e"]))
        model.realizeAcceleration(s)
        out.append({
            "lMT": mus.getLength(s),
            "vMT": mus.getLengtheningSpeed(s),
            "dadt": mus.getStateVariableDerivativeValue(s, "activation"),
            "dFTdt": mus.getStateVariableDerivativeValue(s, "normalized_tendon_force"),
            "lM": mus.getNormalizedFiberLength(s),
            "cos": mus.getCosPennationAngle(s),
            "residual": mus.calcEquilibriumResidual(
                k["lMT"], k["vMT"], k["a"], k["FT"], k["dFT"]),
            "rigid_active_fiber_force": mus.calcInextensibleTendonActiveFiberForce(s, k["a"]),
        })
    cases.append(out)
print(json.dumps({"version": osim.__version__, "curves": curves, "cases": cases}))
"""

CURVE_POINTS = {
    "lT": np.linspace(0.96, 1.08, 61),
    "FT": np.linspace(0.0, 5.0, 51),
    "lM": np.linspace(0.2, 1.8, 81),
    "vM": np.linspace(-1.0, 1.0, 41),
    "fv": np.linspace(0.0, 1.78, 41),
}
CURVE_ARGUMENT = {
    "tendon_force_length": "lT",
    "tendon_force_length_derivative": "lT",
    "tendon_force_length_inverse": "FT",
    "active_force_length": "lM",
    "passive_force_length": "lM",
    "force_velocity": "vM",
    "force_velocity_inverse": "fv",
}
CURVES = {
    f.__name__: f
    for f in (
        tendon_force_length,
        tendon_force_length_derivative,
        tendon_force_length_inverse,
        active_force_length,
        passive_force_length,
        force_velocity,
        force_velocity_inverse,
    )
}


def _opensim_request(p: MuscleParameters, count: int, curve_points: dict) -> dict:
    s = _states(p, count)
    rng = np.random.default_rng(RNG_SEED + 1)
    e = rng.uniform(0.0, 1.0, s["a"].shape)
    dFT = rng.uniform(-5.0, 5.0, s["a"].shape)  # [1/s]
    muscles = [
        dict(
            F_M0=p.F_M0[i],
            l_M0=p.l_M0[i],
            l_Ts=p.l_Ts[i],
            alpha0=p.alpha0[i],
            vmax=p.v_Mmax[i] / p.l_M0[i],
        )
        for i in range(len(p))
    ]
    cases = [
        [
            dict(
                lMT=s["lMT"][j, i],
                vMT=s["vMT"][j, i],
                a=s["a"][j, i],
                e=e[j, i],
                FT=s["FT"][j, i],
                dFT=dFT[j, i],
            )
            for j in range(count)
        ]
        for i in range(len(p))
    ]
    curves = {k: list(map(float, v)) for k, v in curve_points.items()}
    return json.loads(
        json.dumps({"curves": curves, "muscles": muscles, "cases": cases}, default=float)
    )


def _ours(p: MuscleParameters, request: dict) -> dict:
    """Our values of everything _OPENSIM_SCRIPT computes, same layout."""
    curves = {
        name: CURVES[name](np.array(request["curves"][arg]), OPENSIM)
        for name, arg in CURVE_ARGUMENT.items()
    }
    cases = []
    for i, group in enumerate(request["cases"]):
        pi = p.subset([i])
        k = {key: np.array([c[key] for c in group]) for key in group[0]}
        lM = fiber_length_from_tendon_force(pi, k["FT"], k["lMT"])
        lM_rigid, vM_rigid, cos_rigid = rigid_tendon_kinematics(pi, k["lMT"], k["vMT"])
        active, _ = rigid_tendon_forces(pi, k["lMT"], k["vMT"])
        cases.append(
            {
                "dadt": activation_derivative(pi, k["e"], k["a"]),
                "dFTdt": f1(pi, k["a"], k["FT"], k["lMT"], k["vMT"]),
                "lM": lM,
                "cos": cos_pennation(pi, lM),
                # OpenSim's residual is F~T - F~M cos(alpha): minus ours.
                "residual": -f3(
                    pi, k["a"], k["FT"], k["dFT"] / 10.0, k["lMT"], k["vMT"], normalized=True
                ),
                # OpenSim returns the active fiber force along the fiber.
                "rigid_active_fiber_force": k["a"] * active / cos_rigid,
            }
        )
    return {"curves": curves, "cases": cases}


def _compare(ours: dict, theirs: dict) -> dict[str, float]:
    errors = {}
    for name, values in theirs["curves"].items():
        errors[name] = _close(ours["curves"][name], values, PARITY_TOL)
    for key in ours["cases"][0]:
        worst = 0.0
        for o, t in zip(ours["cases"], theirs["cases"], strict=True):
            worst = max(worst, _close(o[key], [c[key] for c in t], PARITY_STATE_TOL))
        errors[key] = worst
    return errors


# Numbers from OpenSim 4.6 (pip package ``opensim`` 4.6), obtained by running
# _OPENSIM_SCRIPT on REGRESSION_REQUEST with the muscles of
# _params(OPENSIM), i.e. ``python -c _OPENSIM_SCRIPT < request.json``.
REGRESSION_CASES = [
    [dict(lMT=0.18, vMT=0.05, a=0.6, e=0.9, FT=0.7, dFT=2.0)],
    [dict(lMT=0.175, vMT=-0.1, a=0.3, e=0.1, FT=0.4, dFT=-1.5)],
    [dict(lMT=0.33, vMT=0.2, a=0.8, e=0.5, FT=1.1, dFT=4.0)],
]
REGRESSION_POINTS = {
    "lT": [0.98, 1.0, 1.03, 1.06],
    "FT": [0.0, 0.5, 1.0, 3.0],
    "lM": [0.3, 0.8, 1.0, 1.4, 1.7],
    "vM": [-1.0, -0.5, 0.0, 0.5, 1.0],
    "fv": [0.1, 0.8, 1.0, 1.5],
}
OPENSIM_NUMBERS = {
    "curves": {
        "tendon_force_length": [-0.10374634264449258, 0.0, 0.39903076653078134, 1.5941892962522772],
        "tendon_force_length_derivative": [
            3.5196612656033324,
            7.313303956032887,
            21.904470373274876,
            65.6072583907682,
        ],
        "tendon_force_length_inverse": [1.0, 1.0342598359380903, 1.049, 1.07582315021797],
        "active_force_length": [
            0.014226524352422077,
            0.8364395661146519,
            1.0000000000000002,
            0.3802428537960307,
            0.06398030475960492,
        ],
        "passive_force_length": [
            8.381267860370745e-05,
            0.004739942143981772,
            0.01822882382007152,
            0.2635320144695218,
            1.9478178537332802,
        ],
        "force_velocity": [
            0.0,
            0.2340363935488039,
            0.9999999999999999,
            1.5884234012498917,
            1.7943429635553223,
        ],
        "force_velocity_inverse": [
            -0.7422172395005496,
            -0.07778159848125296,
            4.087212018499779e-17,
            0.3648092086559874,
        ],
    },
    "cases": [
        [
            {
                "dadt": 10.752110083227134,
                "dFTdt": -16.571488426761505,
                "lM": 0.9794336813317388,
                "cos": 1.0,
                "residual": 0.0343428031695997,
                "rigid_active_fiber_force": 657.4067145391298,
            }
        ],
        [
            {
                "dadt": -8.492207471365989,
                "dFTdt": -37.01663799023124,
                "lM": 1.083579602856176,
                "cos": 0.9486094860233494,
                "residual": 0.20713846770741362,
                "rigid_active_fiber_force": 369.99835932871247,
            }
        ],
        [
            {
                "dadt": -10.08339703883075,
                "dFTdt": -7.959837028757588,
                "lM": 0.828082410479469,
                "cos": 0.9789070370842311,
                "residual": 0.06462051338028241,
                "rigid_active_fiber_force": 3866.990135856838,
            }
        ],
    ],
}


def test_opensim_parity_stored_numbers() -> None:
    p = _params(OPENSIM)
    request = {"curves": REGRESSION_POINTS, "cases": REGRESSION_CASES}
    _compare(_ours(p, request), OPENSIM_NUMBERS)


def test_opensim_parity_live() -> None:
    if importlib.util.find_spec("opensim") is None:
        pytest.skip("opensim is not installed")
    p = _params(OPENSIM)
    request = _opensim_request(p, 40, CURVE_POINTS)
    run = subprocess.run(
        [sys.executable, "-c", _OPENSIM_SCRIPT],
        input=json.dumps(request),
        capture_output=True,
        text=True,
        timeout=300,
    )
    if run.returncode != 0 and "ImportError" in run.stderr:
        pytest.skip(f"opensim does not import: {run.stderr.strip().splitlines()[-1]}")
    assert run.returncode == 0, run.stderr
    theirs = json.loads(run.stdout.strip().splitlines()[-1])
    ours = _ours(p, request)
    for i, group in enumerate(theirs["cases"]):
        _close([c["lMT"] for c in group], [k["lMT"] for k in request["cases"][i]], PARITY_TOL)
        _close([c["vMT"] for c in group], [k["vMT"] for k in request["cases"][i]], PARITY_TOL)
    errors = _compare(ours, theirs)
    print("OpenSim", theirs["version"], "max relative errors:", errors)
