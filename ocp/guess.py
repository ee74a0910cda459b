"""Initial guesses of the paper, by name.

- ``paper``: the paper's arbitrary guess as printed: constants, 0.2 for
  excitations, activations and normalized tendon forces, 1 for normalized
  fiber lengths, 0 for the rest.
- ``arbitrary`` (the default of :func:`mrsolve.ocp.solver.solve`): the same,
  but a fiber length of 1 is clipped where it would put the tendon force
  outside the tendon force bounds (0 to 5): on a short tendon it means
  forces of ~1e12 F_M0 (formulation 4 on gait2392: 38 IPOPT iterations
  instead of 407; on emg_walking's right leg 48 instead of no convergence in
  2000; formulation 2 on the simple model converges, which from the paper's
  guess it does not). For formulations 1 and 3 the two are the same.
- ``hot``: activations from static optimization (rigid tendon) on the state
  grid; tendon forces in the Hill equilibrium with those activations and
  the compliant tendon, the fiber taking all of the muscle-tendon velocity
  (:func:`~mrsolve.muscles.equilibrium.steady_tendon_force`; the static
  muscle forces themselves put gait2392's stretched rect_fem_r and tfl_r
  at the tendon force bound, where the explicit formulations' fiber
  velocities are ~1e121 and IPOPT never recovers); fiber lengths
  consistent with those tendon forces; u_F and u_v from their time
  derivatives; excitations equal to the activations; reserves from static
  optimization.
"""

from __future__ import annotations

import warnings

import numpy as np
from mrsolve.models.exceptions import OptionError
from mrsolve.muscles import equilibrium

__all__ = ["initial_guess", "initial_parameters", "GUESSES"]

GUESSES = ("arbitrary", "hot", "paper")

#: The arbitrary guess by part name (parts not named start at 0).
ARBITRARY = {"activation": 0.2, "tendon_force": 0.2, "fiber_length": 1.0, "excitation": 0.2}


def _fiber_length_within_force_bounds(t, value: float) -> np.ndarray:
    """The constant normalized fiber length `value`, clipped at each state
    point to the lengths whose tendon force lies within the tendon force
    bounds (those of formulations 1 and 3): a constant 1 leaves short
    tendons stretched to forces of ~1e12 F_M0, a start IPOPT may not
    recover from. (c, ns) for the compliant muscles c."""
    p = t.problem
    c = t.layout.x.part("fiber_length").members
    params = p.muscles.subset(c)
    lmt = p.data.sample(t.state_times).length[:, c]  # (ns, c)
    lo_force, hi_force = p.bounds.tendon_force
    shortest = equilibrium.fiber_length_from_tendon_force(params, hi_force, lmt)
    longest = equilibrium.fiber_length_from_tendon_force(params, max(lo_force, 0.0), lmt)
    return np.clip(value, np.nan_to_num(shortest, nan=0.0), np.nan_to_num(longest, nan=value)).T


def initial_guess(t, name: str) -> np.ndarray:
    """The NLP start vector of transcribed problem `t`
    (:class:`~mrsolve.ocp.nlp.Transcribed`) for guess `name`, within the
    bounds."""
    layout, p, form = t.layout, t.problem, t.form
    ns, nc = layout.state_points, layout.control_points
    if name in ("arbitrary", "paper"):
        states = {k: v for k, v in ARBITRARY.items() if k in layout.x}
        if "fiber_length" in states and name == "arbitrary":
            states["fiber_length"] = _fiber_length_within_force_bounds(t, states["fiber_length"])
        x = layout.x.fill(states, ns)
        u = layout.u.fill({k: v for k, v in ARBITRARY.items() if k in layout.u}, nc)
    elif name == "hot":
        from .static_optimization import static_optimization

        so = static_optimization(p, t.state_times)
        if not so.converged:
            warnings.warn(
                f"the hot guess comes from a static optimization that did not converge "
                f"({so.status}: {so.diagnosis.lines(1)[0]}); its iterate is used as it is",
                stacklevel=2,
            )
        a = so.activations.T  # (M, ns)
        data = p.data.sample(t.state_times)
        a_min = max(p.bounds.activation[0], 0.0)
        ft = equilibrium.steady_tendon_force(
            p.muscles, np.maximum(a.T, a_min), data.length, data.velocity, p.bounds.tendon_force
        )
        lm = np.asarray(equilibrium.fiber_length_from_tendon_force(p.muscles, ft, data.length)).T
        ft = ft.T
        ci = t.transcription.control_state_index()
        states = {"activation": a}
        controls = {"excitation": a[:, ci], "reserve": (so.reserves / p.max_reserve).T[:, ci]}
        if form.contraction_state in layout.x:  # some muscles have a compliant tendon
            c = layout.x.part(form.contraction_state).members
            s = (ft if form.contraction_state == "tendon_force" else lm)[c]
            states[form.contraction_state] = s
            if form.implicit:
                ds = np.gradient(s, t.state_times, axis=1)[:, ci]
                if form.extra_control == "u_f":
                    controls["u_f"] = ds / p.tendon_force_scale
                else:
                    controls["u_v"] = ds / (p.muscles.v_Mmax / p.muscles.l_M0)[c, None]
        x = layout.x.fill(states, ns)
        u = layout.u.fill(controls, nc)
    else:
        raise OptionError("guess", name, " or ".join(GUESSES))
    return np.clip(layout.join(x, u, initial_parameters(t)), t.lbx, t.ubx)


def initial_parameters(t) -> np.ndarray:
    """The static parameters' start: every scale factor 1 (EMG as measured,
    the model's muscle parameters), within its bounds."""
    return np.clip(
        np.ones(t.layout.n_theta), t.lbx[t.layout.theta_slice], t.ubx[t.layout.theta_slice]
    )
