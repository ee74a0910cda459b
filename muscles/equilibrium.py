"""Hill-model muscle-tendon equilibrium and the four contraction dynamics.

The muscle-tendon unit of De Groote et al. (2016), eqs. 3-7: a tendon of
length l_T in series with a fiber of length l_M at pennation angle alpha,

    F_T = F_M^0 f_t(lT~)                                             (3)
    F_M = F_M^0 [a f_act(lM~) f_v(vM~) + f_pas(lM~)]                 (4)
    l_MT = l_T + l_M cos(alpha)                                      (5)
    l_M sin(alpha) = l_M^0 sin(alpha_0)   (constant fiber width)      (6)
    F_T = F_M cos(alpha)                                              (7)

and the functions f1..f4 of the online supplement that impose it in the
four formulations. Formula S26/S31 of the supplement print ``- f_pas``; the
passive force adds to the active one (eq. 4), as used here.

Conventions (all functions): ``params`` first; activation a, excitation e,
normalized tendon force FT~ = F_T / F_M^0, normalized fiber length
lM~ = l_M / l_M^0, normalized tendon length lT~ = l_T / l_T^s and
normalized fiber velocity vM~ = v_M / v_M^max are dimensionless; the
muscle-tendon length l_MT is in [m] and its lengthening velocity v_MT in
[m/s]; forces returned in newtons say so. Inputs broadcast against the
per-muscle arrays of ``params``: NumPy arrays along their last axis, CasADi
values as columns (n, 1) or matrices (n, N). NumPy in, NumPy out; CasADi
in, CasADi out.
"""

from __future__ import annotations

import numpy as np

from .backend import Value, as_value, clip, sqrt
from .curves import (
    CurveSet,
    active_force_length,
    force_velocity,
    force_velocity_inverse,
    passive_force_length,
    tendon_force_length,
    tendon_force_length_derivative,
    tendon_force_length_inverse,
)
from .parameters import MuscleParameters

__all__ = [
    "TENDON_FORCE_SCALE",
    "cos_pennation",
    "fiber_length_from_tendon_length",
    "tendon_length_from_fiber_length",
    "fiber_length_from_tendon_force",
    "tendon_force_from_fiber_length",
    "f1",
    "f2",
    "f3",
    "f4",
    "rigid_tendon_kinematics",
    "rigid_tendon_forces",
    "slack_tendon",
    "steady_tendon_force",
]

#: s_F of eq. 14: dFT~/dt = s_F u_F [1/s].
TENDON_FORCE_SCALE = 10.0


# --- Geometry (eqs. 5, 6, S15-S18, S22, S23) -------------------------------


def slack_tendon(params: MuscleParameters, lMT: Value) -> Value:
    """Whether the muscle-tendon unit is no longer than its tendon at zero
    force, l_MT <= l_T^s f_t^-1(0) [m] (f_t^-1(0) = 1.0014 with the paper's
    curve, 1 with OpenSim's): the tendon is slack whatever the fiber does,
    and the muscle transmits no force (elementwise; bool for NumPy, 0/1 for
    CasADi)."""
    return as_value(lMT) <= params.l_Ts * tendon_force_length_inverse(0.0, params.curves)


def _fiber_along_tendon(p: MuscleParameters, lM: Value) -> Value:
    """l_M cos(alpha) [m] from lM~ [-] (eq. S22)."""
    return sqrt((p.l_M0 * lM) ** 2 - p.fiber_width**2)


def _from_tendon_length(p: MuscleParameters, lT: Value, lMT: Value) -> tuple[Value, Value]:
    """(lM~ [-], cos alpha [-]) from lT~ [-] and l_MT [m] (eqs. S16-S18)."""
    along = lMT - p.l_Ts * lT  # l_M cos(alpha) [m]
    fiber = sqrt(p.fiber_width**2 + along**2)  # l_M [m]
    return fiber / p.l_M0, along / fiber


def _from_fiber_length(p: MuscleParameters, lM: Value, lMT: Value) -> tuple[Value, Value]:
    """(lT~ [-], cos alpha [-]) from lM~ [-] and l_MT [m] (eqs. S23, S18)."""
    along = _fiber_along_tendon(p, lM)  # [m]
    return (lMT - along) / p.l_Ts, along / (p.l_M0 * lM)


