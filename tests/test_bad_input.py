"""Bad input on the command line, as a user meets it.

Every case takes copies of the real gait10dof18musc files (model, IK motion,
ExternalLoads xml and its data file) in pytest's ``tmp_path``, breaks one
thing in the copy, and runs ``mrsolve`` on it: in-process through
:func:`mrsolve.viz.cli.main` with ``capsys``, and (a few cases) as the
installed ``mrsolve`` console script in a subprocess.

A refused input must give exit code 2 and exactly one line on stderr,
``mrsolve CMD: error: FILE: ...``, naming the offending file and the
element, column, body or time at fault, with no traceback; with ``--debug``
the exception propagates instead. Either way the output folder holds no
file afterwards (no result, no temporary file). Unsupported elements (a
kinematic constraint other than a coordinate coupler, a force element other
than a muscle) are refused unless ``--ignore-unsupported`` is given, and then
one warning line names what was dropped. A mesh file that cannot be found is
a warning for ``convert``. (Wrap objects and couplers themselves are read;
their own bad input is in ``test_wrap_parsing.py``.)

Cases by command:

- model (convert, geometry, id, fk): missing file, malformed XML, unknown
  joint type, unknown function type, a PathWrap naming a wrap object the
  model lacks, an enforced WeldConstraint and a PathSpring (both again with
  ``--ignore-unsupported``);
- motion (geometry, id, fk): missing file, truncated row, a column that is
  not a coordinate, NaN, ``--t0``/``--t1`` outside the motion or reversed;
- loads (id): missing xml or data file, malformed xml, unknown body, NaN,
  a renamed data column, a time range outside the load data;
- meshes (convert): a missing mesh (warning), a malformed mesh (error).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from mrsolve.models.exceptions import (
    DataFileError,
    ModelFileError,
    MrsolveError,
    UnsupportedElementError,
)
from mrsolve.models.paths import data_dir
from mrsolve.viz.cli import main


def _data() -> Path:
    try:
        return data_dir() / "gait10dof18musc"
    except DataFileError:
        return Path("/nonexistent")


GAIT = _data()
GEOMETRY = GAIT.parent / "geometry"
MODEL, IK = "subject01.osim", "subject01_walk_IK.mot"
LOADS_XML, LOADS_MOT = "subject01_walk_grf.xml", "subject01_walk_grf.mot"

pytestmark = pytest.mark.skipif(not GAIT.is_dir(), reason="shared data not found")

ALL = ("convert", "geometry", "id", "fk")
MOTION = ("geometry", "id", "fk")


@dataclass
class Case:
    """Copies of the real inputs in ``folder``; results go to ``out``."""

    folder: Path
    out: Path

    @property
    def model(self) -> Path:
        return self.folder / MODEL

    @property
    def ik(self) -> Path:
        return self.folder / IK

    @property
    def loads(self) -> Path:
        return self.folder / LOADS_XML

    @property
    def loads_data(self) -> Path:
        return self.folder / LOADS_MOT

    def argv(
        self,
        command: str,
        *extra: str,
        model: Path | None = None,
        ik: Path | None = None,
        loads: Path | None = None,
    ) -> list[str]:
        """The command line a user would type (absolute paths)."""
        model = model or self.model
        if command == "convert":
            argv = ["convert", str(model), "--out", str(self.out), "--geometry", str(GEOMETRY)]
        else:
            argv = [command, "--model", str(model), "--ik", str(ik or self.ik)]
            argv += ["--out", str(self.out)]
            if command == "id":
                argv += ["--loads", str(loads or self.loads)]
        return argv + list(extra)


@pytest.fixture
def case(tmp_path: Path) -> Case:
    folder = tmp_path / "in"
    folder.mkdir()
    # The loads xml names its data file relative to its own folder: copy both.
    for name in (MODEL, IK, LOADS_XML, LOADS_MOT):
        shutil.copy(GAIT / name, folder / name)
    return Case(folder, tmp_path / "out")


# ---- editing the copies -----------------------------------------------------------


def _replace(path: Path, old: str, new: str, *, after: str = "") -> None:
    """Replace the first `old` in `path` (the first one after `after`, if given)."""
    text = path.read_text()
    start = text.index(after) if after else 0
    k = text.index(old, start)
    path.write_text(text[:k] + new + text[k + len(old) :])


def _rename_element(path: Path, tag: str, new_tag: str, attrs: str = "") -> None:
    """Rename the first ``<tag attrs>`` element (and its closing tag)."""
    opening = f"<{tag}{' ' + attrs if attrs else ''}>"
    _replace(path, f"</{tag}>", f"</{new_tag}>", after=opening)
    _replace(path, opening, opening.replace(tag, new_tag, 1))


def _rows(path: Path) -> tuple[list[str], list[str]]:
    """A storage file's header (through the label line) and its data rows."""
    lines = path.read_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.startswith("time"))
    return lines[: k + 1], [ln for ln in lines[k + 1 :] if ln.strip()]


