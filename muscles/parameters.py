"""Per-muscle Hill-model parameters, read once from a :class:`Model`.

:class:`MuscleParameters` holds one read-only float array per parameter,
with one entry per muscle, plus the :class:`CurveSet` of the characteristics.
Every function of :mod:`mrsolve.muscles.equilibrium` takes it as its first
argument; the arrays broadcast against the last axis of NumPy inputs and
against the rows of CasADi column vectors.

Estimated parameters are CasADi expressions of decision variables
(:meth:`MuscleParameters.scaled` with symbolic factors): the arrays then
hold CasADi column vectors, and the muscle functions build the expressions
of the optimal control problem from them.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np
from mrsolve.models.exceptions import OptionError

from .activation import SMOOTHING, TAU_A, TAU_D
from .backend import exp, is_casadi
from .curves import PAPER, CurveSet, curve_set

if TYPE_CHECKING:
    from mrsolve.models.model import Model

__all__ = ["MuscleParameters"]

_ARRAYS = ("F_M0", "l_M0", "l_Ts", "alpha0", "v_Mmax", "tau_a", "tau_d", "b", "fiber_damping")
#: The constants of the tendon curve that :meth:`MuscleParameters.scaled`
#: makes per muscle (tendon stiffness and the offset that keeps f_t(1)).
_PER_MUSCLE_CURVE_FIELDS = ("kT", "c3")
#: The parameters :meth:`MuscleParameters.scaled` scales.
SCALED = ("l_M0", "l_Ts", "kT")
_CURVE_FIELDS = frozenset(f.name for f in dataclasses.fields(CurveSet)) - {"name"}


@dataclass(frozen=True, eq=False)
class MuscleParameters:
    """Parameters of n Hill-type muscle-tendon units (SI units).

    Scalars given to the constructor (or to :meth:`with_`) are broadcast to
    one value per muscle.

    Attributes:
        names: Muscle names, (n,).
        F_M0: Maximal isometric force F_M^0 [N], (n,).
        l_M0: Optimal fiber length l_M^0 [m], (n,).
        l_Ts: Tendon slack length l_T^s [m], (n,).
        alpha0: Pennation angle at optimal fiber length alpha_0 [rad], (n,).
        v_Mmax: Maximal fiber velocity v_M^max [m/s], (n,) (OpenSim's
            ``max_contraction_velocity`` is in optimal fiber lengths per
            second: v_Mmax = max_contraction_velocity * l_M0).
        tau_a: Activation time constant [s], (n,).
        tau_d: Deactivation time constant [s], (n,).
        b: Smoothness of the activation/deactivation switch [-], (n,).
        curves: Constants of the dimensionless characteristics.
        fiber_damping: Damping of the fiber's parallel element, as in
            OpenSim's DeGrooteFregly2016Muscle: it adds ``fiber_damping *
            vM~`` to the normalized fiber force (eq. 4) [-], (n,). The paper
            has none (0, the default); only the implicit formulations (3, 4)
            and the rigid-tendon forces support it.
        rigid_tendon: Whether each muscle's tendon is rigid (OpenSim's
            ``ignore_tendon_compliance``): no contraction dynamics, the fiber
            length follows from l_MT, (n,) bool.
    """

    names: tuple[str, ...]
    F_M0: np.ndarray
    l_M0: np.ndarray
    l_Ts: np.ndarray
    alpha0: np.ndarray
    v_Mmax: np.ndarray
    tau_a: np.ndarray = field(default=TAU_A)
    tau_d: np.ndarray = field(default=TAU_D)
    b: np.ndarray = field(default=SMOOTHING)
    curves: CurveSet = PAPER
    fiber_damping: np.ndarray = field(default=0.0)
    rigid_tendon: np.ndarray = field(default=False)

    def __post_init__(self) -> None:
        names = (self.names,) if isinstance(self.names, str) else tuple(self.names)
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "curves", curve_set(self.curves))
        n = len(names)
        for key in _ARRAYS:
            value = getattr(self, key)
            if is_casadi(value):
                if value.shape != (n, 1):
                    raise ValueError(f"{key} has shape {value.shape}, expected ({n}, 1)")
                continue
            value = np.array(value, dtype=float)
            try:
                value = np.broadcast_to(value, (n,)).copy()
            except ValueError:
                raise ValueError(
                    f"{key} has shape {value.shape}, expected a scalar or ({n},) "
                    f"for muscles {', '.join(names)}"
                ) from None
            value.setflags(write=False)
            object.__setattr__(self, key, value)
        rigid = np.broadcast_to(np.array(self.rigid_tendon, dtype=bool), (n,)).copy()
        rigid.setflags(write=False)
        object.__setattr__(self, "rigid_tendon", rigid)
        for key in ("F_M0", "l_M0", "l_Ts", "v_Mmax", "tau_a", "tau_d", "b"):
            self._check(key, lambda v: v > 0, "> 0")
        self._check("alpha0", lambda v: (v >= 0) & (v < math.pi / 2), "in [0, pi/2)")
        self._check("fiber_damping", lambda v: v >= 0, ">= 0")

    def _check(self, key: str, ok: Callable[[np.ndarray], np.ndarray], requirement: str) -> None:
        if is_casadi(getattr(self, key)):
            return  # an expression of decision variables, bounded by the NLP
        bad = ~ok(getattr(self, key))
        if bad.any():
            i = int(np.argmax(bad))
            raise OptionError(
                f"muscle {self.names[i]!r}: {key}", float(getattr(self, key)[i]), requirement
            )

    @classmethod
    def from_model(
        cls,
        model: Model,
        names: Sequence[str] | None = None,
        curves: str | CurveSet = "paper",
        tau_a: float | Sequence[float] | None = None,
        tau_d: float | Sequence[float] | None = None,
        kT: float | None = None,
        *,
        time_constants: Literal["paper", "model"] = "paper",
        b: float | Sequence[float] = SMOOTHING,
        max_contraction_velocity: float | None = None,
        fiber_damping: float | Sequence[float] = 0.0,
        rigid_tendons: Literal["model", "all", "none"] = "model",
    ) -> MuscleParameters:
        """Parameters of the muscles of `model`.

        Args:
            model: The model.
            names: Muscles to take, in this order; None takes all, in file order.
            curves: ``paper`` or ``opensim`` (or a :class:`CurveSet`).
            tau_a: Activation time constant [s]; overrides `time_constants`.
            tau_d: Deactivation time constant [s]; overrides `time_constants`.
            kT: Tendon stiffness parameter [-] replacing that of `curves`
                (e.g. 1000 for the paper's nearly rigid verification).
            time_constants: ``paper`` for 0.015 s / 0.060 s, ``model`` for
                each muscle's activation/deactivation_time_constant (the
                paper's value where the file has none).
            b: Activation switch smoothness [-].
            max_contraction_velocity: Maximal fiber velocity in optimal fiber
                lengths per second [1/s] replacing the file's (the paper: 10).
            fiber_damping: Fiber damping [-] (OpenSim's DGF property; 0 in
                the paper).
            rigid_tendons: ``model`` (the muscles whose file says
                ``ignore_tendon_compliance``), ``all`` or ``none``.

        Returns:
            Parameters with v_Mmax = max_contraction_velocity * l_M0 [m/s]
            (OpenSim files give it in optimal fiber lengths per second).
        """
        if time_constants not in ("paper", "model"):
            raise ValueError(f"time_constants must be 'paper' or 'model', got {time_constants!r}")
        if rigid_tendons not in ("model", "all", "none"):
            raise OptionError("rigid_tendons", rigid_tendons, "model, all or none")
        muscles = model.muscles if names is None else tuple(model.muscle(n) for n in names)
        from_file = time_constants == "model"

        def constant(given, attribute: str, default: float):
            if given is not None:
                return given
            if not from_file:
                return default
            return [
                default if getattr(m, attribute) is None else getattr(m, attribute) for m in muscles
            ]

        chosen = curve_set(curves)
        if kT is not None:
            chosen = chosen.with_(kT=float(kT))
        l_M0 = np.array([m.optimal_fiber_length for m in muscles], dtype=float)
        vmax = (
            np.array([m.max_contraction_velocity for m in muscles], dtype=float)
            if max_contraction_velocity is None
            else max_contraction_velocity
        )
        return cls(
            names=tuple(m.name for m in muscles),
            F_M0=[m.max_isometric_force for m in muscles],
            l_M0=l_M0,
            l_Ts=[m.tendon_slack_length for m in muscles],
            alpha0=[m.pennation_angle_at_optimal for m in muscles],
            v_Mmax=vmax * l_M0,
            tau_a=constant(tau_a, "activation_time_constant", TAU_A),
            tau_d=constant(tau_d, "deactivation_time_constant", TAU_D),
            b=b,
            curves=chosen,
            fiber_damping=fiber_damping,
            rigid_tendon=(
                [m.ignore_tendon_compliance for m in muscles]
                if rigid_tendons == "model"
                else rigid_tendons == "all"
            ),
        )

    def with_(self, **changes) -> MuscleParameters:
        """A copy with some parameters replaced. Keys are the attributes of
        this class or of :class:`CurveSet` (which replace constants of
        `curves`); scalars are broadcast, e.g.
        ``params.with_(tau_a=0.005, tau_d=0.005, kT=1000)``."""
        curve_changes = {k: changes.pop(k) for k in list(changes) if k in _CURVE_FIELDS}
        if curve_changes:
            base = curve_set(changes.get("curves", self.curves))
            changes["curves"] = base.with_(**curve_changes)
        return dataclasses.replace(self, **changes)

    def subset(self, muscles: Sequence[str | int]) -> MuscleParameters:
        """The parameters of some muscles, by name or index, in that order."""
        index = [self.index(m) if isinstance(m, str) else int(m) for m in muscles]
        arrays = {key: getattr(self, key)[index] for key in (*_ARRAYS, "rigid_tendon")}
        per_muscle = {
            key: getattr(self.curves, key)[index]
            for key in _PER_MUSCLE_CURVE_FIELDS
            if is_casadi(getattr(self.curves, key)) or np.ndim(getattr(self.curves, key))
        }
        if per_muscle:
            arrays["curves"] = self.curves.with_(**per_muscle)
        return dataclasses.replace(self, names=tuple(self.names[i] for i in index), **arrays)

    def scaled(self, l_M0=None, l_Ts=None, kT=None) -> MuscleParameters:
        """The parameters with the optimal fiber lengths, tendon slack
        lengths and tendon stiffnesses multiplied by per-muscle factors [-]
        ((n,) NumPy arrays, or (n, 1) CasADi columns for estimated ones;
        None: 1).

        v_Mmax scales with l_M0 (it is a number of optimal fiber lengths per
        second). A tendon stiffness k_T' = f k_T keeps the normalized tendon
        force at lT~ = 1: the curve's offset becomes c3' = c3 + c1 (e^{k_T'
        (1 - c2)} - e^{k_T (1 - c2)}) (as the MuscleRedundancySolver's
        shift; 0 with c2 = 1, OpenSim's curve). Per-muscle kT and c3 live in
        the curve set."""
        changes = {}
        if l_M0 is not None:
            changes["l_M0"] = self.l_M0 * _column(l_M0, self.l_M0)
            changes["v_Mmax"] = self.v_Mmax * _column(l_M0, self.v_Mmax)
        if l_Ts is not None:
            changes["l_Ts"] = self.l_Ts * _column(l_Ts, self.l_Ts)
        if kT is not None:
            c = self.curves
            k0 = c.kT if is_casadi(c.kT) else c.kT * np.ones(self.n_muscles)
            k = _column(kT, k0) * k0
            c3 = c.c3 + c.c1 * (exp(k * (1.0 - c.c2)) - exp(k0 * (1.0 - c.c2)))
            changes["curves"] = c.with_(kT=k, c3=c3)
        return dataclasses.replace(self, **changes) if changes else self

    def index(self, name: str) -> int:
        """Position of muscle `name`."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no muscle {name!r}; muscles: {', '.join(self.names)}") from None

    def __len__(self) -> int:
        return len(self.names)

    @property
    def n_muscles(self) -> int:
        return len(self.names)

    @property
    def fiber_width(self) -> np.ndarray:
        """Constant fiber 'height' l_M^0 sin(alpha_0) [m] of eq. 6, (n,)
        (read-only, as the parameters it is made of)."""
        width = self.l_M0 * np.sin(self.alpha0)
        if isinstance(width, np.ndarray):
            width.setflags(write=False)
        return width

    # OpenSim property names (in the same units), for readers who think in
    # them; max_contraction_velocity has other units (see v_Mmax).
    @property
    def max_isometric_force(self) -> np.ndarray:
        """F_M0 [N]."""
        return self.F_M0

    @property
    def optimal_fiber_length(self) -> np.ndarray:
        """l_M0 [m]."""
        return self.l_M0

    @property
    def tendon_slack_length(self) -> np.ndarray:
        """l_Ts [m]."""
        return self.l_Ts

    @property
    def pennation_angle_at_optimal(self) -> np.ndarray:
        """alpha0 [rad]."""
        return self.alpha0


def _column(factor, like):
    """`factor` shaped to multiply `like`: a CasADi column as it is; NumPy
    values as a (n,) array, or as a CasADi column when `like` is one."""
    if is_casadi(factor):
        return factor
    factor = np.asarray(factor, dtype=float)
    if is_casadi(like):
        return sys.modules["casadi"].DM(factor)
    return factor
