"""What stops a solve, in the problem's terms: the largest constraint
violations and the bounds that are active at an iterate (usually the last
one of a failed solve).

Each constraint of the NLP is named by the layout
(:class:`~mrsolve.ocp.layout.Layout`): the moment balance of a coordinate
[N m], a muscle's Hill equilibrium [-], the dynamics (defects) of a state
[state units per s] or an initial slope, at a time [s]. Violations of
different kinds are ranked on one scale: moment imbalance per N m, the Hill
equilibrium as it is, and a state's dynamics per mesh step (how far the
state is off over one interval).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import casadi as ca
import numpy as np

__all__ = ["Violation", "ActiveBound", "Diagnosis", "diagnose"]

#: A variable within this fraction of its bounds' span from a bound is on it.
ACTIVE_FRACTION = 1e-6

_CONSTRAINTS = {
    "balance": ("moment balance", "N m"),
    "equilibrium": ("Hill equilibrium", "-"),
    "emg_band": ("activation within the EMG band", "-"),
}


@dataclass(frozen=True)
class Violation:
    """One constraint that does not hold.

    Attributes:
        constraint: What it is (``moment balance``, ``Hill equilibrium``,
            ``dynamics of activation``, ``initial slope of tendon_force``).
        member: The coordinate or muscle it belongs to.
        time: [s].
        value: The residual, in `units`.
        units: Of the residual.
        size: The residual on the common scale used for ranking [-].
    """

    constraint: str
    member: str
    time: float
    value: float
    units: str
    size: float

    def describe(self) -> str:
        where = f"{self.constraint} of {self.member} at {self.time:.3f} s"
        return f"{where}: {self.value:+.3g} {self.units}"


@dataclass(frozen=True)
class ActiveBound:
    """A variable on one of its bounds over a span of points.

    Attributes:
        variable: The part (``activation``, ``reserve``, ...).
        member: The muscle or coordinate.
        side: ``lower`` or ``upper``.
        bound: The bound's value, in `units`.
        start, end: The span [s].
        points: How many grid points of the span are on the bound.
        units: The bound's units ("": normalized, as the NLP's variable;
            a reserve's is a torque, ``N m``).
    """

    variable: str
    member: str
    side: str
    bound: float
    start: float
    end: float
    points: int
    units: str = ""

    def describe(self) -> str:
        units = f" {self.units}" if self.units else ""
        return (
            f"{self.variable} of {self.member} on its {self.side} bound {self.bound:g}{units} "
            f"from {self.start:.3f} s to {self.end:.3f} s ({self.points} points)"
        )


@dataclass(frozen=True)
class Diagnosis:
    """Violations, largest first, and active bounds, most points first, and
    one line on what would help (``advice``, None when nothing is known)."""

    violations: tuple[Violation, ...]
    active_bounds: tuple[ActiveBound, ...]
    advice: str | None = None

    def to_json(self) -> dict:
        return {
            "largest_violations": [asdict(v) for v in self.violations],
            "active_bounds": [asdict(b) for b in self.active_bounds],
            "advice": self.advice,
        }

    def lines(self, count: int = 3) -> list[str]:
        """The `count` worst violations and active bounds, one line each."""
        out = [v.describe() for v in self.violations[:count]]
        out += [b.describe() for b in self.active_bounds[:count]]
        return out


def _names(problem, kind: str) -> tuple[str, ...]:
    return tuple(problem.muscles.names) if kind == "muscle" else tuple(problem.coordinates)


def diagnose(solution, top: int = 10) -> Diagnosis:
    """The `top` largest violations and active bounds of `solution`'s iterate."""
    t = solution.transcribed
    layout, problem = t.layout, t.problem
    g = t.violation(np.asarray(ca.Function("g", [t.w], [t.g])(solution.w)).ravel())
    h = t.step
    found: list[Violation] = []

    def add(constraint, part, values, times, units, scale):
        members = _names(problem, part.kind)
        for row, member in enumerate(part.members):
            for col in np.argsort(-np.abs(values[row]))[:top]:
                v = float(values[row, col])
                if not np.isfinite(v) or v == 0.0:
                    continue
                found.append(
                    Violation(
                        constraint, members[member], float(times[col]), v, units, abs(v) * scale
                    )
                )

    path = layout.path_values(g)
    start = 0
    for part in layout.path.parts:
        what, units = _CONSTRAINTS.get(part.name, (part.name, ""))
        values = path[start : start + part.size]
        add(what, part, values, t.control_times, units, 1.0)
        start += part.size
    defects = layout.defect_values(g).T  # (nx, defect points)
    dtimes = t.state_times[t.transcription.defect_state_index()]
    start = 0
    for part in layout.x.parts:
        values = defects[start : start + part.size]
        add(f"dynamics of {part.name}", part, values, dtimes, "1/s", h)
        start += part.size
    if layout.n_initial:
        initial = layout.initial_values(g)
        start = 0
        for part in layout.x.parts:
            values = initial[start : start + part.size, None]
            add(f"initial slope of {part.name}", part, values, t.state_times[:1], "1/s", h)
            start += part.size
    found.sort(key=lambda v: -v.size)
    return Diagnosis(tuple(found[:top]), tuple(_active_bounds(solution)[:top]))


def _active_bounds(solution) -> list[ActiveBound]:
    t = solution.transcribed
    layout, problem = t.layout, t.problem
    out = []
    grids = (
        (layout.x, layout.states_slice, t.state_times),
        (layout.u, layout.controls_slice, t.control_times),
    )
    for stack, where, times in grids:
        n = times.size
        values = solution.w[where].reshape(n, stack.size).T
        lo = t.lbx[where].reshape(n, stack.size).T
        hi = t.ubx[where].reshape(n, stack.size).T
        tol = ACTIVE_FRACTION * np.maximum(hi - lo, 1e-12)
        start = 0
        for part in stack.parts:
            members = _names(problem, part.kind)
            for row in range(part.size):
                r = start + row
                free = hi[r] > lo[r]
                for side, on, bound in (
                    ("lower", free & (values[r] <= lo[r] + tol[r]), lo[r]),
                    ("upper", free & (values[r] >= hi[r] - tol[r]), hi[r]),
                ):
                    if not on.any():
                        continue
                    idx = np.flatnonzero(on)
                    # A reserve's variable is e_T = T / T_max: its bound as a torque.
                    torque = part.name == "reserve"
                    out.append(
                        ActiveBound(
                            part.name,
                            members[part.members[row]],
                            side,
                            float(bound[idx[0]]) * (problem.max_reserve if torque else 1.0),
                            float(times[idx[0]]),
                            float(times[idx[-1]]),
                            int(idx.size),
                            "N m" if torque else "",
                        )
                    )
            start += part.size
    # Reserves on a bound first (the moment balance cannot hold without
    # them), then by how long a variable sits there.
    out.sort(key=lambda b: (b.variable != "reserve", -b.points))
    return out
