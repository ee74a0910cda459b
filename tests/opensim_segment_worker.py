"""OpenSim 4.6's wrapping of free segments, for the wrap parity tests.

Run as a script, in a process that has not imported casadi (the opensim and
casadi wheels conflict): ``python opensim_segment_worker.py IN.json OUT.json``.

IN.json: a list of jobs ``{"object": {"type": "ellipsoid", "dimensions":
[a, b, c]} or {"type": "torus", "inner_radius": r, "outer_radius": R},
"quadrant": "all" | "+x" | ..., "method": "hybrid" | "midpoint" | "axial",
"p": [[x, y, z], ...], "s": [...]}``, points in ground, where the wrap
object sits at the origin with ground's axes.

Per job a model: the wrap object on ground, two bodies on FreeJoints whose
origins carry the path's two points, so any segment is reached by setting
the six translations. OUT.json: per job, per segment ``length``
(GeometryPath::getLength [m]) and ``points`` (the current path: the two end
points and, when it wraps, the tangent points r1, r2 in between [m]).
"""

import json
import sys

import opensim as osim


def _wrap_object(spec):
    if spec["type"] == "ellipsoid":
        obj = osim.WrapEllipsoid()
        obj.set_dimensions(osim.Vec3(*spec["dimensions"]))
    elif spec["type"] == "torus":
        obj = osim.WrapTorus()
        obj.set_inner_radius(spec["inner_radius"])
        obj.set_outer_radius(spec["outer_radius"])
    else:
        raise ValueError(f"unknown wrap object type {spec['type']!r}")
    obj.setName("surface")
    return obj


def main(src: str, dst: str) -> None:
    with open(src) as f:
        jobs = json.load(f)
    osim.Logger.setLevelString("error")
    out = [_run(job) for job in jobs]
    with open(dst, "w") as f:
        json.dump(out, f)


def _run(job) -> list:
    model = osim.Model()
    ground = model.getGround()
    bodies = []
    for name in ("p_body", "s_body"):
        body = osim.Body(name, 1.0, osim.Vec3(0), osim.Inertia(0.01, 0.01, 0.01))
        model.addBody(body)
        model.addJoint(osim.FreeJoint(name + "_free", ground, body))
        bodies.append(body)
    surface = _wrap_object(job["object"])
    surface.set_quadrant(job.get("quadrant", "all"))
    ground.addWrapObject(surface)
    actuator = osim.PathActuator()
    actuator.setName("path")
    actuator.addNewPathPoint("p", bodies[0], osim.Vec3(0))
    actuator.addNewPathPoint("s", bodies[1], osim.Vec3(0))
    model.addForce(actuator)
    actuator.updGeometryPath().addPathWrap(surface)
    wrap = actuator.updGeometryPath().updWrapSet().get(0)
    wrap.setMethod(
        {
            "hybrid": osim.PathWrap.hybrid,
            "midpoint": osim.PathWrap.midpoint,
            "axial": osim.PathWrap.axial,
        }[job.get("method", "hybrid")]
    )
    state = model.initSystem()
    coords = model.getCoordinateSet()
    # FreeJoint coordinates: three rotations, then the translations x, y, z.
    p_tx = [coords.get(3 + i) for i in range(3)]
    s_tx = [coords.get(9 + i) for i in range(3)]
    path = actuator.getGeometryPath()
    out = []
    for p, s in zip(job["p"], job["s"], strict=True):
        for i in range(3):
            p_tx[i].setValue(state, p[i], False)
            s_tx[i].setValue(state, s[i], False)
        model.realizePosition(state)
        current = path.getCurrentPath(state)
        points = []
        for k in range(current.getSize()):
            point = current.get(k)
            loc = point.getLocation(state)
            if k in (0, current.getSize() - 1):
                # The end points sit at their bodies' origins: report them in ground.
                loc = point.getParentFrame().findStationLocationInGround(state, loc)
            points.append([loc.get(i) for i in range(3)])
        out.append({"length": path.getLength(state), "points": points})
    return out


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
