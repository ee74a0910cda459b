"""Initial guesses of the paper, by name.

- ``arbitrary``: constants: 0.2 for excitations, activations and normalized
  tendon forces, 1 for normalized fiber lengths, 0 for the rest.
- ``hot``: activations from static optimization (rigid tendon) on the state
  grid; tendon forces from the static muscle forces; fiber lengths
  consistent with those tendon forces through the Hill equilibrium; u_F and
  u_v from their time derivatives; excitations equal to the activations;
  reserves from static optimization.
"""

from __future__ import annotations

import numpy as np
from mrsolve.models.exceptions import OptionError
from mrsolve.muscles import equilibrium

__all__ = ["initial_guess", "GUESSES"]

GUESSES = ("arbitrary", "hot")

#: The arbitrary guess by part name (parts not named start at 0).
ARBITRARY = {"activation": 0.2, "tendon_force": 0.2, "fiber_length": 1.0, "excitation": 0.2}


def initial_guess(t, name: str) -> np.ndarray:
    """The NLP start vector of transcribed problem `t`
    (:class:`~mrsolve.ocp.nlp.Transcribed`) for guess `name`, within the
    bounds."""
    layout, p, form = t.layout, t.problem, t.form
    ns, nc = layout.state_points, layout.control_points
    if name == "arbitrary":
        x = layout.x.fill({k: v for k, v in ARBITRARY.items() if k in layout.x}, ns)
        u = layout.u.fill({k: v for k, v in ARBITRARY.items() if k in layout.u}, nc)
    elif name == "hot":
        from .static_optimization import static_optimization

        so = static_optimization(p, t.state_times)
        a = so.activations.T  # (M, ns)
        ft = (so.tendon_forces / p.muscles.F_M0).T
        lmt = p.data.sample(t.state_times).length.T
        lm = np.asarray(equilibrium.fiber_length_from_tendon_force(p.muscles, ft.T, lmt.T)).T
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
    return np.clip(layout.join(x, u), t.lbx, t.ubx)