def _set_cell(path: Path, row: int, column: str, value: str) -> None:
    header, rows = _rows(path)
    cells = rows[row].split("\t")
    cells[header[-1].split("\t").index(column)] = value
    rows[row] = "\t".join(cells)
    path.write_text("\n".join(header + rows) + "\n")


def _keep_until(path: Path, t_end: float) -> None:
    """Cut a storage file after time `t_end` [s] (header nRows kept right)."""
    header, rows = _rows(path)
    kept = [r for r in rows if float(r.split()[0]) <= t_end + 1e-9]
    header = [f"nRows={len(kept)}" if h.startswith("nRows=") else h for h in header]
    path.write_text("\n".join(header + kept) + "\n")


# ---- running the command line -----------------------------------------------------


def _files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*") if p.is_file()) if folder.exists() else []


def _refused(
    capsys: pytest.CaptureFixture[str],
    case: Case,
    argv: list[str],
    file: Path,
    *names: str,
    error: type[MrsolveError] = MrsolveError,
) -> str:
    """Run `argv`; check the one-line refusal naming `file` and `names`, that
    ``--debug`` raises `error` instead, and that no output was left. Returns
    the error line."""
    inputs = _files(case.folder)
    rc = main(argv)
    captured = capsys.readouterr()
    assert rc == 2, captured
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    line = lines[0]
    assert line.startswith(f"mrsolve {argv[0]}: error: {file}: "), line
    for name in names:
        assert name in line, f"{name!r} not in: {line}"
    assert "Traceback" not in captured.out + captured.err
    assert _files(case.out) == []

    with pytest.raises(error) as info:
        main([*argv, "--debug"])
    assert str(info.value) == line.split(": error: ", 1)[1]
    capsys.readouterr()
    assert _files(case.out) == []
    assert _files(case.folder) == inputs  # nothing written beside the inputs either
    return line


