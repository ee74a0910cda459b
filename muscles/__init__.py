"""mrsolve.muscles: the Hill-type muscle model of De Groote et al. (2016).

Pure functions written once and evaluated by NumPy (floats, ndarrays) or
CasADi (SX, MX, DM) alike:

- :mod:`~mrsolve.muscles.curves`: the dimensionless characteristics
  (tendon, active and passive force-length, force-velocity) and their
  constants, :data:`PAPER` and :data:`OPENSIM`.
- :mod:`~mrsolve.muscles.activation`: activation dynamics (eqs. 1-2).
- :mod:`~mrsolve.muscles.parameters`: per-muscle parameters from a model.
- :mod:`~mrsolve.muscles.equilibrium`: the muscle-tendon equilibrium, the
  contraction dynamics of formulations 1-4 and the rigid-tendon forces of
  static optimization.
- :mod:`~mrsolve.muscles.backend`: the NumPy/CasADi dispatch.
"""

from . import activation, backend, curves, equilibrium, parameters
from .activation import SMOOTHING, TAU_A, TAU_D, activation_derivative, activation_dynamics
from .curves import (
    CURVE_SETS,
    OPENSIM,
    PAPER,
    CurveSet,
    active_force_length,
    curve_set,
    force_velocity,
    force_velocity_inverse,
    passive_force_length,
    tendon_force_length,
    tendon_force_length_derivative,
    tendon_force_length_inverse,
    tendon_stiffness_from_strain,
)
from .equilibrium import (
    TENDON_FORCE_SCALE,
    cos_pennation,
    f1,
    f2,
    f3,
    f4,
    fiber_length_from_tendon_force,
    fiber_length_from_tendon_length,
    rigid_tendon_forces,
    rigid_tendon_kinematics,
    steady_tendon_force,
    tendon_force_from_fiber_length,
    tendon_length_from_fiber_length,
)
from .parameters import MuscleParameters

__all__ = [
    # modules
    "activation",
    "backend",
    "curves",
    "equilibrium",
    "parameters",
    # curves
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
    # activation
    "TAU_A",
    "TAU_D",
    "SMOOTHING",
    "activation_dynamics",
    "activation_derivative",
    # parameters
    "MuscleParameters",
    # equilibrium
    "TENDON_FORCE_SCALE",
    "steady_tendon_force",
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
]
