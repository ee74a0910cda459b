"""Where a wrapped muscle path switches during a motion: a wrap engages or
disengages, moves to another segment of the path, or the path jumps to the
other side of the surface. There l_MT may have a kink or a jump and the
moment arms jump, which a solver following the motion has to cope with.

A switch is found between consecutive frames from what each PathWrap did
(:class:`~mrsolve.kinematics.path_wrapping.WrapStates`): whether it has
tangent points in the path, on which segment of the path points, and the
sign of its arc's rotation vector (the side the path passes). A jump of the
length that no such change explains (OpenSim's far-side sphere arcs turn
negative, its refinement of tangent points with several wraps may not
settle) is reported too: more than the moment arms' change times the step
(what a kink gives) plus :data:`JUMP_FLOOR`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from mrsolve.models.model import Muscle

__all__ = ["JUMP_FLOOR", "PathSwitch", "find_switches", "describe_switches"]

SwitchKind = Literal["engage", "disengage", "segment", "side", "jump"]
# A length jump smaller than this is not reported on its own [m].
JUMP_FLOOR = 1e-6


@dataclass(frozen=True, eq=False)
class PathSwitch:
    """One switch of one PathWrap of one muscle.

    Attributes:
        muscle: Muscle name.
        wrap_object: The PathWrap's wrap object.
        frame: Index of the first frame after the switch (the switch lies
            between frames ``frame - 1`` and ``frame``).
        kind: ``engage``, ``disengage``, ``segment`` (the wrap moved to
            another segment of the path), ``side`` (the path passes the
            other side of the surface) or ``jump`` (the length jumps while
            every wrap keeps its state; `wrap_object` is then the muscle's
            first).
        length_jump: l_MT(frame) - l_MT(frame - 1) minus the change the
            moment arms predict, -(r(frame) + r(frame - 1))/2 . dq [m]: zero
            to first order where the length is smooth.
        moment_arm_jump: (n_coord,) r(frame) - r(frame - 1) [m].
    """

    muscle: str
    wrap_object: str
    frame: int
    kind: SwitchKind
    length_jump: float
    moment_arm_jump: np.ndarray


def find_switches(
    muscles: tuple[Muscle, ...],
    states: dict,
    q: np.ndarray,
    length: np.ndarray,
    partial_moment_arm: np.ndarray,
) -> tuple[PathSwitch, ...]:
    """Every switch between consecutive frames, ordered by frame then muscle.

    Args:
        muscles: The muscles, in the order of the other arrays' muscle axis.
        states: Muscle index -> its WrapStates (wrapped muscles only).
        q: (n, n_coord) poses [rad or m], consecutive frames of a motion.
        length: (n, n_muscles) l_MT [m].
        partial_moment_arm: (n, n_muscles, n_coord) -dl/dq [m].
    """
    if q.shape[0] < 2:
        return ()
    dq = np.diff(q, axis=0)
    found = []
    for m, st in states.items():
        arm = partial_moment_arm[:, m]
        predicted = -0.5 * np.einsum("tc,tc->t", arm[1:] + arm[:-1], dq)
        jump = np.diff(length[:, m]) - predicted
        arm_jump = np.diff(arm, axis=0)
        changed = np.zeros(dq.shape[0], dtype=bool)
        for k, w in enumerate(muscles[m].wraps):
            a, b = st.wraps[:-1, k], st.wraps[1:, k]
            both = a & b
            flipped = np.einsum("ti,ti->t", st.turn[:-1, k], st.turn[1:, k]) < 0.0
            moved = st.segment[:-1, k] != st.segment[1:, k]
            kinds = (
                ("engage", ~a & b),
                ("disengage", a & ~b),
                ("segment", both & moved),
                ("side", both & ~moved & flipped),
            )
            for kind, where in kinds:
                changed |= where
                for t in np.flatnonzero(where):
                    found.append(
                        PathSwitch(
                            muscles[m].name,
                            w.wrap_object,
                            int(t + 1),
                            kind,
                            float(jump[t]),
                            arm_jump[t],
                        )
                    )
        kink = np.abs(arm_jump).max(axis=1) * np.abs(dq).max(axis=1)
        for t in np.flatnonzero(~changed & (np.abs(jump) > kink + JUMP_FLOOR)):
            found.append(
                PathSwitch(
                    muscles[m].name,
                    muscles[m].wraps[0].wrap_object,
                    int(t + 1),
                    "jump",
                    float(jump[t]),
                    arm_jump[t],
                )
            )
    found.sort(key=lambda s: (s.frame, s.muscle, s.wrap_object))
    return tuple(found)


def describe_switches(
    switches: tuple[PathSwitch, ...], times: np.ndarray, coordinates: tuple[str, ...]
) -> list[dict]:
    """The switches as JSON-ready rows: muscle, wrap object, kind, time [s]
    (of the frame after the switch), length jump [m], and the largest moment
    arm jump [m] with its coordinate."""
    out = []
    for s in switches:
        c = int(np.argmax(np.abs(s.moment_arm_jump)))
        out.append(
            {
                "muscle": s.muscle,
                "wrap_object": s.wrap_object,
                "kind": s.kind,
                "time": float(times[s.frame]),
                "length_jump": s.length_jump,
                "moment_arm_jump": float(s.moment_arm_jump[c]),
                "coordinate": coordinates[c],
            }
        )
    return out
