"""Muscle path values computed by OpenSim 4.6, for tests that compare with it.

Run as a script in a process of its own (the ``opensim`` and ``casadi``
wheels cannot share one): ``python opensim_worker.py MODEL.osim IN.json
OUT.json``. IN.json holds ``{"coordinates": [names], "poses": [[values]]}``
(every coordinate named, [rad or m]) and optionally ``"fd_step"``;
OUT.json gets ``muscles`` (names), ``length`` (n_poses, n_muscles) [m] from
``getLength``, ``moment_arm`` (n_poses, n_muscles, n_coordinates) from
``computeMomentArm``, and with ``fd_step`` h, ``moment_arm_fd``: -(l(q + h)
- l(q - h)) / 2h per coordinate with every CoordinateCouplerConstraint's
dependent coordinate moved along (zero about dependent coordinates), as
``tools/opensim_reference.py`` computes its ``moment_arm_fd_*`` files. Poses
are set with ``Coordinate.setValue(state, value, False)`` and no assembly,
so they are taken exactly as given.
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
    couplers = []  # (dependent, independent, function, scale)
    constraints = model.getConstraintSet()
    for k in range(constraints.getSize()):
        con = osim.CoordinateCouplerConstraint.safeDownCast(constraints.get(k))
        if con is None or not con.get_isEnforced():
            continue
        names = con.getIndependentCoordinateNames()
        scale = osim.PropertyHelper.getValueDouble(con.getPropertyByName("scale_factor"))
        couplers.append(
            (
                cs.get(con.getDependentCoordinateName()),
                cs.get(names.get(0)),
                con.getFunction(),
                scale,
            )
        )
    dependent = {d.getName() for d, _, _, _ in couplers}

    def lengths_at(pose):
        for c, v in zip(coords, pose, strict=True):
            c.setValue(state, float(v), False)
        for d, i, f, scale in couplers:
            x = osim.Vector(1, i.getValue(state))
            d.setValue(state, scale * f.calcValue(x), False)
        model.realizePosition(state)
        return [m.getLength(state) for m in muscles]

    h = spec.get("fd_step")
    lengths, arms, fd = [], [], []
    for pose in spec["poses"]:
        for c, v in zip(coords, pose, strict=True):
            c.setValue(state, float(v), False)
        model.realizePosition(state)
        lengths.append([m.getLength(state) for m in muscles])
        arms.append([[m.computeMomentArm(state, c) for c in coords] for m in muscles])
        if h:
            rows = []
            for j, c in enumerate(coords):
                if c.getName() in dependent:
                    rows.append([0.0] * len(muscles))
                    continue
                up, down = list(pose), list(pose)
                up[j] += h
                down[j] -= h
                lp, lm = lengths_at(up), lengths_at(down)
                rows.append([-(a - b) / (2 * h) for a, b in zip(lp, lm, strict=True)])
            fd.append([list(col) for col in zip(*rows, strict=True)])
    out = {"muscles": [m.getName() for m in muscles], "length": lengths, "moment_arm": arms}
    if h:
        out["moment_arm_fd"] = fd
    json.dump(out, open(out_path, "w"))


if __name__ == "__main__":
    main(*sys.argv[1:4])
