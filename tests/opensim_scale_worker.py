"""OpenSim 4.6's ScaleTool and models, for the scaling tests; run as a
script in a process of its own (the ``opensim`` and ``casadi`` wheels cannot
share one): ``python opensim_scale_worker.py SPEC.json``. SPEC (JSON) has
``mode`` and ``out`` (a folder; ``out/result.json`` gets the answer):

- ``scale``: ``setup`` (a ScaleTool setup). Its input files (model,
  marker set, marker files, coordinate file) are linked into ``out`` and
  named there by their base names, since OpenSim prefixes the ModelScaler's
  and MarkerPlacer's files with the setup's folder; ``ScaleTool.run()``
  then writes its outputs into ``out``. Result: ``ok`` and ``files``.
- ``inspect``: ``model``, optional ``poses`` (lists of ``{coordinate:
  value}`` [rad or m]). Result: at the default pose (``initSystem``), per
  body ``mass``, ``mass_center``, ``inertia`` (xx yy zz xy xz yz); per muscle
  ``length``, ``optimal_fiber_length``, ``tendon_slack_length``; per marker
  ``location`` (in its frame), ``ground`` (in ground), ``fixed``;
  ``total_mass``; with poses, ``pose_lengths`` (muscle lengths at each,
  coordinates set without assembly, couplers' dependents from the
  couplers).
- ``place``: ``model``, ``trc``, ``setup`` (a ScaleTool setup: its
  MarkerPlacer's IKTaskSet), ``t0``, ``t1``, ``accuracy``: the MarkerPlacer's
  steps with the assembly accuracy given (OpenSim's is fixed at 1e-4):
  the trial's rows in [t0, t1] averaged, markers the trial lacks deleted,
  ``InverseKinematicsSolver.assemble`` from the default pose, every
  non-fixed marker moved to the trial's average in its frame. Result:
  ``q`` (coordinate -> value) and ``markers`` (name -> location).
"""

import json
import os
import sys
import xml.etree.ElementTree as ET

_FILES = ("model_file", "marker_set_file", "marker_file", "coordinate_file")


def _scale(spec, osim):
    out = os.path.abspath(spec["out"])
    setup = os.path.abspath(spec["setup"])
    tree = ET.parse(setup)
    for elem in tree.getroot().iter():
        text = (elem.text or "").strip()
        if elem.tag in _FILES and text and text != "Unassigned":
            source = os.path.normpath(os.path.join(os.path.dirname(setup), text))
            link = os.path.join(out, os.path.basename(source))
            if not os.path.exists(link):
                os.symlink(source, link)
            elem.text = os.path.basename(source)
    copied = os.path.join(out, "setup.xml")
    tree.write(copied)
    ok = bool(osim.ScaleTool(copied).run())
    return {"ok": ok, "files": sorted(os.listdir(out))}


def _vec(v):
    return [v.get(i) for i in range(3)]


def _couplers(osim, model):
    cs = model.getCoordinateSet()
    out = []
    for k in range(model.getConstraintSet().getSize()):
        con = osim.CoordinateCouplerConstraint.safeDownCast(model.getConstraintSet().get(k))
        if con is None:
            continue
        scale = osim.PropertyHelper.getValueDouble(con.getPropertyByName("scale_factor"))
        independent = cs.get(con.getIndependentCoordinateNames().get(0))
        out.append(
            (cs.get(con.getDependentCoordinateName()), independent, con.getFunction(), scale)
        )
    return out