def cos_pennation(params: MuscleParameters, lM: Value) -> Value:
    """cos(alpha) [-] at normalized fiber length lM~ [-] (eqs. 6, S22)."""
    lM = as_value(lM)
    return _fiber_along_tendon(params, lM) / (params.l_M0 * lM)


def fiber_length_from_tendon_length(params: MuscleParameters, lT: Value, lMT: Value) -> Value:
    """Normalized fiber length lM~ [-] from normalized tendon length lT~ [-]
    and muscle-tendon length l_MT [m] (eq. S17)."""
    return _from_tendon_length(params, as_value(lT), as_value(lMT))[0]


def tendon_length_from_fiber_length(params: MuscleParameters, lM: Value, lMT: Value) -> Value:
    """Normalized tendon length lT~ [-] from normalized fiber length lM~ [-]
    and muscle-tendon length l_MT [m] (eq. S23)."""
    return _from_fiber_length(params, as_value(lM), as_value(lMT))[0]


def fiber_length_from_tendon_force(params: MuscleParameters, FT: Value, lMT: Value) -> Value:
    """Normalized fiber length lM~ [-] in equilibrium with normalized tendon
    force FT~ [-] at muscle-tendon length l_MT [m] (eqs. S7, S17)."""
    lT = tendon_force_length_inverse(FT, params.curves)
    return _from_tendon_length(params, lT, as_value(lMT))[0]


def tendon_force_from_fiber_length(params: MuscleParameters, lM: Value, lMT: Value) -> Value:
    """Normalized tendon force FT~ [-] (multiply by F_M0 for [N]) at
    normalized fiber length lM~ [-] and muscle-tendon length l_MT [m]
    (eqs. S23, 3): the force of formulations 2 and 4 in the moment balance."""
    return tendon_force_length(tendon_length_from_fiber_length(params, lM, lMT), params.curves)


# --- Fiber force and velocity (eqs. 4, 7, S11-S14, S19, S27) ---------------


def _fiber_force_along_tendon(c: CurveSet, lM: Value, vM: Value, cos: Value) -> tuple[Value, Value]:
    """(f_act f_v cos alpha, f_pas cos alpha) [-]: the fiber force along the
    tendon per unit activation and its passive part, over F_M0 (eqs. 4, 7)."""
    return (
        active_force_length(lM, c) * force_velocity(vM, c) * cos,
        passive_force_length(lM, c) * cos,
    )


def _no_damping(p: MuscleParameters, what: str) -> None:
    if (p.fiber_damping > 0).any():
        raise ValueError(
            f"{what} solves the force-velocity curve for the fiber velocity, which fiber "
            "damping makes implicit; use formulation 3 or 4 (implicit) with fiber_damping > 0"
        )


#: The force-velocity multiplier is limited to this range before it is
#: inverted in the explicit formulations: a weakly active, much stretched
#: fiber (at a starting point) asks for multipliers of 1e3 and more, whose
#: inverse's sinh overflows, and so do the squares of its derivatives in
#: the Hessian. With |fv| <= 90 the sinh's argument stays below 300 (values
#: up to 1e130, their squares finite). Tighter limits move the optimum
#: (limited to the curve's range (0, 1.8), the simple model's formulation 1
#: optimum goes from 0.32256 to 0.32240; to [-10, 10], to 0.32245): the
#: optimum has weakly active fibers with large multipliers [-].
FORCE_VELOCITY_RANGE = (-90.0, 90.0)


def _fiber_velocity_from_force(c: CurveSet, a: Value, lM: Value, FT: Value, cos: Value) -> Value:
    """vM~ [-] at which the fiber balances tendon force FT~ [-] (eqs. S19,
    S14, S13); requires a f_act(lM~) > 0."""
    fv = (FT / cos - passive_force_length(lM, c)) / (a * active_force_length(lM, c))
    return force_velocity_inverse(clip(fv, *FORCE_VELOCITY_RANGE), c)


def _fiber_velocity_from_tendon(p: MuscleParameters, vMT: Value, vT: Value, cos: Value) -> Value:
    """vM~ [-] from v_MT [m/s] and normalized tendon velocity
    vT~ = (dl_T/dt) / l_T^s [1/s] (eq. S27)."""
    return (vMT - p.l_Ts * vT) * cos / p.v_Mmax


