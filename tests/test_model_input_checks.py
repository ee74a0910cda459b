"""The `.osim` reader's checks of values, names and flags, and the checks of
the files and folders the models layer's commands are given.

Each case edits one element of a copy of a shared model (gait10dof18musc,
arm26 for wrap objects, Rajagopal2016 for coordinate couplers) and expects
one :class:`ModelFileError` naming the file, the element (muscle, body,
wrap object, constraint) and what would be right; on the command line,
exit code 2, one line and no output folder. The values valid models hold
(``TRUE``, ``0``, a pennation just below pi/2) are still read.
"""

from __future__ import annotations

import json
import math
import re
import shutil
from pathlib import Path

import pytest
from mrsolve.models.conversion_reader import read_conversion
from mrsolve.models.convert import convert
from mrsolve.models.exceptions import DataFileError, ModelFileError
from mrsolve.models.files import read_xml_part
from mrsolve.models.osim import read_osim
from mrsolve.muscles.parameters import MuscleParameters
from mrsolve.viz.cli import main
from shared_data import DATA, needs_data

GAIT = DATA / "gait10dof18musc" / "subject01.osim"
ARM = DATA / "arm26" / "arm26.osim"
RAJAGOPAL = DATA / "rajagopal2016" / "Rajagopal2016.osim"
MUSCLE = '<Millard2012EquilibriumMuscle name="hamstrings_r">'

pytestmark = needs_data


def _edited(tmp_path: Path, source: Path, old: str, new: str, *, after: str = "") -> Path:
    """A copy of `source` with the first match of the regular expression
    `old` (the first after the text `after`) replaced by `new`."""
    text = source.read_text()
    start = text.index(after) if after else 0
    match = re.compile(old).search(text, start)
    assert match, f"{old!r} not in {source}"
    out = tmp_path / source.name
    out.write_text(text[: match.start()] + new + text[match.end() :])
    return out


def _muscle_property(tmp_path: Path, tag: str, value: str) -> Path:
    return _edited(
        tmp_path, GAIT, rf"<{tag}>[^<]*</{tag}>", f"<{tag}>{value}</{tag}>", after=MUSCLE
    )


def _refused(path: Path, *names: str) -> str:
    """read_osim(path) raises one line naming the file and `names`."""
    with pytest.raises(ModelFileError) as info:
        read_osim(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: "), message
    problem = message[len(f"{path}: ") :]  # the test's folder may hold the words too
    for name in names:
        assert name in problem, f"{name!r} not in: {message}"
    return message


def _cli_refused(capsys, argv: list[str], *names: str, out: Path) -> str:
    """`argv` exits 2 with one line naming `names` and writes nothing."""
    rc = main(argv)
    err = capsys.readouterr().err.splitlines()
    assert rc == 2
    assert len(err) == 1, err
    assert err[0].startswith(f"mrsolve {argv[0]}: error: "), err[0]
    for name in names:
        assert name in err[0], f"{name!r} not in: {err[0]}"
    assert not out.exists()
    return err[0]


# ---- muscle parameters ---------------------------------------------------------------


@pytest.mark.parametrize(
    "tag",
    [
        "max_isometric_force",
        "optimal_fiber_length",
        "tendon_slack_length",
        "pennation_angle_at_optimal",
        "max_contraction_velocity",
        "activation_time_constant",
        "deactivation_time_constant",
    ],
)
@pytest.mark.parametrize("value", ["inf", "-Infinity", "nan"])
def test_non_finite_muscle_parameters_are_refused(tmp_path: Path, tag: str, value: str) -> None:
    path = _muscle_property(tmp_path, tag, value)
    _refused(path, "<Millard2012EquilibriumMuscle name='hamstrings_r'>", f"<{tag}>", "finite")


@pytest.mark.parametrize(
    ("tag", "value", "expected"),
    [
        ("max_contraction_velocity", "0", "> 0"),
        ("max_contraction_velocity", "-10", "> 0"),
        ("pennation_angle_at_optimal", "1.6", "[0, pi/2)"),
        ("pennation_angle_at_optimal", repr(math.pi / 2), "[0, pi/2)"),
        ("pennation_angle_at_optimal", "-0.1", "[0, pi/2)"),
        ("optimal_fiber_length", "0", "> 0"),
        ("activation_time_constant", "0", "> 0"),
    ],
)
def test_muscle_parameters_solve_refuses_are_refused_at_reading(
    tmp_path: Path, tag: str, value: str, expected: str
) -> None:
    path = _muscle_property(tmp_path, tag, value)
    _refused(path, "<Millard2012EquilibriumMuscle name='hamstrings_r'>", f"<{tag}>", expected)


def test_muscle_parameters_solve_accepts_are_read(tmp_path: Path) -> None:
    path = _muscle_property(tmp_path, "pennation_angle_at_optimal", "1.5")
    model = read_osim(path)
    assert model.muscle("hamstrings_r").pennation_angle_at_optimal == 1.5
    MuscleParameters.from_model(model)  # what is read is what solve takes


@pytest.mark.parametrize("model", [GAIT, ARM, RAJAGOPAL], ids=lambda p: p.stem)
def test_shared_models_muscles_are_solvable(model: Path) -> None:
    MuscleParameters.from_model(read_osim(model), time_constants="model")


def test_muscle_file_with_infinity_is_refused(tmp_path: Path) -> None:
    conversion = convert(read_osim(ARM), tmp_path / "conv")
    doc = json.loads(conversion.muscles.read_text())
    doc["muscles"][0]["optimal_fiber_length"] = math.inf
    conversion.muscles.write_text(json.dumps(doc))
    with pytest.raises(
        ModelFileError, match=r"<optimal_fiber_length> is inf; expected a finite number > 0"
    ):
        read_conversion(conversion.urdf, conversion.muscles)


# ---- names that appear twice ----------------------------------------------------------


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        (
            '<Millard2012EquilibriumMuscle name="bifemsh_r">',
            '<Millard2012EquilibriumMuscle name="hamstrings_r">',
            "muscle name 'hamstrings_r' appears twice in <ForceSet>",
        ),
        ('<Body name="toes_l">', '<Body name="toes_r">', "body name 'toes_r' appears twice"),
        ('<Body name="pelvis">', '<Body name="ground">', "body name 'ground' appears twice"),
        (
            '<Coordinate name="knee_angle_l">',
            '<Coordinate name="knee_angle_r">',
            "coordinate name 'knee_angle_r' appears twice",
        ),
        ('<CustomJoint name="knee_l">', '<CustomJoint name="knee_r">', "joint name 'knee_r'"),
    ],
    ids=["muscle", "body", "ground", "coordinate", "joint"],
)
def test_names_that_appear_twice_are_refused(
    tmp_path: Path, old: str, new: str, expected: str
) -> None:
    _refused(_edited(tmp_path, GAIT, re.escape(old), new), expected)