def _inspect(spec, osim):
    model = osim.Model(spec["model"])
    state = model.initSystem()
    model.realizePosition(state)
    bodies = {}
    for b in model.getBodyList():
        i = b.getInertia()
        moments, products = i.getMoments(), i.getProducts()
        bodies[b.getName()] = {
            "mass": b.getMass(),
            "mass_center": _vec(b.getMassCenter()),
            "inertia": _vec(moments) + _vec(products),
        }
    muscles = {}
    for m in model.getMuscleList():
        muscles[m.getName()] = {
            "length": m.getLength(state),
            "optimal_fiber_length": m.getOptimalFiberLength(),
            "tendon_slack_length": m.getTendonSlackLength(),
        }
    markers = {}
    for mk in model.getMarkerSet():
        markers[mk.getName()] = {
            "location": _vec(mk.get_location()),
            "ground": _vec(mk.getLocationInGround(state)),
            "fixed": bool(mk.get_fixed()),
        }
    result = {
        "total_mass": model.getTotalMass(state),
        "bodies": bodies,
        "muscles": muscles,
        "markers": markers,
    }
    if spec.get("poses"):
        cs = model.getCoordinateSet()
        couplers = _couplers(osim, model)
        names = list(muscles)
        lengths = []
        for pose in spec["poses"]:
            for name, value in pose.items():
                cs.get(name).setValue(state, float(value), False)
            for dep, ind, f, scale in couplers:
                dep.setValue(state, scale * f.calcValue(osim.Vector(1, ind.getValue(state))), False)
            model.realizePosition(state)
            lengths.append([model.getMuscles().get(n).getLength(state) for n in names])
        result["pose_lengths"] = lengths
        result["muscle_names"] = names
    return result


def _place(spec, osim):
    model = osim.Model(spec["model"])
    table = osim.TimeSeriesTableVec3(spec["trc"])
    average = table.averageRow(spec["t0"], spec["t1"])
    for r in range(table.getNumRows() - 1, -1, -1):
        table.removeRowAtIndex(r)
    table.appendRow(spec["t0"], average)
    weights = osim.SetMarkerWeights()
    root = ET.parse(spec["setup"]).getroot()
    for task in root.iter("IKMarkerTask"):
        if (task.findtext("apply") or "true").strip().lower() == "true":
            weight = float(task.findtext("weight") or 0.0)
            weights.cloneAndAppend(osim.MarkerWeight(task.get("name"), weight))
    names = osim.ArrayStr()
    for k in range(table.getNumColumns()):
        names.append(table.getColumnLabel(k))
    model.deleteUnusedMarkers(names)
    state = model.initSystem()
    state.setTime(spec["t0"])
    reference = osim.MarkersReference(table, weights)
    solver = osim.InverseKinematicsSolver(
        model, reference, osim.SimTKArrayCoordinateReference(), float("inf")
    )
    solver.setAccuracy(spec["accuracy"])
    solver.assemble(state)
    model.realizePosition(state)
    # Markers move to the trial's average in metres (the table is in mm).
    labels = [table.getColumnLabel(k) for k in range(table.getNumColumns())]
    row = table.getRowAtIndex(0)
    units = 1e-3 if table.getTableMetaDataAsString("Units").strip() == "mm" else 1.0
    moved = {}
    for mk in model.getMarkerSet():
        if mk.get_fixed() or mk.getName() not in labels:
            continue
        p = row[labels.index(mk.getName())]
        point = osim.Vec3(*(units * p.get(i) for i in range(3)))
        local = model.getGround().findStationLocationInAnotherFrame(
            state, point, mk.getParentFrame()
        )
        moved[mk.getName()] = _vec(local)
    cs = model.getCoordinateSet()
    q = {cs.get(i).getName(): cs.get(i).getValue(state) for i in range(cs.getSize())}
    return {"q": q, "markers": moved}


def main(spec_path: str) -> None:
    import opensim as osim

    osim.Logger.removeFileSink()
    osim.Logger.setLevelString("error")
    spec = json.load(open(spec_path))
    os.makedirs(spec["out"], exist_ok=True)
    result = {"scale": _scale, "inspect": _inspect, "place": _place}[spec["mode"]](spec, osim)
    json.dump(result, open(os.path.join(spec["out"], "result.json"), "w"))


if __name__ == "__main__":
    main(sys.argv[1])
