"""``mrsolve scale`` on good and bad input (``tests/data/scale_parts.osim``
with a synthetic static trial; no shared data needed).

Good input: the steps shown, the model written and read back as computed.
Bad input (a setup naming a missing body, markers a measurement needs that
the model or the trial lacks, a static trial time range outside the file,
malformed setups, marker sets and models): one line on stderr naming the
file and what is wrong, exit code 2, and no output written (an earlier
file of that name is left as it was). Seeded mutations of a setup end in
one such error or in a whole model.
"""

from __future__ import annotations

import random
import warnings

import numpy as np
import pytest
from mrsolve.kinematics.scaling import scale_model
from mrsolve.models.exceptions import DataFileError, MrsolveError
from mrsolve.models.osim import read_osim
from mrsolve.viz.cli import main
from scale_data import PARTS, write_parts_setup, write_parts_trial
from test_fuzz_parsers import _mutate

OLD = "an earlier run's file\n"
# Mutated setups (test_fuzz_parsers' mutations), seeded.
FUZZ_SEED = 20261217
FUZZ_CASES = 60


@pytest.fixture()
def folder(tmp_path):
    write_parts_trial(tmp_path)
    return tmp_path


def _refused(capsys, folder, setup, *more: str) -> str:
    """Run the command, expecting the one-line refusal; returns the line."""
    out = folder / "out.osim"
    out.write_text(OLD)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a refusal, not a warning
        code = main(["scale", "--setup", str(setup), "--out", str(out), *more])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert err.startswith("mrsolve scale: error: ") and "\n" not in err, err
    assert out.read_text() == OLD
    assert not [p for p in folder.iterdir() if p.name.startswith(".out.osim")]
    return err


def test_scale_writes_the_model_it_computes(folder, capsys):
    setup = write_parts_setup(folder)
    out = folder / "subject" / "parts.osim"
    assert main(["scale", "--setup", str(setup), "--out", str(out)]) == 0
    shown = capsys.readouterr().out
    for step in ("generic model", "measurement base_size", "scaled 5 bodies", "wrote", "done in"):
        assert step in shown, shown
    written, computed = read_osim(out), scale_model(setup).model
    assert written.name == "parts_subject"
    for a, b in zip(written.bodies, computed.bodies, strict=True):
        assert a.mass == b.mass and np.array_equal(a.inertia, b.inertia)
    for a, b in zip(written.muscles, computed.muscles, strict=True):
        assert a.tendon_slack_length == b.tendon_slack_length
    assert main(["scale", "--setup", str(setup), "--out", str(out), "--quiet"]) == 0
    assert "measurement" not in capsys.readouterr().out


def test_a_manual_scale_naming_a_missing_body(folder, capsys):
    setup = write_parts_setup(folder, manual=(("femur_x", "1 1 1"),))
    err = _refused(capsys, folder, setup)
    assert str(setup) in err and "<Scale> names body 'femur_x'" in err and "its bodies:" in err


def test_a_measurement_scaling_a_missing_body(folder, capsys):
    bad = (("base_size", (("m_base", "m_tag"),), (("pelvis", "X"),)),)
    err = _refused(capsys, folder, write_parts_setup(folder, measurements=bad))
    assert "<Measurement name='base_size'> <BodyScale> names body 'pelvis'" in err


def test_a_measurement_marker_the_model_lacks(folder, capsys):
    bad = (("base_size", (("m_base", "m_nowhere"),), (("base", "X"),)),)
    err = _refused(capsys, folder, write_parts_setup(folder, measurements=bad))
    assert "marker 'm_nowhere' is not on the model" in err


def test_a_measurement_marker_the_trial_lacks(folder, capsys):
    trial = (folder / "parts_static.trc").read_text().replace("m_tag", "m_gone")
    (folder / "renamed.trc").write_text(trial)
    err = _refused(capsys, folder, write_parts_setup(folder, "renamed.trc"))
    assert "marker 'm_tag' is not in the static trial" in err and "renamed.trc" in err


def test_a_measurement_marker_missing_in_the_averaged_frames(folder, capsys):
    lines = (folder / "parts_static.trc").read_text().split("\n")
    cells = lines[8].split("\t")
    cells[2:5] = ["", "", ""]  # m_base at t = 0.02 s
    lines[8] = "\t".join(cells)
    (folder / "gap.trc").write_text("\n".join(lines))
    err = _refused(capsys, folder, write_parts_setup(folder, "gap.trc"))
    assert "'m_base' or 'm_tag' is missing at t = 0.02 s" in err


