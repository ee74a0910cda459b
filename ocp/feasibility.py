"""Whether a problem can be feasible at all, checked before IPOPT starts,
and what to do where it cannot.

For every muscle with a compliant tendon and every frame of the data, the
Hill equilibrium must hold for some state within the formulation's bounds:
a tendon force F~T (formulations 1 and 3: within the tendon force bounds)
or a fiber length l~M (2 and 4: within the fiber length bounds), with the
geometry of l_MT (the fiber along the tendon ``l_MT - l_T`` positive) and
the activation within its bounds:

    (a_min f_act f_v + f_pas) cos(alpha) <= F~T <= (a_max f_act f_v + f_pas) cos(alpha)

with the fiber velocity of the motion, ``v_MT cos(alpha)`` (the tendon's
own lengthening left out: where a bound is active over a span, the tendon
length is constant). This is what IPOPT meets: where it fails, the state
sits on its bound and no activation balances the fiber (seen on
rajagopal2016's semimem_r, 0.97 to 1.07 s).

It fails where a tendon must be slack (l_MT too short for a fiber at the
lower bounds: the paper's passive curve is negative below the optimal fiber
length, so a very short fiber pushes), or where a fiber is stretched so far
that its passive force exceeds the upper bound. The moment balance of each
coordinate must be within reach of its reserve plus every muscle at its
largest force (a necessary condition only); where it is not, the T_max
(``--max-reserve``) that would reach it is reported [N m], and every mode
stops (relaxing or dropping muscles does not change a reserve).

Frames where a muscle-tendon unit is no longer than its tendon's slack
length are not infeasible: the muscle transmits no force there (see
:mod:`mrsolve.ocp.formulations`); they are listed apart.

What is found is reported (muscle, bound, time span, the bound that would
hold) and then, by ``mode``: ``error`` stops; ``relax`` widens only the
offending bounds of the offending muscles (to what holds at every frame,
with a margin); ``drop`` leaves those muscles out.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from mrsolve.models.exceptions import MrsolveError, OptionError
from mrsolve.muscles import curves as mc
from mrsolve.muscles.equilibrium import (
    cos_pennation,
    fiber_length_from_tendon_length,
    slack_tendon,
)

from .formulations import Formulation
from .problem import MuscleRedundancyProblem

__all__ = [
    "MODES",
    "Finding",
    "Feasibility",
    "InfeasibleProblemError",
    "check",
    "prepare",
]

MODES = ("error", "relax", "drop")
#: Candidate states tried per muscle and frame, spaced as the cube of a
#: uniform grid (dense near the lower bound, where the feasible band of
#: tendon forces of a short muscle is narrow): a first pass with few, then
#: many for the muscles the first pass finds no state for.
SAMPLES = (100, 2000)
#: Margin added to a relaxed bound, in the bound's units [-].
MARGIN = 0.02
#: Widest a relaxed bound may go: tendon force above the curve's -c3
#: asymptote by this [-], fiber lengths within these [-].
TENDON_FLOOR_GAP = 0.01
FIBER_RANGE = (0.05, 3.0)


class InfeasibleProblemError(MrsolveError):
    """A problem that cannot be feasible (``infeasible="error"``)."""


@dataclass(frozen=True)
class Finding:
    """One bound that cannot hold.

    Attributes:
        who: The muscle (or, for ``reserve``, the coordinate).
        bound: ``tendon_force``, ``fiber_length`` or ``reserve``.
        side: ``lower`` or ``upper``.
        value: The bound as given [-]; for ``reserve`` the largest reserve
            torque, T_max times the reserve bound [N m].
        needed: The bound that would hold at every frame (None: none does);
            for ``reserve`` the smallest T_max (``--max-reserve``) that
            could [N m].
        start, end: Time span of the frames where it fails [s].
        frames: How many frames.
        why: In words.
    """

    who: str
    bound: str
    side: str
    value: float
    needed: float | None
    start: float
    end: float
    frames: int
    why: str

    def describe(self) -> str:
        span = f"from {self.start:.3f} s to {self.end:.3f} s ({self.frames} frames)"
        if self.bound == "reserve":
            return (
                f"{self.who}: reserve of at most {self.value:g} N m cannot hold {span}: "
                f"{self.why}; needs --max-reserve >= {self.needed:.3g} N m"
            )
        fix = "" if self.needed is None else f" (would hold with {self.needed:.3g})"
        return (
            f"{self.who}: {self.bound} {self.side} bound {self.value:g} cannot hold {span}: "
            f"{self.why}{fix}"
        )


@dataclass(frozen=True)
class Feasibility:
    """What the check found and what was done about it.

    Attributes:
        mode: ``error``, ``relax`` or ``drop``.
        findings: The bounds that cannot hold.
        relaxed: Per muscle, the bounds widened: {muscle: {part: (lo, hi)}}.
        dropped: The muscles left out.
        slack: Where a tendon is slack (l_MT <= l_T^s f_t^-1(0)): the muscle
            transmits no force there (not infeasible).
    """

    mode: str
    findings: tuple[Finding, ...] = ()
    relaxed: dict | None = None
    dropped: tuple[str, ...] = ()
    slack: tuple[Finding, ...] = ()

    @property
    def feasible(self) -> bool:
        return not self.findings

    def to_json(self) -> dict:
        return {
            "mode": self.mode,
            "findings": [asdict(f) for f in self.findings],
            "relaxed": {
                m: {k: list(v) for k, v in d.items()} for m, d in (self.relaxed or {}).items()
            },
            "dropped": list(self.dropped),
            "slack_tendons": [asdict(f) for f in self.slack],
        }


def _span(times: np.ndarray, bad: np.ndarray) -> tuple[float, float, int]:
    idx = np.flatnonzero(bad)
    return float(times[idx[0]]), float(times[idx[-1]]), int(idx.size)


def _force_range(p, lM, vM, cos, a_lo: float, a_hi: float):
    """(lowest, highest) fiber force along the tendon over F_M0 [-] at
    lM~ and vM~ over the activation bounds."""
    c = p.curves
    act = mc.active_force_length(lM, c) * mc.force_velocity(np.clip(vM, -1.0, 1.0), c)
    pas = mc.passive_force_length(lM, c)
    return (a_lo * act + pas) * cos, (a_hi * act + pas) * cos


def _candidates(p, lmt, vmt, form: Formulation, bounds, wide: bool, samples: int):
    """(tendon force F~T, fiber length l~M, feasible) for `samples` candidate
    states per frame (n, samples), within the formulation's bounds or (with
    `wide`) the widest bounds a relaxation may take.

    The candidates are tendon lengths from the most compressed one allowed
    to the one leaving no fiber along the tendon, spaced densely at both
    ends (near the slack end a stiff tendon's force changes fast)."""
    c = p.curves
    f_lo, f_hi = bounds.tendon_force
    if wide or form.contraction_state == "fiber_length":
        f_lo = -c.c3 + TENDON_FLOOR_GAP
    shortest = mc.tendon_force_length_inverse(f_lo, c)
    longest = np.minimum(lmt / p.l_Ts, mc.tendon_force_length_inverse(f_hi, c))
    u = 0.5 - 0.5 * np.cos(np.pi * np.linspace(0.0, 1.0, samples))
    lt = shortest + (longest[:, None] - shortest) * u[None, :]  # (n, samples)
    along = lmt[:, None] - p.l_Ts * lt
    ok = (along > 0) & (longest[:, None] > shortest)
    lm = np.where(ok, fiber_length_from_tendon_length(p, lt, lmt[:, None]), 1.0)
    if form.contraction_state == "fiber_length":
        lo, hi = FIBER_RANGE if wide else bounds.fiber_length
        ok &= (lm >= lo) & (lm <= hi)
    force = mc.tendon_force_length(lt, c)
    cos = np.where(ok, cos_pennation(p, lm), 1.0)
    vm = vmt[:, None] * cos / p.v_Mmax
    r_lo, r_hi = _force_range(p, lm, vm, cos, *bounds.activation)
    return force, lm, ok & _band(force - r_lo, r_hi - force)


def _band(r_lo: np.ndarray, r_hi: np.ndarray) -> np.ndarray:
    """Where both residuals are >= 0 at a sample or, linearly interpolated,
    somewhere between it and the next one (the band of feasible states can
    be narrower than the samples' spacing), (n, samples) bool."""
    at = (r_lo >= 0) & (r_hi >= 0)
    a0, a1, b0, b1 = r_lo[:, :-1], r_lo[:, 1:], r_hi[:, :-1], r_hi[:, 1:]

    def interval(x0, x1):
        with np.errstate(divide="ignore", invalid="ignore"):
            cross = np.where(x0 != x1, x0 / (x0 - x1), 0.0)
        lo = np.where(x0 >= 0, 0.0, np.where(x1 >= 0, cross, 2.0))
        hi = np.where(x1 >= 0, 1.0, np.where(x0 >= 0, cross, -1.0))
        return lo, hi

    alo, ahi = interval(a0, a1)
    blo, bhi = interval(b0, b1)
    between = np.maximum(alo, blo) <= np.minimum(ahi, bhi)
    at[:, :-1] |= between
    return at


def check(problem: MuscleRedundancyProblem, form: Formulation) -> list[Finding]:
    """The bounds of `problem` in formulation `form` that cannot hold at
    some frame of its data (see the module documentation)."""
    data, b = problem.data, problem.bounds
    params = problem.muscles
    times = data.times
    found: list[Finding] = []
    part = form.contraction_state
    for i in np.flatnonzero(~params.rigid_tendon):
        p = params.subset([int(i)])
        lmt, vmt = data.length[:, i], data.velocity[:, i]
        slack = slack_tendon(p, lmt)
        few, many = SAMPLES
        if (_candidates(p, lmt, vmt, form, b, False, few)[2].any(axis=1) | slack).all():
            continue
        _, _, ok = _candidates(p, lmt, vmt, form, b, False, many)
        bad = ~ok.any(axis=1) & ~slack
        if not bad.any():
            continue
        force, lm, wide_ok = _candidates(p, lmt, vmt, form, b, True, many)
        state = force if part == "tendon_force" else lm
        given = b.tendon_force if part == "tendon_force" else b.fiber_length
        start, end, frames = _span(times, bad)
        # Which side: where the nearest state that holds lies.
        below = np.where(wide_ok, state, np.inf).min(axis=1)
        above = np.where(wide_ok, state, -np.inf).max(axis=1)
        some = wide_ok.any(axis=1)
        low = bad & some & (above < given[0])
        high = bad & some & (below > given[1])
        for side, where, k in (("lower", low, 0), ("upper", high, 1)):
            if not where.any():
                continue
            if side == "lower":
                needed = float(above[where].min()) - MARGIN
            else:
                needed = float(below[where].max()) + MARGIN
            s, e, f = _span(times, where)
            why = _why(part, side, p, lmt[where])
            found.append(Finding(params.names[i], part, side, given[k], needed, s, e, f, why))
        rest = bad & ~low & ~high
        if rest.any():
            s, e, f = _span(times, rest)
            found.append(
                Finding(
                    params.names[i],
                    part,
                    "lower",
                    given[0],
                    None,
                    s,
                    e,
                    f,
                    "no state balances the fiber and the tendon even with the widest bounds",
                )
            )
    found += _reserve_findings(problem)
    return found


def _why(part: str, side: str, p, lmt: np.ndarray) -> str:
    fiber = float(np.nanmin(fiber_length_from_tendon_length(p, 1.0, lmt)))
    if side == "lower" and part == "tendon_force":
        return (
            f"the muscle is so short (fiber ~{fiber:.2f} l_M0 with a slack tendon) that its "
            "fiber force is negative at any activation (the passive curve is below zero there)"
        )
    if side == "lower":
        return "the muscle-tendon length leaves room only for a fiber shorter than the bound"
    if part == "tendon_force":
        return "the fiber is stretched so far that its passive force alone exceeds the bound"
    return "the muscle-tendon length needs a fiber longer than the bound"


def slack_spans(problem: MuscleRedundancyProblem) -> list[Finding]:
    """Where a muscle's tendon is slack (l_MT <= l_T^s f_t^-1(0)) in the data."""
    d, params = problem.data, problem.muscles
    slack = slack_tendon(params, d.length)
    out = []
    for i in np.flatnonzero(slack.any(axis=0)):
        s, e, f = _span(d.times, slack[:, i])
        out.append(
            Finding(
                params.names[i],
                "muscle-tendon length",
                "lower",
                float(params.l_Ts[i]),
                None,
                s,
                e,
                f,
                "no longer than the tendon slack length: the muscle transmits no force there",
            )
        )
    return out


def _reserve_findings(problem: MuscleRedundancyProblem) -> list[Finding]:
    d, b = problem.data, problem.bounds
    strongest = b.tendon_force[1] * problem.muscles.F_M0  # [N]
    muscles = np.einsum("nmk,m->nk", np.abs(d.moment_arm), strongest)  # [N m]
    widest = max(abs(b.reserve[0]), abs(b.reserve[1]))  # [-]
    out = []
    for k, name in enumerate(problem.coordinates):
        short = np.abs(d.torque[:, k]) - muscles[:, k]  # what the reserve must give [N m]
        bad = short > problem.max_reserve * widest
        if bad.any():
            s, e, f = _span(d.times, bad)
            out.append(
                Finding(
                    name,
                    "reserve",
                    "upper",
                    problem.max_reserve * widest,
                    _round_up(float(short[bad].max()) / widest),
                    s,
                    e,
                    f,
                    "the torque exceeds what every muscle at its largest force and the reserve "
                    "can produce",
                )
            )
    return out


def _round_up(x: float, digits: int = 3) -> float:
    """`x` > 0 rounded up to `digits` significant digits (a printed bound
    to reach must not fall short of it)."""
    scale = 10.0 ** (digits - 1 - math.floor(math.log10(x)))
    return math.ceil(x * scale) / scale


def prepare(
    problem: MuscleRedundancyProblem, form: Formulation, mode: str = "relax"
) -> tuple[MuscleRedundancyProblem, Feasibility]:
    """Check `problem` and, by `mode`, stop (InfeasibleProblemError), widen
    the offending bounds of the offending muscles, or leave them out.
    Returns the problem to solve and what was done."""
    if mode not in MODES:
        raise OptionError("infeasible", mode, " or ".join(MODES))
    found = tuple(check(problem, form))
    slack = tuple(slack_spans(problem))
    if not found:
        return problem, Feasibility(mode, slack=slack)
    reserves = [f for f in found if f.bound == "reserve"]
    muscles = [f for f in found if f.bound != "reserve"]
    names = tuple(dict.fromkeys(f.who for f in muscles))
    keep = [i for i, n in enumerate(problem.muscles.names) if n not in names]
    # What --infeasible can do: relax widens muscle bounds that some value
    # would hold, drop leaves muscles out; neither changes a reserve.
    relaxable = all(f.needed is not None for f in muscles)
    going = [m for m, ok in (("relax", relaxable), ("drop", bool(keep))) if ok]
    if mode == "error" or reserves or mode not in going:
        if reserves:
            worst = max(reserves, key=lambda f: f.needed)
        else:
            worst = ([f for f in muscles if f.needed is None] or muscles)[0]
        more = f" (and {len(found) - 1} more)" if len(found) > 1 else ""
        others = [m for m in going if m != mode]
        if reserves:
            hint = "; --infeasible relax and drop leave reserves as they are"
        else:
            hint = "; every muscle would be dropped" if mode == "drop" else ""
            hint += f"; --infeasible {' or '.join(others)} would go on" if others else ""
        raise InfeasibleProblemError(f"infeasible problem: {worst.describe()}{more}{hint}")
    if mode == "drop":
        smaller = problem.subset(keep)
        return smaller, Feasibility(mode, found, dropped=names, slack=slack)
    relaxed: dict[str, dict[str, tuple[float, float]]] = dict(problem.muscle_bounds or {})
    for f in muscles:
        lo, hi = relaxed.get(f.who, {}).get(f.bound, getattr(problem.bounds, f.bound))
        new = (min(lo, f.needed), hi) if f.side == "lower" else (lo, max(hi, f.needed))
        relaxed.setdefault(f.who, {})[f.bound] = new
    widened = problem.with_(muscle_bounds=relaxed)
    return widened, Feasibility(mode, found, relaxed=relaxed, slack=slack)