def _residual(
    p: MuscleParameters,
    a: Value,
    lM: Value,
    vM: Value,
    cos: Value,
    FT: Value,
    normalized: bool,
) -> Value:
    """F_M cos(alpha) - F_T, [N] or over F_M0 [-] (eqs. S26, S31), the fiber
    force including the damping of its parallel element (``fiber_damping``)."""
    active, passive = _fiber_force_along_tendon(p.curves, lM, vM, cos)
    r = a * active + passive - FT  # [-]
    if (p.fiber_damping > 0).any():
        r = r + p.fiber_damping * vM * cos
    return r if normalized else p.F_M0 * r


# --- The four formulations (eqs. 12-17, S5-S31) -----------------------------


def f1(params: MuscleParameters, a: Value, FT: Value, lMT: Value, vMT: Value) -> Value:
    """Formulation 1, explicit with tendon-force state: dFT~/dt [1/s] (eq. S6).

    Args:
        params: Muscle parameters.
        a: Activation [-] (> 0: the force-velocity multiplier divides by it).
        FT: Normalized tendon force FT~ [-].
        lMT: Muscle-tendon length [m].
        vMT: Muscle-tendon lengthening velocity [m/s].
    """
    _no_damping(params, "formulation 1")
    a, FT, lMT, vMT = (as_value(x) for x in (a, FT, lMT, vMT))
    c = params.curves
    lT = tendon_force_length_inverse(FT, c)  # [-] (S7)
    lM, cos = _from_tendon_length(params, lT, lMT)
    vM = _fiber_velocity_from_force(c, a, lM, FT, cos)  # [-]
    vT = (vMT - params.v_Mmax * vM / cos) / params.l_Ts  # [1/s] (S12)
    return tendon_force_length_derivative(lT, c) * vT  # (S6)


def f2(
    params: MuscleParameters, a: Value, lM: Value, lMT: Value, vMT: Value | None = None
) -> Value:
    """Formulation 2, explicit with fiber-length state: dlM~/dt [1/s] (eq. S21).

    Args:
        params: Muscle parameters.
        a: Activation [-] (> 0).
        lM: Normalized fiber length lM~ [-].
        lMT: Muscle-tendon length [m].
        vMT: Muscle-tendon velocity [m/s]; accepted for a signature like
            that of :func:`f1` and unused: with the fiber length as state,
            the equilibrium fixes the fiber velocity without it.
    """
    _no_damping(params, "formulation 2")
    a, lM, lMT = (as_value(x) for x in (a, lM, lMT))
    c = params.curves
    lT, cos = _from_fiber_length(params, lM, lMT)
    vM = _fiber_velocity_from_force(c, a, lM, tendon_force_length(lT, c), cos)
    return params.v_Mmax / params.l_M0 * vM


def f3(
    params: MuscleParameters,
    a: Value,
    FT: Value,
    uF: Value,
    lMT: Value,
    vMT: Value,
    sF: float = TENDON_FORCE_SCALE,
    *,
    normalized: bool = False,
) -> Value:
    """Formulation 3, implicit with tendon-force state: the residual of
    eq. S26, zero when dFT~/dt = sF uF is consistent with the Hill model.

    Args:
        params: Muscle parameters.
        a: Activation [-] (>= 0).
        FT: Normalized tendon force FT~ [-].
        uF: Scaled tendon force derivative [-] (eq. 14), dFT~/dt = sF uF.
        lMT: Muscle-tendon length [m].
        vMT: Muscle-tendon lengthening velocity [m/s].
        sF: Scale s_F [1/s].
        normalized: Divide the residual by F_M0.

    Returns:
        F_M cos(alpha) - F_T [N], or over F_M0 [-] when `normalized`.
    """
    a, FT, uF, lMT, vMT = (as_value(x) for x in (a, FT, uF, lMT, vMT))
    c = params.curves
    lT = tendon_force_length_inverse(FT, c)
    lM, cos = _from_tendon_length(params, lT, lMT)
    vT = sF * uF / tendon_force_length_derivative(lT, c)  # [1/s] (S28)
    vM = _fiber_velocity_from_tendon(params, vMT, vT, cos)
    return _residual(params, a, lM, vM, cos, FT, normalized)


