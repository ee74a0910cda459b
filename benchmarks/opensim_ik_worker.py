"""OpenSim 4.6's InverseKinematicsTool on one trial, for
``benchmarks/ik_speed.py`` and the inverse kinematics tests; imports
``opensim`` and never ``casadi`` (the two wheels' libcasadi builds cannot
share a process).

    python benchmarks/opensim_ik_worker.py SPEC.json

SPEC (JSON): ``setup`` (an IK setup file, or null for none: every marker at
weight 1), ``model``, ``markers`` (the .trc), optional ``coordinate_file``,
``t0``, ``t1`` [s], ``accuracy``, and ``out``, a folder. The setup is copied
into ``out`` with those files as absolute paths, its results directory and
output motion in ``out`` (so nothing is written beside the inputs), and run
from there with ``InverseKinematicsTool(setup).run()``. Writes ``out/ik.mot``,
OpenSim's ``<name>_ik_marker_errors.sto`` and ``out/result.json``:
``seconds`` (wall time of ``run()``, which loads the model from the setup's
``model_file``, reads the markers, solves and writes the files),
``cpu_seconds``, ``frames``,
``motion`` and ``errors`` (the two files).
"""

import json
import os
import sys
import time
import xml.etree.ElementTree as ET

_EMPTY_SETUP = """<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000"><InverseKinematicsTool name="ik">
<IKTaskSet><objects /><groups /></IKTaskSet>
</InverseKinematicsTool></OpenSimDocument>
"""


def _set(tool: ET.Element, tag: str, text: str) -> None:
    elem = tool.find(tag)
    if elem is None:
        elem = ET.SubElement(tool, tag)
    elem.text = text


def main(spec_path: str) -> None:
    spec = json.load(open(spec_path))
    out = os.path.abspath(spec["out"])
    os.makedirs(out, exist_ok=True)
    if spec.get("setup"):
        root = ET.parse(spec["setup"]).getroot()
    else:
        root = ET.fromstring(_EMPTY_SETUP)
    tool = root if root.tag == "InverseKinematicsTool" else root.find("InverseKinematicsTool")
    _set(tool, "model_file", os.path.abspath(spec["model"]))
    _set(tool, "marker_file", os.path.abspath(spec["markers"]))
    if spec.get("coordinate_file"):
        _set(tool, "coordinate_file", os.path.abspath(spec["coordinate_file"]))
    _set(tool, "results_directory", out)
    _set(tool, "output_motion_file", os.path.join(out, "ik.mot"))
    _set(tool, "report_errors", "true")
    if spec.get("accuracy") is not None:
        _set(tool, "accuracy", repr(float(spec["accuracy"])))
    if spec.get("t0") is not None or spec.get("t1") is not None:
        old = (tool.findtext("time_range") or "-inf inf").split()
        t0 = spec.get("t0") if spec.get("t0") is not None else float(old[0])
        t1 = spec.get("t1") if spec.get("t1") is not None else float(old[1])
        _set(tool, "time_range", f"{t0!r} {t1!r}")
    setup = os.path.join(out, "setup.xml")
    ET.ElementTree(root).write(setup, encoding="UTF-8", xml_declaration=True)

    import opensim as osim

    osim.Logger.removeFileSink()  # no opensim.log beside the inputs
    osim.Logger.setLevelString("error")
    ik = osim.InverseKinematicsTool(setup)
    wall, cpu = time.perf_counter(), time.process_time()
    ik.run()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    name = tool.get("name", "")
    errors = os.path.join(out, f"{name}_ik_marker_errors.sto")
    motion = os.path.join(out, "ik.mot")
    frames = sum(1 for _ in open(errors)) - 7  # header lines and labels
    result = {
        "seconds": wall,
        "cpu_seconds": cpu,
        "frames": frames,
        "motion": motion,
        "errors": errors,
    }
    json.dump(result, open(os.path.join(out, "result.json"), "w"), indent=1)


if __name__ == "__main__":
    main(sys.argv[1])
