"""Dimensionless muscle-tendon characteristics of De Groote et al. (2016).

The curves of the online supplement (eqs. S1-S4, S7, S13), written once and
evaluated by NumPy or CasADi alike (see :mod:`mrsolve.muscles.backend`).
Their constants come in a :class:`CurveSet`; two are provided:

``PAPER``
    Table 1 of the supplement, as printed.
``OPENSIM``
    The constants of OpenSim 4.6's ``DeGrooteFregly2016Muscle`` (default
    properties), which adjust the paper's so that the curves pass through
    their key points: ``f_t(1) = 0`` (c2 = 1, c3 = 0.2), ``f_t(1.049) = 1``
    (kT from the tendon strain at one normalized force, 0.049),
    ``f_act(1) = 1`` (b11), ``f_v(-1) = 0`` and ``f_v(0) = 1`` (d1, d4), and a
    passive curve that is zero at a normalized fiber length of 0.2 instead of 1.

Two corrections of the supplement's printed formulas are applied, as in
OpenSim: the denominator of each Gaussian's exponent in eq. S2 is squared,
``(b3 + b4 lM~)^2``, without which the curve does not peak at lM~ = 1; and the
inverse force-velocity curve (S13) subtracts d3 before dividing by d2.

Arguments and results are dimensionless: normalized tendon length
``lT~ = l_T / l_T^s``, normalized fiber length ``lM~ = l_M / l_M^0``,
normalized fiber velocity ``vM~ = v_M / v_M^max`` (positive when
lengthening), and forces normalized by the maximal isometric force F_M^0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from .backend import Value, arcsinh, as_value, exp, log, sinh

__all__ = [
    "CurveSet",
    "PAPER",
    "OPENSIM",
    "CURVE_SETS",
    "curve_set",
    "tendon_stiffness_from_strain",
    "tendon_force_length",
    "tendon_force_length_inverse",
    "tendon_force_length_derivative",
    "active_force_length",
    "passive_force_length",
    "force_velocity",
    "force_velocity_inverse",
]

Gaussian = tuple[float, float, float, float]


@dataclass(frozen=True)
class CurveSet:
    """Constants of the four characteristics (all dimensionless).

    Attributes:
        name: Label (``paper``, ``opensim``, or a user's).
        kT: Tendon stiffness parameter of f_t (eq. S1).
        c1: Tendon curve scale (S1).
        c2: Tendon curve shift (S1), in normalized tendon length.
        c3: Tendon curve offset (S1); f_t tends to -c3 for a slack tendon.
        gaussians: The three terms (b1i, b2i, b3i, b4i), i = 1..3, of the
            active force-length curve (S2): amplitude, centre [lM~], and the
            width b3i + b4i lM~ [lM~].
        kpe: Passive curve exponential shape factor (S3).
        e0: Passive fiber strain at one normalized force (S3).
        passive_zero_length: Normalized fiber length where the passive
            curve is zero: 1 in the paper (S3), 0.2 in OpenSim.
        d1, d2, d3, d4: Force-velocity constants (S4).
        active_width_scale: OpenSim's ``active_force_width_scale``: the
            active curve is evaluated at ``(lM~ - 1) / scale + 1``; 1 leaves
            it as published.
    """

    name: str
    kT: float
    c1: float
    c2: float
    c3: float
    gaussians: tuple[Gaussian, Gaussian, Gaussian]
    kpe: float
    e0: float
    passive_zero_length: float
    d1: float
    d2: float
    d3: float
    d4: float
    active_width_scale: float = 1.0

    def with_(self, **changes) -> CurveSet:
        """A copy with some constants replaced, e.g. ``PAPER.with_(kT=1000)``."""
        return replace(self, **changes)


def tendon_stiffness_from_strain(
    strain: float, c1: float = 0.2, c2: float = 1.0, c3: float = 0.2
) -> float:
    """kT such that f_t(1 + strain) = 1, i.e. solving
    ``c1 exp(kT (1 + strain - c2)) - c3 = 1`` as OpenSim's
    ``DeGrooteFregly2016Muscle::getTendonStiffnessParameter`` does.

    Args:
        strain: Tendon strain at one normalized force [-] (OpenSim's
            ``tendon_strain_at_one_norm_force``, default 0.049).
        c1, c2, c3: Tendon curve constants [-].

    Returns:
        kT [-].
    """
    return math.log((1.0 + c3) / c1) / (1.0 + strain - c2)


PAPER = CurveSet(
    name="paper",
    kT=35.0,
    c1=0.200,
    c2=0.995,
    c3=0.250,
    gaussians=(
        (0.815, 1.055, 0.162, 0.063),
        (0.433, 0.717, -0.030, 0.200),
        (0.100, 1.000, 0.354, 0.000),
    ),
    kpe=4.0,
    e0=0.6,
    passive_zero_length=1.0,
    d1=-0.318,
    d2=-8.149,
    d3=-0.374,
    d4=0.886,
)

# Constants as declared in OpenSim 4.6's DeGrooteFregly2016Muscle.h (the
# active curve from the authors' code at simtk.org/projects/optcntrlmuscle,
# b11 then adjusted for f_act(1) = 1; d1, d4 solved for f_v(-1) = 0 and
# f_v(0) = 1). tests/test_muscles.py re-derives b11, d1 and d4 from those
# conditions.
OPENSIM = CurveSet(
    name="opensim",
    kT=tendon_stiffness_from_strain(0.049, c1=0.200, c2=1.0, c3=0.200),
    c1=0.200,
    c2=1.0,
    c3=0.200,
    gaussians=(
        (0.8150671134243542, 1.055033428970575, 0.162384573599574, 0.063303448465465),
        (0.433004984392647, 0.716775413397760, -0.029947116970696, 0.200356847296188),
        (0.1, 1.0, 0.353553390593274, 0.0),
    ),
    kpe=4.0,
    e0=0.6,
    passive_zero_length=0.2,
    d1=-0.3211346127989808,
    d2=-8.149,
    d3=-0.374,
    d4=0.8825327733249912,
)

CURVE_SETS: dict[str, CurveSet] = {"paper": PAPER, "opensim": OPENSIM}


def curve_set(name: str | CurveSet) -> CurveSet:
    """The curve set called `name` (``paper`` or ``opensim``); a
    :class:`CurveSet` is returned as it is."""
    if isinstance(name, CurveSet):
        return name
    try:
        return CURVE_SETS[name.lower()]
    except (KeyError, AttributeError):
        raise ValueError(
            f"unknown curve set {name!r}; choose one of {', '.join(CURVE_SETS)}"
        ) from None


def tendon_force_length(lT: Value, curves: CurveSet = PAPER) -> Value:
    """f_t (eq. S1): normalized tendon force [-] at normalized tendon length
    lT~ [-]. Negative below slack (tends to -c3) for better conditioning."""
    c = curves
    return c.c1 * exp(c.kT * (as_value(lT) - c.c2)) - c.c3


def tendon_force_length_inverse(FT: Value, curves: CurveSet = PAPER) -> Value:
    """f_t^-1 (eq. S7): normalized tendon length lT~ [-] at normalized tendon
    force FT~ [-] > -c3."""
    c = curves
    return log((as_value(FT) + c.c3) / c.c1) / c.kT + c.c2


def tendon_force_length_derivative(lT: Value, curves: CurveSet = PAPER) -> Value:
    """d f_t / d lT~ (the factor of eq. S6) [-] at normalized tendon length lT~ [-]."""
    c = curves
    return c.c1 * c.kT * exp(c.kT * (as_value(lT) - c.c2))


def active_force_length(lM: Value, curves: CurveSet = PAPER) -> Value:
    """f_act (eq. S2, with the squared denominator): active force-length
    multiplier [-] at normalized fiber length lM~ [-]; peaks near 1 at lM~ = 1."""
    x = (as_value(lM) - 1.0) / curves.active_width_scale + 1.0
    return sum(
        b1 * exp(-0.5 * (x - b2) ** 2 / (b3 + b4 * x) ** 2) for b1, b2, b3, b4 in curves.gaussians
    )


def passive_force_length(lM: Value, curves: CurveSet = PAPER) -> Value:
    """f_pas (eq. S3, generalized as in OpenSim): passive force-length
    multiplier [-] at normalized fiber length lM~ [-]; zero at
    ``passive_zero_length``, one at lM~ = 1 + e0.

    With ``z = exp(kpe (passive_zero_length - 1) / e0)``,
    ``f_pas = (exp(kpe (lM~ - 1) / e0) - z) / (exp(kpe) - z)``; the paper's
    passive_zero_length = 1 gives z = 1 and eq. S3 as printed. Below
    passive_zero_length the curve is negative, down to -z / (exp(kpe) - z)
    (-0.019 for the paper's constants).
    """
    c = curves
    zero = math.exp(c.kpe * (c.passive_zero_length - 1.0) / c.e0)
    return (exp(c.kpe * (as_value(lM) - 1.0) / c.e0) - zero) / (math.exp(c.kpe) - zero)


def force_velocity(vM: Value, curves: CurveSet = PAPER) -> Value:
    """f_v (eq. S4): force-velocity multiplier [-] at normalized fiber velocity
    vM~ [-] (lengthening positive; domain [-1, 1]).

    ``d1 log(u + sqrt(u^2 + 1)) + d4`` with ``u = d2 vM~ + d3`` is evaluated
    as ``d1 arcsinh(u) + d4``, the same function without the cancellation
    of the logarithm's argument at large negative u.
    """
    c = curves
    return c.d1 * arcsinh(c.d2 * as_value(vM) + c.d3) + c.d4


def force_velocity_inverse(fv: Value, curves: CurveSet = PAPER) -> Value:
    """f_v^-1 (eq. S13 with its missing -d3): normalized fiber velocity vM~ [-]
    at force-velocity multiplier fv [-]."""
    c = curves
    return (sinh((as_value(fv) - c.d4) / c.d1) - c.d3) / c.d2