def test_names_that_appear_twice_in_an_opensim_3_model_are_refused(tmp_path: Path) -> None:
    source = DATA / "emg_walking" / "ScaledModel.osim"
    path = _edited(tmp_path, source, '<Body name="pelvis">', '<Body name="ground">')
    _refused(path, "body name 'ground' appears twice in <BodySet>")


# ---- flags ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("source", "tag", "after", "element"),
    [
        (GAIT, "appliesForce", MUSCLE, "<Millard2012EquilibriumMuscle name='hamstrings_r'>"),
        (GAIT, "locked", '<Coordinate name="pelvis_tilt">', "<Coordinate name='pelvis_tilt'>"),
        (GAIT, "clamped", '<Coordinate name="pelvis_tilt">', "<Coordinate name='pelvis_tilt'>"),
        (ARM, "active", '<WrapCylinder name="TRI">', "<WrapCylinder name='TRI'>"),
        (RAJAGOPAL, "isEnforced", "<CoordinateCouplerConstraint", "<CoordinateCouplerConstraint"),
    ],
    ids=["appliesForce", "locked", "clamped", "active", "isEnforced"],
)
@pytest.mark.parametrize("value", ["yes please", "nope", "2", "t"])
def test_malformed_flags_are_refused(
    tmp_path: Path, source: Path, tag: str, after: str, element: str, value: str
) -> None:
    path = _edited(
        tmp_path, source, rf"<{tag}>[^<]*</{tag}>", f"<{tag}>{value}</{tag}>", after=after
    )
    _refused(path, element, f"<{tag}> is {value!r}; expected true or false")


@pytest.mark.parametrize(
    ("value", "locked"), [("TRUE", True), (" True ", True), ("1", True), ("0", False), ("", False)]
)
def test_flags_read_as_opensim_reads_them(tmp_path: Path, value: str, locked: bool) -> None:
    after = '<Coordinate name="pelvis_tilt">'
    path = _edited(
        tmp_path, GAIT, r"<locked>[^<]*</locked>", f"<locked>{value}</locked>", after=after
    )
    assert read_osim(path).coordinate("pelvis_tilt").locked is locked


def test_inactive_wrap_object_is_read(tmp_path: Path) -> None:
    after = '<WrapCylinder name="TRI">'
    path = _edited(tmp_path, ARM, r"<active>[^<]*</active>", "<active>FALSE</active>", after=after)
    wraps = {w.name: w for w in read_osim(path).wrap_objects}
    assert not wraps["TRI"].active


# ---- coordinate couplers -------------------------------------------------------------


def _coupler_scale_factor(tmp_path: Path, value: str) -> Path:
    tag = "scale_factor"
    after = "<CoordinateCouplerConstraint"
    return _edited(
        tmp_path, RAJAGOPAL, rf"<{tag}>[^<]*</{tag}>", f"<{tag}>{value}</{tag}>", after=after
    )


