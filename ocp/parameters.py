"""Muscle parameters estimated with the muscle redundancy problem.

A :class:`ParameterGroup` is one decision variable: a scale factor of one
parameter (optimal fiber length ``l_M0``, tendon slack length ``l_Ts`` or
tendon stiffness ``kT``) shared by the muscles listed (one muscle: its own
factor), within bounds. The factors sit in the NLP's static parameters
(:class:`~mrsolve.ocp.layout.Layout` theta, part ``factor``), and the
muscle model sees the scaled parameters as expressions of them
(:meth:`mrsolve.muscles.MuscleParameters.scaled`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mrsolve.models.exceptions import OptionError
from mrsolve.models.osim import parse_xml
from mrsolve.models.osim_writer import document_text, set_muscle_properties
from mrsolve.muscles import MuscleParameters
from mrsolve.muscles.curves import tendon_force_length_inverse
from mrsolve.muscles.parameters import SCALED

__all__ = [
    "PARAMETERS",
    "ParameterGroup",
    "parse_group",
    "check_groups",
    "factor_columns",
    "scaled_parameters",
    "parameter_table",
    "estimated_model_text",
]

#: Estimable parameters, with what they are called on the command line.
PARAMETERS = {
    "l_M0": "optimal fiber length",
    "l_Ts": "tendon slack length",
    "kT": "tendon stiffness",
}
_ALIASES = {"lm0": "l_M0", "l_m0": "l_M0", "lts": "l_Ts", "l_ts": "l_Ts", "kt": "kT"}


@dataclass(frozen=True)
class ParameterGroup:
    """One estimated scale factor.

    Attributes:
        parameter: ``l_M0``, ``l_Ts`` or ``kT``.
        muscles: The muscles that share the factor.
        bounds: (min, max) of the factor [-]; min = max fixes it (e.g. to
            solve with parameters estimated before).
    """

    parameter: str
    muscles: tuple[str, ...]
    bounds: tuple[float, float] = (0.5, 1.5)

    def __post_init__(self) -> None:
        name = _ALIASES.get(str(self.parameter).lower(), self.parameter)
        if name not in PARAMETERS:
            raise OptionError("estimate", self.parameter, " or ".join(PARAMETERS))
        object.__setattr__(self, "parameter", name)
        muscles = (self.muscles,) if isinstance(self.muscles, str) else tuple(self.muscles)
        if not muscles:
            raise OptionError("estimate", name, "at least one muscle")
        object.__setattr__(self, "muscles", muscles)
        try:
            lo, hi = (float(v) for v in self.bounds)
        except (TypeError, ValueError):
            raise OptionError("estimate bounds", self.bounds, "(min, max)") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
            raise OptionError(
                f"estimate {name} bounds", self.bounds, "factors 0 < min <= max (min = max: fixed)"
            )
        object.__setattr__(self, "bounds", (lo, hi))

    @property
    def label(self) -> str:
        return f"{self.parameter}:{','.join(self.muscles)}"

    def to_dict(self) -> dict:
        return {
            "parameter": self.parameter,
            "muscles": list(self.muscles),
            "bounds": list(self.bounds),
        }

    @staticmethod
    def from_dict(d: dict) -> ParameterGroup:
        return ParameterGroup(
            d["parameter"], tuple(d["muscles"]), tuple(d.get("bounds", (0.5, 1.5)))
        )


_GROUP = re.compile(r"^\s*([A-Za-z_0-9]+)\s*:\s*([^=]+?)\s*(?:=\s*([^,]+)\s*,\s*(.+?)\s*)?$")


def parse_group(text: str) -> ParameterGroup:
    """A group from ``PARAMETER:MUSCLE[,MUSCLE...][=MIN,MAX]``, e.g.
    ``kT:med_gas_l,lat_gas_l,soleus_l=0.2,1.2`` (one factor shared)."""
    m = _GROUP.match(text)
    if not m:
        raise OptionError("estimate", text, "PARAMETER:MUSCLE[,MUSCLE...][=MIN,MAX]")
    parameter, muscles, lo, hi = m.groups()
    names = tuple(x.strip() for x in muscles.split(",") if x.strip())
    bounds = (0.5, 1.5) if lo is None else (lo, hi)
    try:
        bounds = tuple(float(v) for v in bounds)
    except ValueError:
        raise OptionError("estimate", text, "numbers MIN,MAX after '='") from None
    return ParameterGroup(parameter, names, bounds)


def check_groups(groups: tuple[ParameterGroup, ...], muscles: tuple[str, ...]) -> None:
    """Every group's muscles are the problem's, and no muscle's parameter
    is in two groups (OptionError)."""
    seen = {}
    for g in groups:
        for name in g.muscles:
            if name not in muscles:
                raise OptionError(
                    f"estimate {g.parameter}",
                    name,
                    f"a muscle of the problem ({', '.join(muscles)})",
                )
            key = (g.parameter, name)
            if key in seen:
                raise OptionError("estimate", g.label, f"{name}'s {g.parameter} in one group only")
            seen[key] = g


def factor_columns(groups, muscles: tuple[str, ...], factors) -> dict:
    """{parameter: per-muscle factor} from the groups' `factors` (one per
    group, NumPy or CasADi); muscles in no group get 1. Only the parameters
    some group scales appear."""
    out = {}
    for parameter in SCALED:
        mine = [(k, g) for k, g in enumerate(groups) if g.parameter == parameter]
        if not mine:
            continue
        if isinstance(factors, np.ndarray):
            column = np.ones(len(muscles))
            for k, g in mine:
                for name in g.muscles:
                    column[muscles.index(name)] = factors[k]
        else:
            import casadi as ca

            column = (
                ca.SX.ones(len(muscles), 1)
                if isinstance(factors, ca.SX)
                else ca.MX.ones(len(muscles), 1)
            )
            for k, g in mine:
                for name in g.muscles:
                    column[muscles.index(name)] = factors[k]
        out[parameter] = column
    return out


def scaled_parameters(params: MuscleParameters, groups, factors) -> MuscleParameters:
    """`params` with the groups' factors applied (NumPy factors: numbers;
    CasADi: expressions)."""
    if not groups:
        return params
    return params.scaled(**factor_columns(groups, tuple(params.names), factors))


def parameter_table(problem, factors: np.ndarray) -> list[dict]:
    """Rows (muscle, parameter, generic, estimated, factor) of the groups of
    `problem` with their `factors`."""
    generic = problem.muscles
    estimated = scaled_parameters(generic, problem.estimate, np.asarray(factors, dtype=float))
    rows = []
    for group, factor in zip(problem.estimate, factors, strict=True):
        for name in group.muscles:
            i = generic.index(name)
            if group.parameter == "kT":
                before, after = _kT(generic, i), _kT(estimated, i)
            else:
                before = float(getattr(generic, group.parameter)[i])
                after = float(getattr(estimated, group.parameter)[i])
            rows.append(
                {
                    "muscle": name,
                    "parameter": group.parameter,
                    "generic": before,
                    "estimated": after,
                    "factor": float(factor),
                }
            )
    return rows


def _kT(params, i: int) -> float:
    k = params.curves.kT
    return float(k[i] if np.ndim(k) else k)


def estimated_model_text(source: str | Path, sol) -> str:
    """The `.osim` document `source` with the estimated parameters of
    `sol`'s problem: optimal fiber and tendon slack lengths, and the tendon
    strain at one normalized force of the estimated tendon curves (OpenSim's
    tendon curves differ from the paper's; the strain is what both keep)."""
    p = sol.problem
    estimated = sol.muscles
    values: dict[str, dict[str, float]] = {}
    for g in p.estimate:
        for name in g.muscles:
            i = p.muscles.index(name)
            props = values.setdefault(name, {})
            if g.parameter == "l_M0":
                props["optimal_fiber_length"] = float(estimated.l_M0[i])
            elif g.parameter == "l_Ts":
                props["tendon_slack_length"] = float(estimated.l_Ts[i])
            else:
                one = estimated.subset([i])
                props["tendon_strain"] = float(tendon_force_length_inverse(1.0, one.curves)[0] - 1)
    root = parse_xml(Path(source), comments=True)
    return document_text(set_muscle_properties(root, values, str(source)))
