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
from mrsolve.muscles import equilibrium

__all__ = ["initial_guess", "GUESSES"]

GUESSES = ("arbitrary", "hot")


def _clip_rows(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.clip(x, lo[:, None], hi[:, None])


def initial_guess(t, name: str) -> np.ndarray:
    """The NLP start vector of transcribed problem `t` for guess `name`."""
    p, form = t.problem, t.form
    m = p.n_muscles
    nx, ns = t.x_shape
    nu, nc = t.u_shape
    tendon = form.contraction_state == "tendon_force"
    if name == "arbitrary":
        x = np.vstack([np.full((m, ns), 0.2), np.full((m, ns), 0.2 if tendon else 1.0)])
        u = np.zeros((nu, nc))
        u[:m] = 0.2
    elif name == "hot":
        from .static_optimization import static_optimization

        so = static_optimization(p, t.state_times)
        a = so.activations.T  # (M, ns)
        ft = (so.tendon_forces / p.muscles.F_M0).T
        lmt = p.data.sample(t.state_times).length.T
        lm = np.asarray(equilibrium.fiber_length_from_tendon_force(p.muscles, ft.T, lmt.T)).T
        s = ft if tendon else lm
        x = np.vstack([a, s])
        ci = t.transcription.control_state_index()
        u_rows = [a[:, ci]]
        if form.implicit:
            ds = np.gradient(s, t.state_times, axis=1)[:, ci]
            if tendon:
                u_rows.append(ds / p.tendon_force_scale)
            else:
                scale = p.muscles.v_Mmax / p.muscles.l_M0
                u_rows.append(ds / scale[:, None])
        u_rows.append((so.reserves / p.max_reserve).T[:, ci])
        u = np.vstack(u_rows)
    else:
        raise ValueError(f"unknown initial guess {name!r}; choose one of {', '.join(GUESSES)}")
    lbx, ubx = t.lbx, t.ubx
    x = _clip_rows(x, lbx[:nx], ubx[:nx])
    u = _clip_rows(u, lbx[nx * ns : nx * ns + nu], ubx[nx * ns : nx * ns + nu])
    return t.join(x, u)
