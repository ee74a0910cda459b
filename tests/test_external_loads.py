"""Tests for mrsolve.kinematics.external_loads: reading OpenSim 3 and 4
ExternalLoads files, sampling the loads as OpenSim's ExternalForce does
(natural cubic spline through the data), and refusing bad identifiers."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from mrsolve.kinematics.external_loads import evaluate_loads, read_external_loads
from mrsolve.kinematics.storage import write_sto
from mrsolve.models.exceptions import DataFileError

# Loads sampled here against OpenSim's ExternalForce::getForceAtTime: both
# evaluate the same interpolating natural cubic spline; what is left is the
# round-off of two B-spline/GCVSPL evaluations on forces up to ~800 N.
FORCE_TOL_N = 1e-9
# Same for points (~1 m) and torques (~10 N m).
POINT_TOL_M = 1e-12
TORQUE_TOL_NM = 1e-11


from shared_data import DATA, needs_data  # noqa: E402

LOADS_XML = DATA / "gait10dof18musc" / "subject01_walk_grf.xml"

XML4 = """<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
  <ExternalLoads name="synthetic">
    <objects>
      <ExternalForce name="plate1">
        <appliesForce>true</appliesForce>
        <applied_to_body>/bodyset/calcn_r</applied_to_body>
        <force_expressed_in_body>ground</force_expressed_in_body>
        <point_expressed_in_body>ground</point_expressed_in_body>
        <force_identifier>{force}</force_identifier>
        <point_identifier>p1_</point_identifier>
        <torque_identifier></torque_identifier>
        <data_source_name>Unassigned</data_source_name>
      </ExternalForce>
      <ExternalForce name="plate2">
        <appliesForce>false</appliesForce>
        <applied_to_body>calcn_l</applied_to_body>
        <force_identifier>f2_</force_identifier>
      </ExternalForce>
    </objects>
    <groups />
    <datafile>{datafile}</datafile>
    <external_loads_model_kinematics_file />
    <lowpass_cutoff_frequency_for_load_kinematics>6</lowpass_cutoff_frequency_for_load_kinematics>
  </ExternalLoads>
