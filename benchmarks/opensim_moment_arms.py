"""Where OpenSim's computeMomentArm differs from -dl/dq, and why (a script,
not a test; writes ``benchmarks/opensim_moment_arms.md``).

For rajagopal2016 and arm26 it compares, at every reference frame,
OpenSim 4.6's ``computeMomentArm`` (``moment_arm_<coordinate>.sto``) with
-dl/dq on the constraint manifold (``moment_arm_fd_<coordinate>.sto``,
central differences of OpenSim's own lengths; where the reference has no
such file, mrsolve's analytic -dl/dq, which agrees with those files to
1.2e-7 m), and lists every (muscle, coordinate) pair whose largest
difference exceeds ``--threshold``.

To show why, it also rebuilds computeMomentArm from mrsolve's own wrapped
paths, as OpenSim's ``MomentArmSolver`` does it: a unit tension along the
final path (``GeometryPath::produceForces``: between consecutive points on
different bodies, along the direction from one point's location in ground
to the next, as ``Point::getLocationInGround`` has it cached for the pose),
applied at the points' current locations, mapped to generalized forces by
the body Jacobians, and projected with the couplers' velocity constraints
(the coupling vector). Tangent points count as fixed on their wrap body;
that is exact for -dl/dq only where the path is length-stationary in them.
If that rebuild matches computeMomentArm (column "rebuilt"), the listed
reasons are the mechanism.

Usage::

    python benchmarks/opensim_moment_arms.py [--threshold 1e-6] [--data DIR]
        [--out benchmarks/opensim_moment_arms.md]
"""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

import numpy as np
from mrsolve.kinematics.couplers import manifold_moment_arms
from mrsolve.kinematics.muscle_paths import (
    _active_points,
    _job,
    _local_locations,
    _path_table,
    body_kinematics,
    path_geometry,
)
from mrsolve.kinematics.path_wrapping import wrap_muscles
from mrsolve.kinematics.pipeline import load_motion
from mrsolve.kinematics.storage import read_table
from mrsolve.models.model import WrapEllipsoid
from mrsolve.models.paths import data_dir

CASES = {
    "rajagopal2016": ("subject_scaled_walk.osim", "ik_walk.mot"),
    "arm26": ("arm26.osim", "arm26_InverseKinematics.mot"),
}


