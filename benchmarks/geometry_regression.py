"""Before/after check for changes to :mod:`mrsolve.kinematics.muscle_paths`.

Computes muscle path geometry (l_MT [m], v_MT [m/s], moment arms [m] about
every coordinate) and body kinematics (rotations, origins [m], Jacobians)
for every shared model with its motion, plus random poses that sweep the
coordinates across the conditional path points' ranges, plus a muscle
subset; ``save`` writes them to an ``.npz`` file, ``compare`` recomputes and
reports the largest differences against such a file (non-zero exit status
above the tolerance, 1e-12 by default).

Usage::

    python benchmarks/geometry_regression.py save /tmp/geometry_before.npz
    # ... change the code ...
    python benchmarks/geometry_regression.py compare /tmp/geometry_before.npz
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np
from mrsolve.kinematics.muscle_paths import body_kinematics, path_geometry
from mrsolve.kinematics.pipeline import geometry_tables, load_motion
from mrsolve.models.paths import data_dir

CASES = {
    "gait2392": ("gait2392/subject01_simbody.osim", "gait2392/subject01_walk1_ik.mot"),
    "emg_walking": ("emg_walking/ScaledModel.osim", "emg_walking/IK_gait.mot"),
    "gait10dof18musc": (
        "gait10dof18musc/subject01.osim",
        "gait10dof18musc/subject01_walk_IK.mot",
    ),
}


def compute() -> dict[str, np.ndarray]:
    """Every array of the check, by name."""
    data = data_dir()
    out: dict[str, np.ndarray] = {}
    for case, (model_file, motion_file) in CASES.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            motion = load_motion(data / model_file, data / motion_file, ignore_unsupported=True)
        geo, _ = geometry_tables(motion, cutoff_hz=6.0)
        out[f"{case}/length"] = geo.length
        out[f"{case}/velocity"] = geo.velocity
        out[f"{case}/moment_arm"] = geo.moment_arm
        # Random poses around the motion's, wide enough to switch conditional points.
        rng = np.random.default_rng(12345)
        q = motion.q[rng.integers(0, motion.q.shape[0], 40)]
        q = q + rng.uniform(-0.8, 0.8, q.shape)
        qd = rng.normal(0.0, 2.0, q.shape)
        skel = motion.skeleton
        rnd = path_geometry(skel, q, qd)
        out[f"{case}/random_length"] = rnd.length
        out[f"{case}/random_velocity"] = rnd.velocity
        out[f"{case}/random_moment_arm"] = rnd.moment_arm
        fk = body_kinematics(skel, q)
        out[f"{case}/rotations"] = fk.rotations
        out[f"{case}/origins"] = fk.origins
        out[f"{case}/jacobians"] = fk.jacobians
        names = motion.model.muscle_names
        subset = tuple(names[k] for k in range(len(names) - 1, -1, -3))
        sub = path_geometry(skel, q[:5], None, muscles=subset, kinematics=fk)
        out[f"{case}/subset_length"] = sub.length
        out[f"{case}/subset_moment_arm"] = sub.moment_arm
        one = path_geometry(skel, q[0], qd[0])
        out[f"{case}/single_length"] = one.length
        out[f"{case}/single_velocity"] = one.velocity
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=("save", "compare"))
    parser.add_argument("file", type=Path)
    parser.add_argument("--tol", type=float, default=1e-12, help="largest allowed |difference|")
    args = parser.parse_args(argv)
    arrays = compute()
    if args.mode == "save":
        np.savez(args.file, **arrays)
        print(f"saved {len(arrays)} arrays to {args.file}")
        return 0
    before = np.load(args.file)
    worst = 0.0
    for name, after in arrays.items():
        b = before[name]
        if b.shape != after.shape:
            print(f"{name}: shape {b.shape} before, {after.shape} after")
            return 1
        diff = float(np.abs(after - b).max()) if b.size else 0.0
        exact = np.array_equal(after, b)
        worst = max(worst, diff)
        tag = "  (identical)" if exact else ""
        print(f"{name:34s} {str(b.shape):18s} max|diff| = {diff:.3g}{tag}")
    print(f"largest difference {worst:.3g} (tolerance {args.tol:g})")
    return 0 if worst <= args.tol else 1


if __name__ == "__main__":
    sys.exit(main())
