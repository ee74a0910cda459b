"""Activation dynamics (eqs. 1-2 of De Groote et al. 2016, after Winters).

A tanh switch blends the activation and deactivation time constants:

    f = 0.5 tanh(b (e - a))                                           (1)
    da/dt = [ (f + 0.5) / (tau_a (0.5 + 1.5 a))
              + (0.5 + 1.5 a) (0.5 - f) / tau_d ] (e - a)              (2)

with excitation e [-] and activation a [-]. Evaluated by NumPy or CasADi
(see :mod:`mrsolve.muscles.backend`); time constants and b may be scalars or
per-muscle arrays broadcasting against e and a.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .backend import Value, as_value, tanh

if TYPE_CHECKING:
    from .parameters import MuscleParameters

__all__ = ["TAU_A", "TAU_D", "SMOOTHING", "activation_dynamics", "activation_derivative"]

#: Activation time constant of the paper [s].
TAU_A = 0.015
#: Deactivation time constant of the paper [s].
TAU_D = 0.060
#: Smoothness b of the activation/deactivation switch in the paper [-].
SMOOTHING = 0.1


def activation_dynamics(
    e: Value,
    a: Value,
    tau_a: Value = TAU_A,
    tau_d: Value = TAU_D,
    b: Value = SMOOTHING,
) -> Value:
    """da/dt [1/s] (eq. 2).

    Args:
        e: Excitation [-].
        a: Activation [-].
        tau_a: Activation time constant [s].
        tau_d: Deactivation time constant [s].
        b: Smoothness of the switch (eq. 1) [-]; larger is sharper.
    """
    e, a = as_value(e), as_value(a)
    f = 0.5 * tanh(b * (e - a))  # [-]
    z = 0.5 + 1.5 * a  # [-]
    return ((f + 0.5) / (tau_a * z) + z * (0.5 - f) / tau_d) * (e - a)


def activation_derivative(params: MuscleParameters, e: Value, a: Value) -> Value:
    """da/dt [1/s] (eq. 2) with the time constants and smoothness of `params`.

    Args:
        params: Muscle parameters (uses tau_a [s], tau_d [s], b [-]).
        e: Excitation [-], one per muscle (last axis for NumPy, a column
            for CasADi).
        a: Activation [-], same shape.
    """
    return activation_dynamics(e, a, params.tau_a, params.tau_d, params.b)
