"""Setup files that name other files as OpenSim reads them: an object
element with a ``file`` attribute (``<IKTaskSet file="tasks.xml"/>``) read
from that file, relative to the top-level setup's folder
(``Object::readObjectFromXMLNodeOrFile``), and Windows paths (backslashes)
in setups and ExternalLoads read with the backslashes as separators.

Each setup whose parts live in other files must read, and run, exactly as
the same setup written inline."""

from __future__ import annotations

import copy
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from ik_data import LEG, leg_motion, model_markers, write_setup, write_trc
from mrsolve.kinematics.external_loads import loads_datafile, read_external_loads
from mrsolve.kinematics.ik_setup import read_ik_setup
from mrsolve.kinematics.scale_setup import read_scale_setup
from mrsolve.kinematics.storage import read_table, write_sto
from mrsolve.models.exceptions import DataFileError
from mrsolve.models.osim import read_osim
from mrsolve.viz.cli import main
from scale_data import PARTS, write_parts_setup, write_parts_trial

#: Marker noise of the IK trial [m]: enough for the weights to move the
#: solution by more than the solver's tolerance.
NOISE_M = 0.01
#: The leg's marker weights, unequal so a setup read without them differs.
LEG_WEIGHTS = (5.0, 1.0, 0.2, 3.0, 0.5, 2.0, 1.0, 4.0, 0.1, 1.5)


def _include(setup: Path, xpath: str, written: str, *, document: bool = True) -> Path:
    """A copy of `setup` (``<stem>_file.xml`` beside it) whose element at
    `xpath` (below the OpenSimDocument) is ``<Tag file="written"/>``, the
    element itself moved to that file (relative to the setup's folder),
    inside an ``<OpenSimDocument>`` or bare."""
    tree = ET.parse(setup)
    elem = tree.getroot().find(xpath)
    assert elem is not None, xpath
    part = copy.deepcopy(elem)
    if document:
        wrapped = ET.Element("OpenSimDocument", Version="40000")
        wrapped.append(part)
        part = wrapped
    target = setup.parent / written.replace("\\", "/")
    target.parent.mkdir(parents=True, exist_ok=True)
    ET.ElementTree(part).write(target, encoding="UTF-8", xml_declaration=True)
    elem.clear()
    elem.set("file", written)
    out = setup.with_name(f"{setup.stem}_file.xml")
    tree.write(out, encoding="UTF-8", xml_declaration=True)
    return out


# ---- inverse kinematics ---------------------------------------------------------------


@pytest.fixture(scope="module")
def leg_folder(tmp_path_factory) -> Path:
    """The leg model and a noisy .trc of its markers, with an inline setup
    (``leg.xml``) of unequal marker weights and a coordinate task."""
    folder = tmp_path_factory.mktemp("leg")
    model = read_osim(LEG)
    times, q = leg_motion(model, n=11)
    names = [m.name for m in model.markers]
    noise = np.random.default_rng(7).normal(0.0, NOISE_M, (times.size, len(names), 3))
    write_trc(folder / "markers.trc", times, names, model_markers(model, q) + noise)
    (folder / "leg.osim").write_bytes(LEG.read_bytes())
    weights = dict(zip(names, LEG_WEIGHTS * len(names), strict=False))
    coordinate = {"name": "hip_flexion", "weight": 0.5, "value_type": "manual_value", "value": 0.3}
    write_setup(folder / "leg.xml", weights, [coordinate])
    return folder


@pytest.mark.parametrize("document", [True, False], ids=["OpenSimDocument", "bare"])
def test_ik_tasks_in_a_file_read_as_inline(leg_folder, document):
    inline = read_ik_setup(leg_folder / "leg.xml")
    setup = _include(
        leg_folder / "leg.xml", "InverseKinematicsTool/IKTaskSet", "tasks.xml", document=document
    )
    from_file = read_ik_setup(setup)
    assert len(set(t.weight for t in inline.marker_tasks)) > 1
    assert from_file.marker_tasks == inline.marker_tasks
    assert from_file.coordinate_tasks == inline.coordinate_tasks