@pytest.mark.parametrize("value", ["0", "-0.0", "inf", "nan"])
def test_coupler_scale_factor_must_be_nonzero_and_finite(tmp_path: Path, value: str) -> None:
    path = _coupler_scale_factor(tmp_path, value)
    _refused(path, "<CoordinateCouplerConstraint name=", "<scale_factor>")


def test_coupler_scale_factor_is_read(tmp_path: Path) -> None:
    path = _coupler_scale_factor(tmp_path, "-2")
    assert -2.0 in {k.scale_factor for k in read_osim(path).couplers}


# ---- files and folders ---------------------------------------------------------------


def test_folder_for_a_model_file_is_named_a_folder(tmp_path: Path) -> None:
    message = _refused(tmp_path, "is a folder, not a file (expected an OpenSim model .osim)")
    assert "not found" not in message
    with pytest.raises(ModelFileError, match="file not found"):
        read_osim(tmp_path / "none.osim")
    with pytest.raises(DataFileError, match=r"is a folder, not a file \(expected a setup\)"):
        read_xml_part(tmp_path, "InverseKinematicsTool", "a setup")


def test_folder_for_a_muscle_file_is_named_a_folder(tmp_path: Path) -> None:
    conversion = convert(read_osim(ARM), tmp_path / "conv")
    with pytest.raises(ModelFileError, match="is a folder, not a file"):
        read_conversion(conversion.urdf, tmp_path)
    with pytest.raises(ModelFileError, match="is a folder, not a file"):
        read_conversion(tmp_path, conversion.muscles)


@pytest.mark.parametrize("command", ["convert", "ik"])
def test_cli_folder_for_a_model_file(capsys, tmp_path: Path, command: str) -> None:
    out = tmp_path / "out"
    if command == "convert":
        argv = ["convert", str(DATA), "--out", str(out)]
    else:
        trc = DATA / "gait10dof18musc" / "subject01_walk.trc"
        argv = ["ik", "--model", str(DATA), "--markers", str(trc), "--out", str(out)]
    _cli_refused(capsys, argv, f"{DATA}: is a folder, not a file", out=out)


@pytest.mark.parametrize("kind", ["missing", "file"])
def test_cli_convert_refuses_a_geometry_folder_it_cannot_search(
    capsys, tmp_path: Path, kind: str
) -> None:
    geometry = tmp_path / "nonexist"
    if kind == "file":
        geometry.write_text("not a folder")
    out = tmp_path / "out"
    argv = ["convert", str(GAIT), "--out", str(out), "--geometry", str(geometry)]
    expected = "no such folder" if kind == "missing" else "is a file, not a folder"
    line = _cli_refused(capsys, argv, f"--geometry {geometry}: {expected}", out=out)
    assert "mesh" in line


@pytest.mark.parametrize(
    "edit",
    [
        ("optimal_fiber_length", "inf"),
        ("max_contraction_velocity", "0"),
        ("pennation_angle_at_optimal", "1.6"),
        ("appliesForce", "yes please"),
    ],
    ids=lambda e: e[0],
)
def test_cli_convert_refuses_bad_muscle(capsys, tmp_path: Path, edit: tuple[str, str]) -> None:
    path = _muscle_property(tmp_path, *edit)
    out = tmp_path / "out"
    line = _cli_refused(capsys, ["convert", str(path), "--out", str(out)], "hamstrings_r", out=out)
    assert line.startswith(f"mrsolve convert: error: {path}: "), line


def test_cli_convert_still_converts_with_a_geometry_folder(capsys, tmp_path: Path) -> None:
    geometry = tmp_path / "meshes_elsewhere"
    shutil.copytree(DATA / "geometry", geometry)
    out = tmp_path / "out"
    assert main(["convert", str(GAIT), "--out", str(out), "--geometry", str(geometry)]) == 0
    assert "mesh files not found" not in capsys.readouterr().out


@pytest.mark.parametrize(
    ("tag", "message"),
    [
        ("FooMuscle", "muscle type FooMuscle is not one mrsolve reads; it reads Millard2012"),
        ("Millard2012EquilibriumMuscl", "Millard2012EquilibriumMuscl is no force element"),
        ("ClutchedPathSpring", "passive force elements change inverse dynamics"),
    ],
)
def test_force_elements_it_does_not_know(tmp_path, tag, message):
    # A muscle of another type (or a misspelt one) was solved as a Hill muscle
    # or silently left out; a spring of the exoskeleton kind silently ignored.
    element = re.compile(
        r'<Millard2012EquilibriumMuscle name="soleus_r">(.*?)</Millard2012EquilibriumMuscle>',
        re.DOTALL,
    )
    text, n = element.subn(rf'<{tag} name="soleus_r">\1</{tag}>', GAIT.read_text())
    assert n == 1
    path = tmp_path / GAIT.name
    path.write_text(text)
    _refused(path, "soleus_r", message)