</OpenSimDocument>
"""


def _synthetic(tmp_path: Path, n: int = 11, force: str = "f1_") -> Path:
    """Loads whose columns are linear in time (reproduced exactly by any
    interpolating spline), datafile in a subfolder named relative to the xml."""
    (tmp_path / "data").mkdir(exist_ok=True)
    t = np.linspace(0.0, 1.0, n)
    cols = {
        "f1_x": 10 + 5 * t,
        "f1_y": 700 - 100 * t,
        "f1_z": -3 * t,
        "p1_x": 0.1 + 0.2 * t,
        "p1_y": 0 * t,
        "p1_z": 0.05 - 0.01 * t,
        "f2_x": t,
        "f2_y": t,
        "f2_z": t,
    }
    write_sto(
        tmp_path / "data" / "grf.mot",
        (t, list(cols), np.column_stack(list(cols.values()))),
        name="grf",
    )
    xml = tmp_path / "loads.xml"
    xml.write_text(XML4.format(force=force, datafile=os.path.join("data", "grf.mot")))
    return xml


@needs_data
def test_reads_opensim3_loads() -> None:
    loads = read_external_loads(LOADS_XML)
    assert loads.name == "WalkingGRF"
    assert [f.name for f in loads.forces] == ["right", "left"]
    right, left = loads.forces
    assert right.applied_to_body == "calcn_r" and left.applied_to_body == "calcn_l"
    assert (right.force_identifier, right.point_identifier, right.torque_identifier) == (
        "ground_force_v",
        "ground_force_p",
        "ground_torque_",
    )
    assert left.force_identifier == "1_ground_force_v"
    assert right.force_expressed_in_body == "ground" and right.data_source_name == "Unassigned"
    assert right.enabled and left.enabled
    assert Path(loads.datafile) == LOADS_XML.parent / "subject01_walk_grf.mot"
    assert loads.data.data.shape == (1501, 18)


@needs_data
def test_reads_2392_and_emg_loads() -> None:
    # Version 20302 with padded text (" calcn_r ") and a <defaults> block.
    loads = read_external_loads(DATA / "gait2392" / "subject01_walk1_grf.xml")
    assert [f.applied_to_body for f in loads.forces] == ["calcn_r", "calcn_l"]
    assert loads.forces[0].force_identifier == "ground_force_v"
    # emg_walking: ground_force_* is the LEFT foot.
    emg = read_external_loads(DATA / "emg_walking" / "GRF_gait.xml")
    assert emg.force("left").applied_to_body == "calcn_l"
    assert emg.force("left").force_identifier == "ground_force_v"
    assert emg.force("right").applied_to_body == "calcn_r"


@needs_data
def test_samples_reproduce_the_data_at_its_own_times() -> None:
    loads = read_external_loads(LOADS_XML)
    t = loads.data.times
    out = evaluate_loads(loads, t[::7])
    force, point, torque = out["right"]
    d = loads.data
    np.testing.assert_allclose(force[:, 1], d.column("ground_force_vy")[::7], atol=FORCE_TOL_N)
    np.testing.assert_allclose(point[:, 2], d.column("ground_force_pz")[::7], atol=POINT_TOL_M)
    np.testing.assert_allclose(torque[:, 0], d.column("ground_torque_x")[::7], atol=TORQUE_TOL_NM)


@needs_data
@pytest.mark.opensim
def test_matches_opensim_external_force() -> None:
    import opensim as osim

    osim.Logger.removeFileSink()  # no opensim.log in the cwd or beside the data
    osim.Logger.setLevelString("error")
    loads = read_external_loads(LOADS_XML)
    model = osim.Model(str(DATA / "gait10dof18musc" / "subject01.osim"))
    source = osim.Storage(loads.datafile)
    cwd = os.getcwd()
    try:
        os.chdir(LOADS_XML.parent)
        xml_loads = osim.ExternalLoads(str(LOADS_XML), True)
        for i in range(xml_loads.getSize()):
            model.addForce(xml_loads.get(i).clone())
    finally:
        os.chdir(cwd)
    forces = {
        f.name: osim.ExternalForce.safeDownCast(model.getForceSet().get(f.name))
        for f in loads.forces
    }
    for ef in forces.values():
        ef.setDataSource(source)
    model.initSystem()
    t = loads.data.times
    # Between samples, and 5e-7 s before the first one (OpenSim's resampled
    # ID frames start there for this trial).
    te = np.concatenate([np.linspace(t[0], t[-1], 613), [t[0] - 5e-7]])
    mine = evaluate_loads(loads, te)
    for name, ef in forces.items():
        ref_f = np.array([[ef.getForceAtTime(x).get(k) for k in range(3)] for x in te])
        ref_p = np.array([[ef.getPointAtTime(x).get(k) for k in range(3)] for x in te])
        ref_t = np.array([[ef.getTorqueAtTime(x).get(k) for k in range(3)] for x in te])
        np.testing.assert_allclose(mine[name][0], ref_f, rtol=0, atol=FORCE_TOL_N)
        np.testing.assert_allclose(mine[name][1], ref_p, rtol=0, atol=POINT_TOL_M)
        np.testing.assert_allclose(mine[name][2], ref_t, rtol=0, atol=TORQUE_TOL_NM)


def test_opensim4_document_and_linear_data(tmp_path: Path) -> None:
    loads = read_external_loads(_synthetic(tmp_path))
    plate1, plate2 = loads.forces
    assert plate1.applied_to_body == "/bodyset/calcn_r"
    assert plate1.applied_to_body_name == "calcn_r"
    assert not plate2.enabled  # appliesForce false
    assert loads.lowpass_cutoff_for_load_kinematics == 6.0  # read, but unused (as OpenSim 4)
    te = np.array([0.0, 0.123, 0.5, 0.987, 1.0])
    out = evaluate_loads(loads, te)
    assert set(out) == {"plate1"}
    force, point, torque = out["plate1"]
    # An interpolating natural cubic spline reproduces linear data exactly.
    np.testing.assert_allclose(
        force, np.column_stack([10 + 5 * te, 700 - 100 * te, -3 * te]), atol=1e-10
    )
    np.testing.assert_allclose(point[:, 0], 0.1 + 0.2 * te, atol=1e-13)
    np.testing.assert_array_equal(torque, 0.0)  # no torque identifier


@pytest.mark.parametrize("n", [1, 2, 3])
def test_short_data_constant_or_linear(tmp_path: Path, n: int) -> None:
    loads = read_external_loads(_synthetic(tmp_path, n=n))
    force = evaluate_loads(loads, np.array([0.0, 0.25]), max_extrapolation=1.0)["plate1"][0]
    expected_y = [700.0, 700.0] if n == 1 else [700.0, 675.0]
    np.testing.assert_allclose(force[:, 1], expected_y, atol=1e-12)


def test_missing_identifier_columns_named(tmp_path: Path) -> None:
    xml = _synthetic(tmp_path, force="ground_force_v")
    with pytest.raises(DataFileError, match=r"identifier 'ground_force_v'") as exc:
        read_external_loads(xml)
    assert exc.value.path.endswith("grf.mot")
    assert "ground_force_vx" in str(exc.value)  # says what the columns should be
    with pytest.raises(DataFileError, match=r"6 columns start with the identifier 'f'"):
        read_external_loads(_synthetic(tmp_path, force="f"))


def test_bad_documents(tmp_path: Path) -> None:
    with pytest.raises(DataFileError, match="file not found"):
        read_external_loads(tmp_path / "none.xml")
    bad = tmp_path / "bad.xml"
    bad.write_text("<OpenSimDocument><ExternalLoads>")
    with pytest.raises(DataFileError, match="not well-formed XML"):
        read_external_loads(bad)
    bad.write_text("<OpenSimDocument><Model/></OpenSimDocument>")
    with pytest.raises(DataFileError, match="no <ExternalLoads>"):
        read_external_loads(bad)
    xml = _synthetic(tmp_path)
    (tmp_path / "data" / "grf.mot").unlink()
    with pytest.raises(DataFileError, match="file not found") as exc:
        read_external_loads(xml)
    assert exc.value.path == str(tmp_path / "data" / "grf.mot")


def test_times_outside_the_data_refused(tmp_path: Path) -> None:
    loads = read_external_loads(_synthetic(tmp_path))
    evaluate_loads(loads, np.array([-0.04, 1.04]))  # within half a sample (0.05 s)
    with pytest.raises(DataFileError, match=r"data cover 0(\.0)? s to 1(\.0)? s"):
        evaluate_loads(loads, np.array([0.5, 1.2]))