def test_a_measurement_without_marker_pairs(folder, capsys):
    bad = (("empty", (), (("base", "X"),)),)
    err = _refused(capsys, folder, write_parts_setup(folder, measurements=bad))
    assert "<Measurement name='empty'> has no marker pairs" in err


def test_measurements_without_a_marker_file(folder, capsys):
    err = _refused(capsys, folder, write_parts_setup(folder, "Unassigned"))
    assert "names no marker_file" in err


@pytest.mark.parametrize("time_range", ["2 3", "-3 -2"])
def test_a_scaler_time_range_outside_the_trial(folder, capsys, time_range):
    err = _refused(capsys, folder, write_parts_setup(folder, time_range=time_range))
    assert "lies outside the static trial" in err and "covers 0 to 0.11 s" in err


def test_a_placer_time_range_outside_the_trial(folder, capsys):
    placer = (
        "<MarkerPlacer><apply>true</apply><IKTaskSet><objects /></IKTaskSet>"
        "<marker_file>parts_static.trc</marker_file><time_range> 5 6</time_range></MarkerPlacer>"
    )
    err = _refused(capsys, folder, write_parts_setup(folder, placer=placer))
    assert "<MarkerPlacer> time_range 5 to 6 s lies outside the static trial" in err


def test_a_placer_whose_markers_are_all_missing(folder, capsys):
    # Its tasks name only markers the static trial lacks (OpenSim warns, then
    # has nothing to place the model with).
    placer = (
        "<MarkerPlacer><apply>true</apply><IKTaskSet><objects>"
        '<IKMarkerTask name="m_ghost"><apply>true</apply><weight>1</weight></IKMarkerTask>'
        "</objects></IKTaskSet><marker_file>parts_static.trc</marker_file>"
        "<time_range> 0 0.1</time_range></MarkerPlacer>"
    )
    setup = write_parts_setup(folder, placer=placer)
    out = folder / "out.osim"
    code = main(["scale", "--setup", str(setup), "--out", str(out)])
    warning, err = capsys.readouterr().err.strip().splitlines()
    assert "warning: " in warning and "m_ghost" in warning and "left out" in warning
    assert code == 2 and err.startswith("mrsolve scale: error: "), err
    assert "0 marker(s) in use (none)" in err and str(setup) in err
    assert not out.exists()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("manualScale measurements", "manualScale measurement"), "names 'measurement'"),
        (("<axes> X Y</axes>", "<axes> X W</axes>"), "<axes> names 'W'"),
        (("<markers> m_arm m_tip</markers>", "<markers> m_arm</markers>"), "names 1 marker"),
        (("<scales> 1.1 0.9 1.2</scales>", "<scales> 1.1 0.9</scales>"), "three positive"),
        (("<scales> 1.1 0.9 1.2</scales>", "<scales> 1.1 -0.9 1.2</scales>"), "three positive"),
        (("<time_range> 0 0.1</time_range>", "<time_range> 0.1 0</time_range>"), "before it"),
        (("<mass>9.0</mass>", "<mass>heavy</mass>"), "<mass> is 'heavy'; expected a number"),
        (("<apply>true</apply><scaling", "<apply>yes</apply><scaling"), "true or false"),
        (("ScaleTool", "Scaler"), "holds no <ScaleTool>"),
        (("</ScaleTool>", ""), "malformed XML"),
    ],
)
def test_a_malformed_setup(folder, capsys, change, message):
    setup = write_parts_setup(folder)
    text = setup.read_text()
    assert change[0] in text
    setup.write_text(text.replace(*change))
    err = _refused(capsys, folder, setup)
    assert str(setup) in err and message in err


def test_a_missing_setup_or_model(folder, capsys):
    err = _refused(capsys, folder, folder / "nothing.xml")
    assert "nothing.xml: file not found" in err
    err = _refused(capsys, folder, write_parts_setup(folder, model=folder / "no_model.osim"))
    assert "no_model.osim: file not found" in err


def test_a_marker_set_on_a_missing_body(folder, capsys):
    (folder / "markers.xml").write_text(
        '<?xml version="1.0" encoding="UTF-8" ?>\n<OpenSimDocument Version="30000">'
        '<MarkerSet name="extra"><objects><Marker name="m_new"><body>shin</body>'
        "<location> 0 0.1 0</location><fixed>false</fixed></Marker></objects></MarkerSet>"
        "</OpenSimDocument>\n"
    )
    err = _refused(capsys, folder, write_parts_setup(folder, marker_set="markers.xml"))
    assert "markers.xml: <Marker name='m_new'>: body 'shin' is not in the model" in err


