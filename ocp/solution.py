"""The solution of a transcribed problem: trajectories on the solver's grids
and the quantities users want at the mesh points of the reported window.
(Its files are :mod:`mrsolve.ocp.output`'s.)"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
from mrsolve.muscles import equilibrium

__all__ = ["SUCCESS", "BlockResult", "Solution", "advice"]

#: IPOPT statuses that count as converged, best first.
SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
#: IPOPT statuses of a problem it found infeasible, or could not make feasible.
INFEASIBLE = ("Infeasible_Problem_Detected", "Restoration_Failed")


def advice(
    status: str,
    formulation: int,
    guess: str | None,
    iterations: int,
    reserves_on_bounds: tuple[str, ...] = (),
    max_reserve: float = 0.0,
) -> str | None:
    """One line on what would help a solve that ended with IPOPT's `status`
    (None: nothing to suggest).

    Args:
        formulation: 1 to 4.
        guess: The initial guess's name.
        iterations: IPOPT's iterations (with Maximum_Iterations_Exceeded:
            its limit).
        reserves_on_bounds: Coordinates whose reserve sits on a bound.
        max_reserve: T_max [N m].
    """
    if status in INFEASIBLE and formulation in (1, 2) and guess in ("arbitrary", "paper"):
        return (
            "formulations 1 and 2 often fail from the arbitrary guess (the paper's finding): "
            "try --formulation 3 or 4, or --guess hot"
        )
    if status == "Maximum_Iterations_Exceeded":
        return f"raise --max-iterations (it was {iterations})"
    if status == "Infeasible_Problem_Detected" and reserves_on_bounds:
        which = ", ".join(reserves_on_bounds)
        if len(reserves_on_bounds) > 1:
            where = f"the reserves of {which} sit on their bounds"
        else:
            where = f"the reserve of {which} sits on its bound"
        return f"raise --max-reserve (it was {max_reserve:g} N m; {where})"
    return None


@dataclass(frozen=True)
class BlockResult:
    """The IPOPT run of one independent block (:mod:`mrsolve.ocp.blocks`).

    Attributes:
        muscles, coordinates: The block's.
        status: IPOPT's return status.
        iterations: IPOPT iterations.
        objective: The block's optimal cost [s].
        solve_seconds: IPOPT's wall time [s].
    """

    muscles: tuple[str, ...]
    coordinates: tuple[str, ...]
    status: str
    iterations: int
    objective: float
    solve_seconds: float


@dataclass(frozen=True, eq=False)
class Solution:
    """An IPOPT result.

    Attributes:
        transcribed: The NLP it solves (:class:`~mrsolve.ocp.nlp.Transcribed`).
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
            other: each block's run.
        feasibility: What the check before solving found and did
            (:class:`~mrsolve.ocp.feasibility.Feasibility`), or None.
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
    blocks: tuple[BlockResult, ...] = ()
    feasibility: object | None = None

    @property
    def converged(self) -> bool:
        return self.status in SUCCESS

    @cached_property
    def diagnosis(self):
        """The largest constraint violations and active bounds of this
        iterate (:func:`mrsolve.ocp.diagnostics.diagnose`; reserves in N m)
        and what would help (:func:`advice`)."""
        from .diagnostics import diagnose

        found = diagnose(self)
        reserves = tuple(
            dict.fromkeys(b.member for b in found.active_bounds if b.variable == "reserve")
        )
        number = self.transcribed.form.number
        hint = advice(
            self.status, number, self.guess, self.iterations, reserves, self.problem.max_reserve
        )
        return replace(found, advice=hint)

    @property
    def problem(self):
        return self.transcribed.problem

    @property
    def theta(self) -> np.ndarray:
        """The static parameters (EMG scale factors, then parameter
        factors; none in the paper's problem)."""
        return self.layout.parameters(self.w)

    def _theta_part(self, name: str) -> np.ndarray:
        ts = self.layout.theta
        return self.theta[ts.rows(name)] if name in ts else np.zeros(0)

    @property
    def emg_scales(self) -> np.ndarray:
        """Each EMG channel's scale factor [-] (``problem.emg.channels``)."""
        return self._theta_part("emg_scale")

    @property
    def factors(self) -> np.ndarray:
        """Each estimated parameter group's factor [-] (``problem.estimate``)."""
        return self._theta_part("factor")

    @cached_property
    def muscles(self):
        """The muscles' parameters as solved: the problem's, with the
        estimated factors applied
        (:class:`~mrsolve.muscles.MuscleParameters`)."""
        from .parameters import scaled_parameters

        return scaled_parameters(self.problem.muscles, self.problem.estimate, self.factors)

    @property
    def layout(self):
        return self.transcribed.layout

    # ---- trajectories on the solver grids --------------------------------------
    def states(self) -> np.ndarray:
        """(nx, n_states): activations then the contraction state."""
        return self.layout.states(self.w)

    def controls(self) -> np.ndarray:
        """(n_u, n_controls): excitations, (u_F or u_v), reserve inputs."""
        return self.layout.controls(self.w)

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
        return self.layout.state(self.w, "activation")[:, si].T

    @property
    def excitations(self) -> np.ndarray:
        """(n, M) excitations [-]."""
        _, _, ci = self._mesh()
        return self.layout.control(self.w, "excitation")[:, ci].T

    @property
    def reserves(self) -> np.ndarray:
        """(n, K) reserve torques e_T T_max [N m]."""
        _, _, ci = self._mesh()
        return self.layout.control(self.w, "reserve")[:, ci].T * self.problem.max_reserve

    def _muscle_states(self) -> tuple[np.ndarray, np.ndarray]:
        """(n, M) normalized tendon forces F_T / F_M^0 and (n, M) normalized
        fiber lengths l_M / l_M^0 at the mesh points: of the compliant
        muscles from their contraction state and the Hill equilibrium, of
        the rigid ones from l_MT, v_MT and the activation. Where a tendon is
        slack (l_MT <= l_T^s f_t^-1(0)) the force is 0 and the fiber length the
        pennation width (no length along the tendon)."""
        _, si, _ = self._mesh()
        params, form = self.muscles, self.transcribed.form
        data = self._data()
        n, m = si.size, params.n_muscles
        force, fiber = np.zeros((n, m)), np.zeros((n, m))
        if form.contraction_state in self.layout.x:
            c = self.layout.x.part(form.contraction_state).members
            s = self.layout.state(self.w, form.contraction_state)[:, si].T
            pc, lmt = params.subset(c), data.length[:, c]
            if form.contraction_state == "tendon_force":
                force[:, c] = s
                fiber[:, c] = equilibrium.fiber_length_from_tendon_force(pc, s, lmt)
            else:
                fiber[:, c] = s
                force[:, c] = equilibrium.tendon_force_from_fiber_length(pc, s, lmt)
        r = np.flatnonzero(params.rigid_tendon)
        if r.size:
            pr = params.subset(r)
            lmt, vmt = data.length[:, r], data.velocity[:, r]
            active, passive = equilibrium.rigid_tendon_forces(pr, lmt, vmt)
            force[:, r] = (self.activations[:, r] * active + passive) / pr.F_M0
            fiber[:, r] = equilibrium.rigid_tendon_kinematics(pr, lmt, vmt)[0]
        slack = equilibrium.slack_tendon(params, data.length)
        force[slack] = 0.0
        fiber = np.where(slack, params.fiber_width / params.l_M0, fiber)
        return force, fiber

    @property
    def normalized_tendon_forces(self) -> np.ndarray:
        """(n, M) F_T / F_M^0 [-]."""
        return self._muscle_states()[0]

    @property
    def tendon_forces(self) -> np.ndarray:
        """(n, M) tendon forces [N]."""
        return self.normalized_tendon_forces * self.muscles.F_M0

    @property
    def fiber_lengths(self) -> np.ndarray:
        """(n, M) fiber lengths [m]."""
        return self._muscle_states()[1] * self.muscles.l_M0