def f4(
    params: MuscleParameters,
    a: Value,
    lM: Value,
    uv: Value,
    lMT: Value,
    *,
    normalized: bool = False,
) -> Value:
    """Formulation 4, implicit with fiber-length state: the residual of
    eq. S31, zero when vM~ = uv is consistent with the Hill model
    (dlM~/dt = v_M^max / l_M^0 uv, eq. 16).

    Args:
        params: Muscle parameters.
        a: Activation [-] (>= 0).
        lM: Normalized fiber length lM~ [-].
        uv: Normalized fiber velocity vM~ [-].
        lMT: Muscle-tendon length [m].
        normalized: Divide the residual by F_M0.

    Returns:
        F_M cos(alpha) - F_T [N], or over F_M0 [-] when `normalized`.
    """
    a, lM, uv, lMT = (as_value(x) for x in (a, lM, uv, lMT))
    lT, cos = _from_fiber_length(params, lM, lMT)
    FT = tendon_force_length(lT, params.curves)
    return _residual(params, a, lM, uv, cos, FT, normalized)


# --- Rigid tendon (static optimization) -------------------------------------


def rigid_tendon_kinematics(
    params: MuscleParameters, lMT: Value, vMT: Value
) -> tuple[Value, Value, Value]:
    """Fiber state of a rigid tendon (l_T = l_T^s) from the motion.

    Args:
        params: Muscle parameters.
        lMT: Muscle-tendon length [m].
        vMT: Muscle-tendon lengthening velocity [m/s].

    Returns:
        (lM~ [-], vM~ [-], cos alpha [-]).
    """
    lMT, vMT = as_value(lMT), as_value(vMT)
    lM, cos = _from_tendon_length(params, 1.0, lMT)
    return lM, _fiber_velocity_from_tendon(params, vMT, 0.0, cos), cos


def rigid_tendon_forces(params: MuscleParameters, lMT: Value, vMT: Value) -> tuple[Value, Value]:
    """Tendon force of a rigid tendon as a linear function of activation:
    ``F_T = a * active + passive`` (eqs. 4, 7 with l_T = l_T^s).

    Args:
        params: Muscle parameters.
        lMT: Muscle-tendon length [m].
        vMT: Muscle-tendon lengthening velocity [m/s].

    Returns:
        (active [N], passive [N]): F_M0 f_act f_v cos(alpha) and
        F_M0 (f_pas + fiber_damping vM~) cos(alpha).
    """
    lM, vM, cos = rigid_tendon_kinematics(params, lMT, vMT)
    active, passive = _fiber_force_along_tendon(params.curves, lM, vM, cos)
    if (params.fiber_damping > 0).any():
        passive = passive + params.fiber_damping * vM * cos
    return params.F_M0 * active, params.F_M0 * passive


def steady_tendon_force(
    params: MuscleParameters,
    a: np.ndarray,
    lMT: np.ndarray,
    vMT: np.ndarray,
    bounds: tuple[float, float],
    iterations: int = 60,
) -> np.ndarray:
    """Normalized tendon force FT~ [-] at which the fiber, at activation a
    [-], balances the tendon while the tendon keeps its length (v_T = 0:
    the fiber takes all of v_MT [m/s]; l_MT in [m]): the compliant-tendon
    counterpart of :func:`rigid_tendon_forces`, a start for the contraction
    state consistent with the explicit dynamics (f1 and f2 stay finite
    there). Found by bisection within `bounds` (min, max FT~); where the
    fiber pulls less than the lower bound even there (a fiber too short for
    its passive force) or the tendon is slack (:func:`slack_tendon`), the
    lower bound; where it pulls more than the upper bound, the upper bound.
    NumPy only; arrays broadcast as the other functions'.
    """
    lo, hi = (float(b) for b in bounds)
    a, lMT, vMT = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (a, lMT, vMT)))

    def surplus(FT):  # fiber force along the tendon minus FT~, NaN as "too short"
        lM, cos = _from_tendon_length(params, tendon_force_length_inverse(FT, params.curves), lMT)
        vM = _fiber_velocity_from_tendon(params, vMT, 0.0, cos)
        return np.nan_to_num(_residual(params, a, lM, vM, cos, FT, True), nan=-np.inf)

    low, high = np.full(a.shape, lo), np.full(a.shape, hi)
    for _ in range(iterations):
        mid = 0.5 * (low + high)
        pulls = surplus(mid) > 0
        low, high = np.where(pulls, mid, low), np.where(pulls, high, mid)
    FT = np.where(surplus(np.full(a.shape, lo)) <= 0, lo, 0.5 * (low + high))
    FT = np.where(surplus(np.full(a.shape, hi)) >= 0, hi, FT)
    return np.where(slack_tendon(params, lMT), lo, FT)