def test_mrsolve_ik_with_tasks_in_a_file_solves_as_inline(leg_folder, tmp_path):
    setup = _include(leg_folder / "leg.xml", "InverseKinematicsTool/IKTaskSet", "tasks.xml")
    motions = {}
    for name, path in (("inline", leg_folder / "leg.xml"), ("file", setup)):
        assert main(["ik", "--setup", str(path), "--out", str(tmp_path / name), "--quiet"]) == 0
        motions[name] = read_table(tmp_path / name / "ik.mot")
    np.testing.assert_array_equal(motions["file"].data, motions["inline"].data)
    # The weights matter here: without them (an empty task set, every marker
    # at weight 1) the motion is another one.
    uniform = tmp_path / "uniform.xml"
    write_setup(uniform, {m.name: 1.0 for m in read_osim(LEG).markers})
    uniform.write_text(uniform.read_text().replace("leg.osim", str(leg_folder / "leg.osim")))
    uniform.write_text(uniform.read_text().replace("markers.trc", str(leg_folder / "markers.trc")))
    assert main(["ik", "--setup", str(uniform), "--out", str(tmp_path / "u"), "--quiet"]) == 0
    other = read_table(tmp_path / "u" / "ik.mot")
    assert np.abs(other.data - motions["inline"].data).max() > 1e-3


# ---- scaling --------------------------------------------------------------------------

_PLACER = (
    "<MarkerPlacer><apply>true</apply><IKTaskSet><objects>"
    '<IKMarkerTask name="m_base"><apply>true</apply><weight>4</weight></IKMarkerTask>'
    '<IKMarkerTask name="m_arm"><apply>true</apply><weight>1</weight></IKMarkerTask>'
    '<IKMarkerTask name="m_tip"><apply>true</apply><weight>2</weight></IKMarkerTask>'
    '<IKMarkerTask name="m_frame"><apply>false</apply><weight>1</weight></IKMarkerTask>'
    "</objects></IKTaskSet><marker_file>parts_static.trc</marker_file>"
    "<time_range> 0 0.1</time_range></MarkerPlacer>"
)


@pytest.fixture()
def parts(tmp_path) -> Path:
    """scale_parts' static trial and an inline setup: measurements, manual
    factors and marker placement with unequal weights."""
    write_parts_trial(tmp_path)
    return write_parts_setup(tmp_path, placer=_PLACER)


_SCALE_PARTS = {
    "MeasurementSet": ["ScaleTool/ModelScaler/MeasurementSet"],
    "ScaleSet": ["ScaleTool/ModelScaler/ScaleSet"],
    "placer IKTaskSet": ["ScaleTool/MarkerPlacer/IKTaskSet"],
    "MarkerPairSet": ["ScaleTool/ModelScaler/MeasurementSet/objects/Measurement/MarkerPairSet"],
    "MarkerPlacer": ["ScaleTool/MarkerPlacer"],
    # A file named in an included file is, as OpenSim reads it, relative to
    # the top-level setup's folder (its working directory), not the
    # including file's: measurements.xml is beside the setup, not in parts/.
    "nested": ["ScaleTool/ModelScaler/MeasurementSet", "ScaleTool/ModelScaler"],
}


def _scale_setup_with_files(setup: Path, xpaths: list[str]) -> Path:
    names = iter(["measurements.xml", "parts/scaler.xml"]) if len(xpaths) > 1 else None
    for k, xpath in enumerate(xpaths):
        written = next(names) if names else f"part{k}.xml"
        setup = _include(setup, xpath, written)
    return setup


