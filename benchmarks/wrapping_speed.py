"""Speed of muscle geometry with wrap objects (a script, not a test).

On ``rajagopal2016/subject_scaled_walk.osim`` (80 muscles, 42 of them over
40 WrapCylinders, 39 coordinates, 2 couplers) with every frame of
``ik_walk.mot`` (238), and on ``arm26`` (its muscles without ellipsoids,
unless ``kinematics/wrap_ellipsoid.py`` exists; 121 frames), it times
:func:`~mrsolve.kinematics.muscle_paths.path_geometry` (l_MT, moment arms
about every coordinate and v_MT; body kinematics included) and
:func:`~mrsolve.kinematics.muscle_paths.path_points` (the paths with their
arcs drawn, for the viewer). Every figure is the best (minimum) wall-clock
time of ``--repeats`` runs [s]; on a machine shared with other work the
spread between runs is large, the best is the most repeatable.

Usage::

    python benchmarks/wrapping_speed.py [--repeats 7] [--data DIR] [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import importlib.util
import pstats
import time
from pathlib import Path

import numpy as np
from mrsolve.kinematics.muscle_paths import body_kinematics, path_geometry, path_points
from mrsolve.kinematics.pipeline import coordinate_splines, load_motion
from mrsolve.models.model import WrapEllipsoid
from mrsolve.models.paths import data_dir

CASES = {
    "rajagopal2016": ("subject_scaled_walk.osim", "ik_walk.mot"),
    "arm26": ("arm26.osim", "arm26_InverseKinematics.mot"),
}
# The brief's target for the rajagopal2016 geometry [s].
TARGET = 1.0


def _best(fn, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--data", type=Path, default=None)
    ap.add_argument("--profile", action="store_true")
    a = ap.parse_args()
    data = a.data or data_dir()
    have_ellipsoid = importlib.util.find_spec("mrsolve.kinematics.wrap_ellipsoid") is not None
    print(f"best of {a.repeats} [s]")
    for name, (model_file, ik) in CASES.items():
        motion = load_motion(data / name / model_file, data / name / ik)
        model, skel = motion.model, motion.skeleton
        muscles = tuple(
            m.name
            for m in model.muscles
            if have_ellipsoid
            or not any(isinstance(model.wrap_object(w.wrap_object), WrapEllipsoid) for w in m.wraps)
        )
        wrapped = sum(1 for m in muscles if model.muscle(m).wraps)
        q = motion.q
        _, evaluate = coordinate_splines(motion, None)
        qd = evaluate(motion.table.times, 1)
        fk = body_kinematics(skel, q, jacobians=False)

        def geometry(skel=skel, q=q, qd=qd, muscles=muscles):
            return path_geometry(skel, q, qd, muscles=muscles)

        def drawing(skel=skel, q=q, fk=fk, muscles=muscles):
            return path_points(skel, q, muscles=muscles, kinematics=fk)

        t_geo = _best(geometry, a.repeats)
        t_draw = _best(drawing, a.repeats)
        print(
            f"{name}: {len(muscles)} muscles ({wrapped} wrapped) x {len(model.coordinates)} "
            f"coordinates x {q.shape[0]} frames: path_geometry {t_geo:.3f}, "
            f"path_points {t_draw:.3f}"
        )
        if name == "rajagopal2016":
            verdict = "meets" if t_geo < TARGET else "MISSES"
            print(f"  {verdict} the {TARGET:g} s target")
        if a.profile:
            prof = cProfile.Profile()
            prof.runcall(geometry)
            pstats.Stats(prof).sort_stats("tottime").print_stats(15)


if __name__ == "__main__":
    main()