def _accepted(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[str, list[str]]:
    """Run `argv`, expect exit 0; returns stdout and the stderr lines."""
    rc = main(argv)
    captured = capsys.readouterr()
    assert rc == 0, captured
    assert "Traceback" not in captured.out + captured.err
    return captured.out, captured.err.splitlines()


def _results(command: str, out: Path) -> set[str]:
    names = {p.name for p in _files(out)}
    assert not any(n.startswith(".") or n.endswith(".tmp") for n in names), names
    return names


EXPECTED = {
    "convert": {"walk_subject01.urdf", "walk_subject01.muscles.json"},
    "geometry": {"muscle_tendon_length.sto", "muscle_tendon_velocity.sto"},
    "id": {"inverse_dynamics.sto"},
    "fk": {"body_origins.sto", "body_rotations.sto"},
}


# ---- the model ----------------------------------------------------------------------

WRAP = (
    '<objects><PathWrap name="hamstrings_r_femur_wrap"><wrap_object>femur_cyl_r'
    "</wrap_object><method>hybrid</method></PathWrap></objects>"
)
CONSTRAINT = (
    '<objects><WeldConstraint name="weld"><isEnforced>true</isEnforced>'
    "<socket_frame1>/bodyset/femur_r</socket_frame1><socket_frame2>/bodyset/tibia_r"
    "</socket_frame2></WeldConstraint></objects>"
)
SPRING = (
    '<PathSpring name="band"><GeometryPath name="path"><PathPointSet><objects>'
    '<PathPoint name="a"><socket_parent_frame>/bodyset/pelvis</socket_parent_frame>'
    "<location>0 0 0</location></PathPoint>"
    '<PathPoint name="b"><socket_parent_frame>/bodyset/femur_r</socket_parent_frame>'
    "<location>0 -0.2 0</location></PathPoint></objects></PathPointSet></GeometryPath>"
    "<resting_length>0.3</resting_length><stiffness>100</stiffness></PathSpring>"
)


def _missing_model(c: Case) -> Path:
    return c.folder / "no_such_model.osim"


def _truncated_model(c: Case) -> Path:
    text = c.model.read_text()
    c.model.write_text(text[: len(text) // 2])
    return c.model


def _unknown_joint(c: Case) -> Path:
    _rename_element(c.model, "CustomJoint", "EllipsoidJoint", 'name="knee_r"')
    return c.model


def _unknown_function(c: Case) -> Path:
    _rename_element(c.model, "SimmSpline", "FooSpline")  # the first is knee_r's
    return c.model


def _wrap_object(c: Case) -> Path:
    _replace(c.model, "<objects />", WRAP, after="<PathWrapSet>")  # hamstrings_r's
    return c.model


def _constraint(c: Case) -> Path:
    _replace(c.model, "<objects />", CONSTRAINT, after='<ConstraintSet name="constraintset">')
    return c.model


def _path_spring(c: Case) -> Path:
    _replace(c.model, "<objects>", "<objects>" + SPRING, after='<ForceSet name="forceset">')
    return c.model


MODEL_CASES: dict[str, tuple[Callable[[Case], Path], tuple[str, ...], type[MrsolveError]]] = {
    "missing": (_missing_model, ("file not found",), ModelFileError),
    "malformed_xml": (_truncated_model, ("malformed XML", "line"), ModelFileError),
    "unknown_joint": (
        _unknown_joint,
        ("<EllipsoidJoint name='knee_r'>", "unsupported joint type", "CustomJoint"),
        ModelFileError,
    ),
    "unknown_function": (
        _unknown_function,
        ("<FooSpline>", "joint knee_r", "unsupported function type", "SimmSpline"),
        ModelFileError,
    ),
    "missing_wrap_object": (
        _wrap_object,
        (
            "<PathWrap name='hamstrings_r_femur_wrap'>",
            "muscle hamstrings_r",
            "wrap object 'femur_cyl_r' is not in the model",
        ),
        ModelFileError,
    ),
    "constraint": (
        _constraint,
        ("<WeldConstraint name='weld'>", "ConstraintSet", "--ignore-unsupported"),
        UnsupportedElementError,
    ),
    "path_spring": (
        _path_spring,
        ("<PathSpring name='band'>", "ForceSet", "--ignore-unsupported"),
        UnsupportedElementError,
    ),
}


@pytest.mark.parametrize("command", ALL)
@pytest.mark.parametrize("what", MODEL_CASES)
def test_bad_model(capsys, case: Case, what: str, command: str) -> None:
    breaker, names, error = MODEL_CASES[what]
    model = breaker(case)
    _refused(capsys, case, case.argv(command, model=model), model, *names, error=error)


@pytest.mark.parametrize("command", ALL)
@pytest.mark.parametrize(
    "what, element",
    [
        ("constraint", "<WeldConstraint name='weld'> in ConstraintSet"),
        ("path_spring", "<PathSpring name='band'> in ForceSet"),
    ],
    ids=["constraint", "path_spring"],
)
def test_unsupported_ignored_with_a_warning(
    capsys, case: Case, what: str, element: str, command: str
) -> None:
    model = MODEL_CASES[what][0](case)
    _, err = _accepted(capsys, case.argv(command, "--ignore-unsupported", model=model))
    assert len(err) == 1, err
    assert err[0].startswith(f"warning: {model}: ignored {element}: "), err
    assert EXPECTED[command] <= _results(command, case.out)
    if command == "convert":
        doc = json.loads((case.out / "walk_subject01.muscles.json").read_text())
        assert doc["ignored"] == [element]


# ---- the motion ---------------------------------------------------------------------


def test_missing_motion(capsys, case: Case) -> None:
    ik = case.folder / "no_such_ik.mot"
    for command in MOTION:
        _refused(capsys, case, case.argv(command, ik=ik), ik, "file not found", error=DataFileError)


def test_truncated_motion(capsys, case: Case) -> None:
    text = case.ik.read_text()
    case.ik.write_text(text[: text.rindex("\t")])  # the last row loses its last cell
    for command in MOTION:
        _refused(
            capsys,
            case,
            case.argv(command),
            case.ik,
            "line",
            "10 cells; expected 11",
            error=DataFileError,
        )


def test_column_not_a_coordinate(capsys, case: Case) -> None:
    _replace(case.ik, "\tknee_angle_r\t", "\tknee_angle_x\t")
    for command in MOTION:
        _refused(
            capsys,
            case,
            case.argv(command),
            case.ik,
            "knee_angle_x",
            "not coordinates of model 'walk_subject01', and its coordinates knee_angle_r "
            "are not in the file",
            error=DataFileError,
        )


def test_nan_in_motion(capsys, case: Case) -> None:
    _set_cell(case.ik, 60, "knee_angle_r", "NaN")  # at t = 1 s
    for command in MOTION:
        _refused(
            capsys,
            case,
            case.argv(command),
            case.ik,
            "column 'knee_angle_r'",
            "NaN",
            error=DataFileError,
        )


@pytest.mark.parametrize(
    "times, names",
    [
        (("--t0", "1", "--t1", "4.5"), ("4.5 s", "covers 0.0 s to 2.5 s")),
        (("--t0", "-0.5"), ("-0.5 s", "covers 0.0 s to 2.5 s")),
        (("--t0", "2", "--t1", "1"), ("t1 (--t1) 1.0 s is before t0 (--t0) 2.0 s",)),
    ],
    ids=["after", "before", "reversed"],
)
@pytest.mark.parametrize("command", MOTION)
def test_time_range_outside_motion(capsys, case: Case, command: str, times, names) -> None:
    _refused(capsys, case, case.argv(command, *times), case.ik, *names, error=DataFileError)


# ---- the external loads (id) ----------------------------------------------------------


def test_missing_loads(capsys, case: Case) -> None:
    xml = case.folder / "no_such_grf.xml"
    _refused(capsys, case, case.argv("id", loads=xml), xml, "file not found", error=DataFileError)


def test_missing_loads_data_file(capsys, case: Case) -> None:
    case.loads_data.unlink()
    _refused(capsys, case, case.argv("id"), case.loads_data, "file not found", error=DataFileError)


def test_malformed_loads_xml(capsys, case: Case) -> None:
    text = case.loads.read_text()
    case.loads.write_text(text[: len(text) // 2])
    _refused(
        capsys,
        case,
        case.argv("id"),
        case.loads,
        "not well-formed XML",
        "line",
        error=DataFileError,
    )


def test_loads_name_a_body_the_model_lacks(capsys, case: Case) -> None:
    _replace(case.loads, "<applied_to_body>calcn_r<", "<applied_to_body>calcn_x<")
    _refused(
        capsys,
        case,
        case.argv("id"),
        case.loads,
        "ExternalForce 'right'",
        "body 'calcn_x'",
        "model 'walk_subject01' lacks",
        "calcn_r",
        error=DataFileError,
    )


def test_nan_in_loads_data(capsys, case: Case) -> None:
    _set_cell(case.loads_data, 600, "ground_force_vy", "NaN")  # at t = 1 s
    _refused(
        capsys,
        case,
        case.argv("id"),
        case.loads_data,
        "column 'ground_force_vy'",
        "NaN",
        error=DataFileError,
    )


def test_loads_data_column_renamed(capsys, case: Case) -> None:
    _replace(case.loads_data, "\tground_force_vx\t", "\tground_force_wx\t")
    _refused(
        capsys,
        case,
        case.argv("id"),
        case.loads_data,
        "identifier 'ground_force_v'",
        "ground_force_vy",
        error=DataFileError,
    )


@pytest.mark.parametrize(
    "times, names",
    [((), ("to 2.5 s", "cover 0 s to 1.5 s")), (("--t1", "2"), ("to 2 s", "to 1.5 s"))],
    ids=["whole_motion", "t1"],
)
def test_time_range_outside_loads(capsys, case: Case, times, names) -> None:
    _keep_until(case.loads_data, 1.5)
    _refused(
        capsys,
        case,
        case.argv("id", *times),
        case.loads_data,
        *names,
        "inside the load data",
        error=DataFileError,
    )
    # The same shortened loads serve a time range inside them.
    _accepted(capsys, case.argv("id", "--t0", "0.5", "--t1", "1.4"))
    assert _results("id", case.out) == EXPECTED["id"]


# ---- meshes (convert) -----------------------------------------------------------------


def test_missing_mesh_is_a_warning(capsys, case: Case) -> None:
    _replace(case.model, "<mesh_file>tibia_r.vtp<", "<mesh_file>no_such_tibia.vtp<")
    out, err = _accepted(capsys, case.argv("convert"))
    assert len(err) == 1, err
    assert err[0].startswith(f"warning: {case.model}: 1 mesh file(s) not found (no_such_tibia.vtp)")
    assert "1 mesh files not found" in out
    names = _results("convert", case.out)
    assert EXPECTED["convert"] <= names
    assert len([n for n in names if n.endswith(".stl")]) == 18
    urdf = (case.out / "walk_subject01.urdf").read_text()
    assert "no_such_tibia" not in urdf and "tibia_r.stl" not in urdf


def test_malformed_mesh_leaves_no_partial_conversion(capsys, case: Case) -> None:
    geometry = case.folder / "geometry"
    geometry.mkdir()
    text = (GEOMETRY / "tibia_r.vtp").read_text()
    (geometry / "tibia_r.vtp").write_text(text[: len(text) // 2])
    argv = ["convert", str(case.model), "--out", str(case.out)]
    argv += ["--geometry", str(geometry), "--geometry", str(GEOMETRY)]
    _refused(capsys, case, argv, geometry / "tibia_r.vtp", "malformed VTP", error=ModelFileError)


# ---- the console script, in a subprocess ------------------------------------------------


def _script() -> str:
    beside_python = shutil.which("mrsolve", path=str(Path(sys.executable).parent))
    found = beside_python or shutil.which("mrsolve")
    if found is None:
        pytest.skip("the mrsolve console script is not installed")
    return found


def _run(cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [_script(), *args], cwd=cwd, capture_output=True, text=True, timeout=300, check=False
    )


def test_console_script_one_line_and_exit_code(case: Case) -> None:
    _truncated_model(case)
    cwd = case.folder.parent  # relative paths, as typed
    r = _run(cwd, "convert", f"in/{MODEL}", "--out", "out")
    assert r.returncode == 2, r
    assert r.stderr.splitlines() == [r.stderr.strip()]
    assert r.stderr.startswith(f"mrsolve convert: error: in/{MODEL}: malformed XML")
    assert "Traceback" not in r.stdout + r.stderr
    assert _files(case.out) == []


def test_console_script_debug_shows_the_traceback(case: Case) -> None:
    _replace(case.loads, "<applied_to_body>calcn_r<", "<applied_to_body>calcn_x<")
    cwd = case.folder.parent
    args = ["id", "--model", f"in/{MODEL}", "--ik", f"in/{IK}", "--loads", f"in/{LOADS_XML}"]
    r = _run(cwd, *args, "--out", "out", "--debug")
    assert r.returncode == 1, r
    assert "Traceback" in r.stderr
    assert "DataFileError: in/subject01_walk_grf.xml: ExternalForce 'right'" in r.stderr
    assert _files(case.out) == []


def test_console_script_ignore_unsupported_warns(case: Case) -> None:
    _constraint(case)
    cwd = case.folder.parent
    r = _run(
        cwd,
        "fk",
        "--model",
        f"in/{MODEL}",
        "--ik",
        f"in/{IK}",
        "--out",
        "out",
        "--ignore-unsupported",
    )
    assert r.returncode == 0, r
    assert r.stderr.splitlines() == [
        f"warning: in/{MODEL}: ignored <WeldConstraint name='weld'> in ConstraintSet: "
        "kinematic constraints are not modeled"
    ]
    assert _results("fk", case.out) == EXPECTED["fk"]
