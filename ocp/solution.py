"""The solution of a transcribed problem: trajectories on the solver's grids,
the quantities users want at the mesh points of the reported window, the
OpenSim-format result files and the summary."""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mrsolve.kinematics.storage import Table, write_sto
from mrsolve.muscles import equilibrium

__all__ = ["SUCCESS", "Solution"]

#: IPOPT statuses that count as converged, best first.
SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass(frozen=True, eq=False)
class Solution:
    """An IPOPT result.

    Attributes:
        transcribed: The NLP it solves (problem, formulation, grids).
        w: Optimal NLP vector.
        lam_g: Constraint multipliers.
        lam_x: Bound multipliers.
        objective: Optimal cost [s] (eq. 8).
        status: IPOPT's return status (of a block that failed, if any,
            when the problem was solved in blocks).
        iterations: IPOPT iterations (the most of any block).
        build_seconds: Building the NLP and the solver [s].
        solve_seconds: IPOPT's wall time [s].
        guess: Name of the initial guess (``arbitrary``, ``hot``, ``warm
            start`` for a given NLP vector), for the summary.
        blocks: When the independent blocks were solved one after the
            other (:mod:`mrsolve.ocp.blocks`): per block, its muscles,
            coordinates, IPOPT status, iterations, objective and time.
    """

    transcribed: object
    w: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    objective: float
    status: str
    iterations: int
    build_seconds: float
    solve_seconds: float
    guess: str | None = None
    blocks: tuple = ()

    @staticmethod
    def from_nlp(t, res, stats, build: float, seconds: float, guess: str | None = None) -> Solution:
        return Solution(
            t,
            np.asarray(res["x"]).ravel(),
            np.asarray(res["lam_g"]).ravel(),
            np.asarray(res["lam_x"]).ravel(),
            float(res["f"]),
            str(stats.get("return_status", "")),
            int(stats.get("iter_count", -1)),
            build,
            seconds,
            guess,
        )

    @property
    def converged(self) -> bool:
        return self.status in SUCCESS

    @property
    def problem(self):
        return self.transcribed.problem

    # ---- trajectories on the solver grids --------------------------------------
    def states(self) -> np.ndarray:
        """(2M, n_states): activations then the contraction state."""
        return self.transcribed.split(self.w)[0]

    def controls(self) -> np.ndarray:
        """(n_u, n_controls): excitations, (u_F or u_v), reserve inputs."""
        return self.transcribed.split(self.w)[1]

    # ---- at the mesh points of the reported window -------------------------------
    def _mesh(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Times [s], state indices and control indices of the reported mesh
        points. A mesh point without a control of its own (the initial one in
        Radau collocation) is left out: neither its controls nor the moment
        balance (eq. 11) are defined there, only its states. With the
        solved window extending the reported one (the default), it lies
        outside the reported window anyway."""
        t = self.transcribed
        p = self.problem
        si = t.transcription.mesh_state_index()
        csi = t.transcription.control_state_index()
        times = t.state_times[si]
        keep = (times >= p.t0 - 1e-9) & (times <= p.t1 + 1e-9) & np.isin(si, csi)
        si = si[keep]
        return times[keep], si, np.searchsorted(csi, si)

    @property
    def times(self) -> np.ndarray:
        return self._mesh()[0]

    def _data(self):
        return self.problem.data.sample(self.times)

    @property
    def activations(self) -> np.ndarray:
        """(n, M) activations [-]."""
        _, si, _ = self._mesh()
        return self.states()[: self.problem.n_muscles, si].T

    @property
    def excitations(self) -> np.ndarray:
        """(n, M) excitations [-]."""
        _, _, ci = self._mesh()
        return self.controls()[: self.problem.n_muscles, ci].T

    @property
    def reserves(self) -> np.ndarray:
        """(n, K) reserve torques e_T T_max [N m]."""
        _, _, ci = self._mesh()
        k = self.problem.n_coordinates
        return self.controls()[-k:, ci].T * self.problem.max_reserve

    @property
    def normalized_tendon_forces(self) -> np.ndarray:
        """(n, M) F_T / F_M^0 [-]."""
        _, si, _ = self._mesh()
        m = self.problem.n_muscles
        s = self.states()[m:, si].T
        if self.transcribed.form.contraction_state == "tendon_force":
            return s
        return np.asarray(
            equilibrium.tendon_force_from_fiber_length(self.problem.muscles, s, self._data().length)
        )

    @property
    def tendon_forces(self) -> np.ndarray:
        """(n, M) tendon forces [N]."""
        return self.normalized_tendon_forces * self.problem.muscles.F_M0

    @property
    def fiber_lengths(self) -> np.ndarray:
        """(n, M) fiber lengths [m]."""
        _, si, _ = self._mesh()
        m = self.problem.n_muscles
        s = self.states()[m:, si].T
        params = self.problem.muscles
        if self.transcribed.form.contraction_state == "fiber_length":
            return s * params.l_M0
        lm = equilibrium.fiber_length_from_tendon_force(params, s, self._data().length)
        return np.asarray(lm) * params.l_M0

    # ---- files -------------------------------------------------------------------
    def summary(self) -> dict:
        t = self.transcribed
        p = self.problem
        tr = t.transcription
        return {
            "formulation": t.form.number,
            "transcription": tr.name,
            "degree": getattr(tr, "degree", None),
            "intervals": tr.intervals,
            "guess": self.guess,
            "converged": self.converged,
            "ipopt_status": self.status,
            "iterations": self.iterations,
            "objective": self.objective,
            "build_seconds": round(self.build_seconds, 4),
            "solve_seconds": round(self.solve_seconds, 4),
            "blocks": [
                {k: b[k] for k in ("coordinates", "ipopt_status", "iterations", "solve_seconds")}
                | {"muscles": len(b["muscles"])}
                for b in self.blocks
            ],
            "max_abs_reserve": float(np.abs(self.reserves).max()) if self.times.size else 0.0,
            "t0": p.t0,
            "t1": p.t1,
            "solved_t0": p.solve_t0,
            "solved_t1": p.solve_t1,
            "activation_bounds": list(p.bounds.activation),
            # Constants the command line does not set, for rebuilding the
            # problem from this file (``mrsolve verify``).
            "constants": {
                "weight": p.weight,
                "max_reserve": p.max_reserve,
                "tendon_force_scale": p.tendon_force_scale,
                "tau_a": p.muscles.tau_a.tolist(),
                "tau_d": p.muscles.tau_d.tolist(),
                "kT": p.muscles.curves.kT,
            },
            "muscles": list(p.muscles.names),
            "coordinates": list(p.coordinates),
            "source": p.source,
        }

    def tables(self) -> dict[str, Table]:
        """The result files, by name (OpenSim .sto tables)."""
        t = self.times
        mus = tuple(self.problem.muscles.names)
        rlab = tuple(f"{c}_reserve" for c in self.problem.coordinates)
        return {
            "excitations.sto": Table(t, mus, self.excitations, name="excitations"),
            "activations.sto": Table(t, mus, self.activations, name="activations"),
            "tendon_forces.sto": Table(t, mus, self.tendon_forces, name="tendon_forces"),
            "normalized_tendon_forces.sto": Table(
                t, mus, self.normalized_tendon_forces, name="normalized_tendon_forces"
            ),
            "fiber_lengths.sto": Table(t, mus, self.fiber_lengths, name="fiber_lengths"),
            "reserves.sto": Table(t, rlab, self.reserves, name="reserves"),
        }

    def write(self, out_dir: str | Path, extra: dict | None = None) -> list[Path]:
        """Write the result files and ``summary.json`` (all computed first)."""
        tables = self.tables()
        summary = {**self.summary(), **(extra or {})}
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        paths = [write_sto(out / name, tab) for name, tab in tables.items()]
        fd, tmp = tempfile.mkstemp(dir=out, prefix=".summary.", suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            json.dump(summary, f, indent=1)
        os.replace(tmp, out / "summary.json")
        return [*paths, out / "summary.json"]