@pytest.mark.parametrize("xpaths", _SCALE_PARTS.values(), ids=_SCALE_PARTS.keys())
def test_scale_parts_in_files_read_as_inline(parts, xpaths):
    inline = read_scale_setup(parts)
    from_file = read_scale_setup(_scale_setup_with_files(parts, xpaths))
    assert from_file.scaler == inline.scaler
    assert from_file.placer == inline.placer
    assert inline.scaler.measurements and inline.scaler.manual_scales
    assert inline.placer.marker_tasks


def test_mrsolve_scale_with_parts_in_files_scales_as_inline(parts, tmp_path):
    setup = _include(parts, "ScaleTool/ModelScaler/ScaleSet", "scales.xml", document=False)
    setup = _include(setup, "ScaleTool/MarkerPlacer/IKTaskSet", "tasks.xml")
    setup = _scale_setup_with_files(setup, _SCALE_PARTS["nested"])
    written = {}
    for name, path in (("inline", parts), ("file", setup)):
        out = tmp_path / f"{name}.osim"
        assert main(["scale", "--setup", str(path), "--out", str(out), "--quiet"]) == 0
        written[name] = out.read_bytes()
    assert written["file"] == written["inline"]


# ---- what cannot be read --------------------------------------------------------------


def _tasks_setup(folder: Path, task_set: str) -> Path:
    path = folder / "setup.xml"
    path.write_text(
        f"<OpenSimDocument><InverseKinematicsTool>{task_set}</InverseKinematicsTool>"
        "</OpenSimDocument>"
    )
    return path


@pytest.mark.parametrize(
    "content, problem",
    [
        (None, "file not found"),
        ("<IKTaskSet><objects>", "malformed XML"),
        ("<OpenSimDocument><ScaleSet /></OpenSimDocument>", "holds no <IKTaskSet>"),
    ],
    ids=["missing", "malformed", "another object"],
)
def test_an_unreadable_included_file_is_named_with_the_setup(tmp_path, content, problem):
    if content is not None:
        (tmp_path / "tasks.xml").write_text(content)
    setup = _tasks_setup(tmp_path, '<IKTaskSet file="tasks.xml"/>')
    with pytest.raises(DataFileError) as err:
        read_ik_setup(setup)
    line = str(err.value)
    assert "\n" not in line
    assert line.startswith(f"{setup}: <IKTaskSet>: ")
    assert str(tmp_path / "tasks.xml") in line and problem in line


def test_a_bad_value_in_an_included_file_names_that_file(tmp_path):
    (tmp_path / "tasks.xml").write_text(
        '<IKTaskSet><objects><IKMarkerTask name="a"><weight>-1</weight></IKMarkerTask>'
        "</objects></IKTaskSet>"
    )
    setup = _tasks_setup(tmp_path, '<IKTaskSet file="tasks.xml"/>')
    with pytest.raises(DataFileError, match="weight") as err:
        read_ik_setup(setup)
    assert err.value.path == str(tmp_path / "tasks.xml")
    assert f"included by {setup}" in str(err.value)


def test_a_file_attribute_on_a_set_member_is_refused(tmp_path):
    # OpenSim reads a set's members with updateFromXMLNode, which ignores
    # the attribute: the task would silently be an empty one.
    setup = _tasks_setup(
        tmp_path, '<IKTaskSet><objects><IKMarkerTask name="a" file="a.xml"/></objects></IKTaskSet>'
    )
    with pytest.raises(DataFileError, match=r'file="a.xml" on a member of <IKTaskSet>'):
        read_ik_setup(setup)


# ---- Windows paths --------------------------------------------------------------------


def _warnings_naming(caught, text: str) -> list[str]:
    return [str(w.message) for w in caught if text in str(w.message)]