def test_a_marker_set_adds_and_replaces_markers(folder):
    (folder / "markers.xml").write_text(
        '<?xml version="1.0" encoding="UTF-8" ?>\n<OpenSimDocument Version="30000">'
        '<MarkerSet name="extra"><objects>'
        '<Marker name="m_base"><body>arm</body><location> 0 0.1 0</location></Marker>'
        '<Marker name="m_new"><body>ground</body><location> 1 2 3</location></Marker>'
        "</objects></MarkerSet></OpenSimDocument>\n"
    )
    setup = write_parts_setup(folder, marker_set="markers.xml", manual=(), order="")
    model = scale_model(setup).model
    names = [m.name for m in model.markers]
    generic = [m.name for m in read_osim(PARTS).markers]
    assert names == [n for n in generic if n != "m_base"] + ["m_base", "m_new"]
    moved = model.markers[names.index("m_base")]
    assert moved.body == "arm" and np.array_equal(moved.location, [0, 0.1, 0])


def test_an_opensim_3_model_is_refused(folder, capsys):
    old = folder / "old.osim"
    old.write_text(
        '<?xml version="1.0" encoding="UTF-8" ?>\n<OpenSimDocument Version="30000">'
        '<Model name="old"><BodySet><objects><Body name="ground" /></objects></BodySet>'
        "</Model></OpenSimDocument>\n"
    )
    setup = write_parts_setup(folder, model=old, measurements=(), manual=(("ground", "1 1 1"),))
    err = _refused(capsys, folder, setup)
    assert "old.osim: <OpenSimDocument>: Version 30000: scaling needs an OpenSim 4" in err


def test_the_output_must_be_an_osim_file(folder, capsys):
    setup = write_parts_setup(folder)
    assert main(["scale", "--setup", str(setup), "--out", str(folder / "out.xml")]) == 2
    assert "should end in .osim" in capsys.readouterr().err


def test_markers_moving_in_the_static_trial_are_named(folder):
    lines = (folder / "parts_static.trc").read_text().split("\n")
    cells = lines[10].split("\t")
    cells[2] = str(float(cells[2]) + 5.0)  # m_base x at t = 0.04 s, +5 mm
    lines[10] = "\t".join(cells)
    (folder / "moving.trc").write_text("\n".join(lines))
    placer = (
        "<MarkerPlacer><apply>true</apply><IKTaskSet><objects /></IKTaskSet>"
        "<marker_file>moving.trc</marker_file><time_range> 0 0.1</time_range>"
        "<max_marker_movement>2</max_marker_movement></MarkerPlacer>"
    )
    setup = write_parts_setup(folder, placer=placer)
    with pytest.warns(UserWarning, match=r"marker m_base moves 5 mm between 0 and 0.1 s"):
        result = scale_model(setup)
    assert "m_base" in result.placement.moved
    assert "m_arm" not in result.placement.moved  # fixed


def test_a_static_pose_of_the_wrong_size(folder):
    placer = (
        "<MarkerPlacer><apply>true</apply><IKTaskSet><objects /></IKTaskSet>"
        "<marker_file>parts_static.trc</marker_file><time_range> 0 0.1</time_range></MarkerPlacer>"
    )
    setup = write_parts_setup(folder, placer=placer)
    with pytest.raises(DataFileError, match="static pose has 2 values; the model has 4"):
        scale_model(setup, static_pose=np.zeros(2))


def test_defaults_are_opensims(folder):
    setup = write_parts_setup(folder, mass=-1, preserve=True)
    result = scale_model(setup)
    generic = read_osim(PARTS)
    # preserve_mass_distribution without a subject mass: masses unchanged.
    assert [b.mass for b in result.model.bodies] == [b.mass for b in generic.bodies]


def test_mutated_setups_end_in_one_clear_error_or_a_model(folder):
    setup = write_parts_setup(folder)
    text = setup.read_bytes()
    rng = random.Random(FUZZ_SEED)
    outcomes = {"refused": 0, "scaled": 0}
    for _ in range(FUZZ_CASES):
        kind, data = _mutate(text, rng)
        setup.write_bytes(data)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                result = scale_model(setup)
        except MrsolveError as e:
            assert "\n" not in str(e), (kind, str(e))
            outcomes["refused"] += 1
            continue
        masses = np.array([b.mass for b in result.model.bodies])
        assert np.all(np.isfinite(masses)) and np.all(masses >= 0), kind
        outcomes["scaled"] += 1
    print(outcomes)
    assert outcomes["refused"] and outcomes["scaled"]