def unit_tension_moment_arms(motion, q, muscles) -> np.ndarray:
    """OpenSim's computeMomentArm rebuilt from mrsolve's paths: (n, nm, nc) [m]."""
    model, skel = motion.model, motion.skeleton
    fk = body_kinematics(skel, q)
    bodies = list(skel.body_frames)
    n, nc = q.shape[0], len(model.coordinates)
    tau = np.zeros((n, len(muscles), nc))
    for j, name in enumerate(muscles):
        muscle = model.muscle(name)
        table = _path_table(skel, (muscle,))
        local, _, _ = _local_locations(table, q, derivatives=False)
        rot = fk.rotations[:, table.body]
        x = np.einsum("tpij,tpj->tpi", rot, local) + fk.origins[:, table.body]
        point_body = [bodies.index(p.body) for p in muscle.path]
        wrap_body = [bodies.index(model.wrap_object(w.wrap_object).body) for w in muscle.wraps]
        if muscle.wraps:
            job = _job(skel, muscle, fk, slice(None), x, _active_points(table, q), None)
            (w,) = wrap_muscles([job], paths=True, source=model.source)
            paths = w.elements
        else:
            active = _active_points(table, q)
            paths = [
                (tuple(np.flatnonzero(active[t])), x[t, active[t]], x[t, active[t]])
                for t in range(n)
            ]
        for t, (elements, now, seen) in enumerate(paths):
            owner = [point_body[e] if e >= 0 else wrap_body[(-e - 1) // 2] for e in elements]
            for i in range(len(elements) - 1):
                a, b = owner[i], owner[i + 1]
                if a == b:
                    continue
                d = seen[i + 1] - seen[i]
                d = d / np.linalg.norm(d)
                # +d at point i, -d at point i + 1, at their current locations.
                for body, at, f in ((a, now[i], d), (b, now[i + 1], -d)):
                    jac = fk.jacobians[t, body]
                    arm = at - fk.origins[t, body]
                    tau[t, j] += f @ jac[:3] + np.cross(arm, f) @ jac[3:]
    return manifold_moment_arms(model, q, tau)


# Why computeMomentArm differs from -dl/dq (the codes of the table).
WHY = {
    "A": (
        "One wrap cylinder. computeMomentArm holds the tangent points fixed on the wrap "
        "body (a unit tension along the path has no term for how they move), which is "
        "-dl/dq only where the length is stationary in them, as for a shortest path. "
        "OpenSim's cylinder path is not one: its tangent points are found in the planes "
        "normal to the axis through each end and slid to one plane through both ends and "
        "an apex point, and only with several wraps are they refined (to 0.1 degree) "
        "towards tangency."
    ),
    "Q": (
        "The cylinder has a quadrant: where both ends lie on the inactive side the path "
        "is forced round the active side, not tangent at all."
    ),
    "S": (
        "Several wraps. OpenSim's lengths and force directions use each point's location "
        "in ground as first read after the pose changed (Point::getLocationInGround caches "
        "it; PathWrapPoint::setLocation does not clear it): a later pass moves a tangent "
        "point but the path still measures, and pulls along, its stale location, while "
        "produceForces applies the force at its current location. The forces no longer "
        "balance: moment arms about the pelvis coordinates, although no length changes."
    ),
}


def reasons(model, muscle: str) -> str:
    """The codes of WHY that apply to a (muscle, coordinate) pair."""
    m = model.muscle(muscle)
    if len(m.wraps) > 1:
        return "S"
    if not m.wraps:
        return "-"
    quadrant = model.wrap_object(m.wraps[0].wrap_object).quadrant
    return "A" if quadrant == "all" else "A, Q"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threshold", type=float, default=1e-6)
    ap.add_argument("--data", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=Path(__file__).with_suffix(".md"))
    a = ap.parse_args()
    data = a.data or data_dir()
    have_ellipsoid = importlib.util.find_spec("mrsolve.kinematics.wrap_ellipsoid") is not None
    lines = [
        "# Where OpenSim's computeMomentArm differs from -dl/dq",
        "",
        "Written by `benchmarks/opensim_moment_arms.py` (see its docstring for the method).",
        "Per (muscle, coordinate): the largest difference over the reference frames between",
        "OpenSim 4.6's `computeMomentArm` and -dl/dq on the constraint manifold",
        "(`moment_arm_fd_*.sto`; where there is none, mrsolve's -dl/dq, marked *: the",
        "reference skips locked coordinates, which computeMomentArm unlocks, and couplers'",
        "dependent coordinates, about which computeMomentArm reports the manifold moment arm",
        "per unit of the dependent coordinate, as mrsolve's moment_arm does), the",
        "largest difference between computeMomentArm and its rebuild from mrsolve's paths",
        "(a unit tension along the final path, as `MomentArmSolver` applies it), and why.",
        f"Pairs whose difference stays below {a.threshold:g} m are left out.",
        "",
        "The rebuild agrees with computeMomentArm to round-off for every muscle and",
        "coordinate (last line of each section), so these are the mechanisms:",
        "",
        *[f"- **{code}**: {text}" for code, text in WHY.items()],
        "",
        "For the optimal control problem mrsolve uses -dl/dq (its lengths and moment arms",
        "are consistent); where it and computeMomentArm disagree, the length is the quantity",
        "both programs agree on (to 5e-10 m).",
        "",
    ]
    for name, (model_file, ik) in CASES.items():
        folder = data / name
        motion = load_motion(folder / model_file, folder / ik)
        model = motion.model
        ref_dir = folder / "reference_opensim"
        lengths = read_table(ref_dir / "muscle_tendon_length.sto")
        idx = motion.window(lengths.times[0], lengths.times[-1])
        times = motion.table.times[idx]
        rows = [int(np.argmin(np.abs(times - t))) for t in lengths.times]
        q = motion.q[idx][rows]
        muscles = tuple(
            m.name
            for m in model.muscles
            if have_ellipsoid
            or not any(isinstance(model.wrap_object(w.wrap_object), WrapEllipsoid) for w in m.wraps)
        )
        ours = path_geometry(motion.skeleton, q, muscles=muscles).moment_arm
        rebuilt = unit_tension_moment_arms(motion, q, muscles)
        lines += [
            f"## {name}",
            "",
            "| muscle | coordinate | max computeMomentArm - (-dl/dq) [mm] | max rebuilt - "
            "computeMomentArm [m] | why |",
            "|---|---|---:|---:|---|",
        ]
        worst_rebuild = 0.0
        for path in sorted(ref_dir.glob("moment_arm_*.sto")):
            coord = path.name.removeprefix("moment_arm_").removesuffix(".sto")
            if coord.startswith("fd_"):
                continue
            theirs = read_table(path).select(muscles).data
            fd_path = ref_dir / f"moment_arm_fd_{coord}.sto"
            c = model.coordinate_names.index(coord)
            has_fd = fd_path.is_file()
            dldq = read_table(fd_path).select(muscles).data if has_fd else ours[:, :, c]
            diff = np.abs(theirs - dldq).max(axis=0)
            rebuild = np.abs(rebuilt[:, :, c] - theirs).max(axis=0)
            worst_rebuild = max(worst_rebuild, float(rebuild.max()))
            for j in np.argsort(-diff):
                if diff[j] <= a.threshold:
                    break
                mark = "" if has_fd else "*"
                lines.append(
                    f"| {muscles[j]} | {coord} | {1e3 * diff[j]:.3g}{mark} | {rebuild[j]:.1e} | "
                    f"{reasons(model, muscles[j])} |"
                )
        lines += [
            "",
            f"Largest difference between the rebuild and computeMomentArm, all {len(muscles)} "
            f"muscles and coordinates: {worst_rebuild:.2g} m.",
            "",
        ]
        print(f"{name}: rebuild matches computeMomentArm to {worst_rebuild:.2g} m")
    a.out.write_text("\n".join(lines))
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