def test_windows_paths_in_an_ik_setup(leg_folder, tmp_path):
    setups = tmp_path / "setups"
    setups.mkdir()
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "markers.trc").write_bytes((leg_folder / "markers.trc").read_bytes())
    setup = _include(leg_folder / "leg.xml", "InverseKinematicsTool/IKTaskSet", "tasks.xml")
    text = setup.read_text().replace("<model_file>leg.osim", f"<model_file>{leg_folder}/leg.osim")
    text = text.replace("markers.trc", r"..\data\markers.trc")
    text = text.replace('file="tasks.xml"', r'file="..\tasks\leg.xml"')
    (tmp_path / "tasks").mkdir()
    (tmp_path / "tasks" / "leg.xml").write_bytes((leg_folder / "tasks.xml").read_bytes())
    (setups / "win.xml").write_text(text)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        read = read_ik_setup(setups / "win.xml")
    assert read.marker_file == tmp_path / "data" / "markers.trc"
    assert read.marker_tasks == read_ik_setup(leg_folder / "leg.xml").marker_tasks
    for used in (tmp_path / "data" / "markers.trc", tmp_path / "tasks" / "leg.xml"):
        (message,) = _warnings_naming(caught, str(used))
        assert message.startswith(f"{setups / 'win.xml'}: ")
    out = tmp_path / "out"
    assert main(["ik", "--setup", str(setups / "win.xml"), "--out", str(out), "--quiet"]) == 0
    inline = tmp_path / "inline"
    assert (
        main(["ik", "--setup", str(leg_folder / "leg.xml"), "--out", str(inline), "--quiet"]) == 0
    )
    np.testing.assert_array_equal(
        read_table(out / "ik.mot").data, read_table(inline / "ik.mot").data
    )


def test_a_windows_path_found_neither_way_is_named_as_written(leg_folder, tmp_path, capsys):
    text = (leg_folder / "leg.xml").read_text()
    text = text.replace("<model_file>leg.osim", f"<model_file>{leg_folder}/leg.osim")
    setup = tmp_path / "win.xml"
    setup.write_text(text.replace("markers.trc", r"..\data\none.trc"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        read = read_ik_setup(setup)
    assert read.marker_file == tmp_path / r"..\data\none.trc"
    assert main(["ik", "--setup", str(setup), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert r"..\data\none.trc" in err and "file not found" in err


def test_a_windows_path_named_twice_in_a_scale_setup_warns_once(tmp_path):
    write_parts_trial(tmp_path)
    setups = tmp_path / "setups"
    setups.mkdir()
    written = r"..\parts_static.trc"
    placer = _PLACER.replace("parts_static.trc", written)
    setup = write_parts_setup(setups, written, placer=placer, model=PARTS)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        read = read_scale_setup(setup)
    assert read.scaler.marker_file == read.placer.marker_file == tmp_path / "parts_static.trc"
    assert len(_warnings_naming(caught, str(tmp_path / "parts_static.trc"))) == 1


def test_a_windows_datafile_in_external_loads(tmp_path):
    (tmp_path / "data").mkdir()
    t = np.linspace(0.0, 1.0, 5)
    columns = ["f_x", "f_y", "f_z"]
    write_sto(tmp_path / "data" / "grf.mot", (t, columns, np.column_stack([t, 2 * t, 3 * t])))
    xml = tmp_path / "xml" / "loads.xml"
    xml.parent.mkdir()
    xml.write_text(
        '<OpenSimDocument Version="40000"><ExternalLoads name="w"><objects>'
        '<ExternalForce name="f"><applied_to_body>calcn_r</applied_to_body>'
        "<force_identifier>f_</force_identifier></ExternalForce></objects>"
        r"<datafile>..\data\grf.mot</datafile></ExternalLoads></OpenSimDocument>"
    )
    with pytest.warns(UserWarning, match="backslashes") as caught:
        loads = read_external_loads(xml)
        assert loads_datafile(xml) == tmp_path / "data" / "grf.mot"
    assert loads.datafile == str(tmp_path / "data" / "grf.mot")
    assert str(xml) in str(caught[0].message)
    np.testing.assert_array_equal(loads.data.data[:, 1], 2 * t)
