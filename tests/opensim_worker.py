"""Muscle path values computed by OpenSim 4.6, for tests that compare with it.

Run as a script in a process of its own (the ``opensim`` and ``casadi``
wheels cannot share one): ``python opensim_worker.py MODEL.osim IN.json
OUT.json``. IN.json holds ``{"coordinates": [names], "poses": [[values]]}``
(every coordinate named, [rad or m]); OUT.json gets ``muscles`` (names),
``length`` (n_poses, n_muscles) [m] from ``getLength`` and ``moment_arm``
(n_poses, n_muscles, n_coordinates) from ``computeMomentArm``. Poses are set
with ``Coordinate.setValue(state, value, False)`` and no assembly, so they
are taken exactly as given.
"""

import json
import sys


def main(model_path: str, in_path: str, out_path: str) -> None:
    import opensim as osim

    osim.Logger.removeFileSink()
    osim.Logger.setLevelString("error")
    spec = json.load(open(in_path))
    model = osim.Model(model_path)
    state = model.initSystem()
    cs = model.getCoordinateSet()
    coords = [cs.get(name) for name in spec["coordinates"]]
    muscles = [model.getMuscles().get(i) for i in range(model.getMuscles().getSize())]
    lengths, arms = [], []
    for pose in spec["poses"]:
        for c, v in zip(coords, pose, strict=True):
            c.setValue(state, float(v), False)
        model.realizePosition(state)
        lengths.append([m.getLength(state) for m in muscles])
        arms.append([[m.computeMomentArm(state, c) for c in coords] for m in muscles])
    out = {"muscles": [m.getName() for m in muscles], "length": lengths, "moment_arm": arms}
    json.dump(out, open(out_path, "w"))


if __name__ == "__main__":
    main(*sys.argv[1:4])
