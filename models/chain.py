"""OpenSim joints as chains of one-degree-of-freedom URDF joints.

An OpenSim joint moves its child by up to three translations along axes of
its parent frame F followed by up to three successive rotations, each a
function of one coordinate: ``X_FM = [R1 R2 R3 | t1 + t2 + t3]``. A URDF
(and Pinocchio) joint is a single axis whose value is its own variable. So
each non-constant transform axis becomes one prismatic or revolute URDF
joint, linked by massless intermediate links, and the coupling
``q_urdf[k] = f_k(q_model[c_k])`` is kept beside the URDF. Constant axes are
folded into the fixed origins.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from .functions import Function, LinearFunction
from .model import Model, Transform, frozen_array


@dataclass(frozen=True, eq=False)
class UrdfJoint:
    """One joint of the converted URDF.

    Attributes:
        name: URDF joint name (the model coordinate's name when the joint is
            that coordinate itself).
        type: ``revolute`` [rad], ``prismatic`` [m] or ``fixed``.
        parent: Parent link.
        child: Child link (an OpenSim body, or an intermediate link).
        origin: Joint frame in the parent link frame.
        axis: (3,) unit axis in the joint frame (unused for fixed joints).
        coordinate: The model coordinate that drives it (None when fixed).
        function: Joint value as a function of that coordinate.
        model_joint: The OpenSim joint it belongs to.
    """

    name: str
    type: Literal["revolute", "prismatic", "fixed"]
    parent: str
    child: str
    origin: Transform
    axis: np.ndarray
    coordinate: str | None
    function: Function | None
    model_joint: str


def _translate(v) -> Transform:
    return Transform(translation=frozen_array(v))


def _rotate(axis, angle: float) -> Transform:
    """Rotation by `angle` [rad] about unit `axis` (Rodrigues)."""
    k = np.asarray(axis, dtype=float)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    r = np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx
    return Transform(rotation=frozen_array(r))


def urdf_joints(model: Model) -> tuple[UrdfJoint, ...]:
    """The URDF joints of `model`, parents before children."""
    single_use = _identity_coordinates(model)
    out: list[UrdfJoint] = []
    for j in model.joints:
        link = j.parent
        pending = j.parent_offset
        counts = {"rotation": 0, "translation": 0}
        # Translations act in F and commute: constants fold into `pending`.
        ordered = [a for a in j.axes if a.kind == "translation"] + [
            a for a in j.axes if a.kind == "rotation"
        ]
        for a in ordered:
            counts[a.kind] += 1
            if a.is_constant:
                value = float(a.function.value(0.0))
                if value != 0.0:
                    step = (
                        _translate(a.axis * value)
                        if a.kind == "translation"
                        else _rotate(a.axis, value)
                    )
                    pending = pending.compose(step)
                continue
            if a.coordinate in single_use and _is_identity(a.function):
                name = a.coordinate
            else:
                name = f"{j.name}_{a.kind}{counts[a.kind]}"
            child = f"{j.name}_{a.kind}{counts[a.kind]}_link"
            out.append(
                UrdfJoint(
                    name,
                    "revolute" if a.kind == "rotation" else "prismatic",
                    link,
                    child,
                    pending,
                    a.axis,
                    a.coordinate,
                    a.function,
                    j.name,
                )
            )
            link, pending = child, Transform()
        out.append(
            UrdfJoint(
                f"{j.name}_offset" if link != j.parent else j.name,
                "fixed",
                link,
                j.child,
                pending.compose(j.child_offset.inverse()),
                frozen_array(np.zeros(3)),
                None,
                None,
                j.name,
            )
        )
    return tuple(out)


def _is_identity(f: Function) -> bool:
    return isinstance(f, LinearFunction) and f.value(0.0) == 0.0 and f.derivative(0.0) == 1.0


def _identity_coordinates(model: Model) -> set[str]:
    """Coordinates that are the identity function of exactly one axis: that
    URDF joint takes the coordinate's name."""
    uses: dict[str, int] = {}
    for j in model.joints:
        for a in j.axes:
            if not a.is_constant and _is_identity(a.function):
                uses[a.coordinate] = uses.get(a.coordinate, 0) + 1
    return {c for c, n in uses.items() if n == 1}


def urdf_link_names(joints: tuple[UrdfJoint, ...], root: str = "ground") -> tuple[str, ...]:
    """All links: the root, then each joint's child."""
    return (root, *(j.child for j in joints))
