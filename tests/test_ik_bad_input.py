"""Bad input to inverse kinematics: each refused with one
:class:`DataFileError` line naming the file and what is wrong, or (markers a
setup names that the .trc lacks) a warning, as OpenSim goes on."""

from __future__ import annotations

import numpy as np
import pytest
from ik_data import LEG, leg_motion, model_markers, write_setup, write_trc
from mrsolve.kinematics.ik_setup import read_ik_setup
from mrsolve.kinematics.inverse_kinematics import inverse_kinematics
from mrsolve.models.exceptions import DataFileError
from mrsolve.models.osim import read_osim


@pytest.fixture(scope="module")
def leg():
    return read_osim(LEG)


@pytest.fixture(scope="module")
def motion(leg):
    times, q = leg_motion(leg, n=11)
    return times, [m.name for m in leg.markers], model_markers(leg, q)


@pytest.fixture()
def trc(motion, tmp_path):
    return write_trc(tmp_path / "markers.trc", *motion)


def _refused(match: str, call, *args, **kwargs) -> DataFileError:
    with pytest.raises(DataFileError, match=match) as info:
        call(*args, **kwargs)
    assert "\n" not in str(info.value)
    return info.value


def _edit(path, line: int, old: str, new: str):
    lines = path.read_text().split("\n")
    assert old in lines[line]
    lines[line] = lines[line].replace(old, new)
    path.write_text("\n".join(lines))
    return path


# ---- the .trc --------------------------------------------------------------------------


def test_header_naming_more_markers_than_the_columns(leg, trc):
    _edit(trc, 2, "\t10\tmm", "\t11\tmm")
    err = _refused("names 10 markers but NumMarkers is 11", inverse_kinematics, leg, trc)
    assert err.path == str(trc)


def test_rows_longer_than_the_header_allows(leg, trc):
    lines = trc.read_text().split("\n")
    lines[8] += "\t1.0\t2.0\t3.0"
    trc.write_text("\n".join(lines))
    _refused(r"line 9: 35 cells; expected at most 32", inverse_kinematics, leg, trc)


def test_unknown_units(leg, trc):
    _edit(trc, 2, "\tmm\t", "\tinch\t")
    _refused("Units 'inch' not known", inverse_kinematics, leg, trc)


def test_units_are_honoured(leg, motion, tmp_path):
    times, names, positions = motion
    mm = inverse_kinematics(leg, write_trc(tmp_path / "mm.trc", times, names, positions))
    m = inverse_kinematics(
        leg, write_trc(tmp_path / "m.trc", times, names, positions, units="m", scale=1.0)
    )
    # Both files hold 9 decimals: 1e-9 m in metres, 1e-12 m in millimetres.
    assert np.abs(mm.q - m.q).max() < 1e-7


def test_too_many_missing_markers_in_a_frame(leg, motion, tmp_path):
    times, names, positions = motion
    positions = positions.copy()
    positions[4, :9] = np.nan  # 1 marker left (3 numbers) for 6 free coordinates
    path = write_trc(tmp_path / "gaps.trc", times, names, positions)
    _refused(r"at t = 0.08 s .* only 1 of the 10 markers", inverse_kinematics, leg, path)


def test_nan_written_as_text_is_a_gap(leg, motion, tmp_path):
    times, names, positions = motion
    path = write_trc(tmp_path / "nan.trc", times, names, positions)
    lines = path.read_text().split("\n")
    cells = lines[7].split("\t")
    cells[2:5] = ["NaN"] * 3
    lines[7] = "\t".join(cells)
    path.write_text("\n".join(lines))
    result = inverse_kinematics(leg, path)
    assert result.squared_errors[1, 0] == 0.0 and result.converged.all()


# ---- the time range ------------------------------------------------------------------------


COVERS = "the trial, which covers 0 s to 0.2 s"


@pytest.mark.parametrize(
    "t0, t1, what",
    [
        (-0.5, 0.1, f"time range -0.5 s to 0.1 s reaches beyond {COVERS}"),
        (0.0, 0.5, f"time range 0 s to 0.5 s reaches beyond {COVERS}"),
        (0.3, 0.1, "starts at 0.3 s, after"),
        (0.15, 0.1, r"ends \(0.1 s\) before it starts \(0.15 s\)"),
        (0.5, None, f"time range starts at 0.5 s, after {COVERS}"),
        (None, -1.0, f"time range ends at -1 s, before {COVERS}"),
        (float("nan"), None, "is not two times"),
    ],
)
def test_time_range_outside_the_trial(leg, trc, t0, t1, what):
    _refused(what, inverse_kinematics, leg, trc, t0=t0, t1=t1)


def test_setup_time_range_outside_the_trial(leg, trc, tmp_path):
    setup = write_setup(tmp_path / "s.xml", {"SACR": 1}, time_range=(0, 3))
    error = _refused("reaches beyond the trial", inverse_kinematics, leg, trc, setup)
    assert f"(the time_range of {setup})" in str(error)


# ---- the setup --------------------------------------------------------------------------


def test_markers_the_trc_lacks_are_left_out_with_a_warning(leg, trc, tmp_path):
    weights = {m.name: 1.0 for m in leg.markers}
    weights["R.Ghost"] = 2.0
    with pytest.warns(UserWarning, match="R.Ghost"):
        result = inverse_kinematics(leg, trc, write_setup(tmp_path / "s.xml", weights))
    assert "R.Ghost" not in result.marker_names and len(result.marker_names) == 10


def test_too_few_markers_left(leg, trc, tmp_path):
    setup = write_setup(tmp_path / "s.xml", {"SACR": 1.0, "R.Ghost": 1.0})
    with pytest.warns(UserWarning, match="R.Ghost"):
        _refused(
            "1 marker.* cannot determine the model's 6 free", inverse_kinematics, leg, trc, setup
        )


def test_no_marker_left(leg, trc, tmp_path):
    # Every marker task names a marker the .trc lacks: no marker in use at all.
    setup = write_setup(tmp_path / "s.xml", {"R.Ghost": 1.0, "L.Ghost": 1.0})
    with pytest.warns(UserWarning, match="R.Ghost, L.Ghost"):
        _refused(
            "0 marker.*in use \\(none\\).* cannot determine", inverse_kinematics, leg, trc, setup
        )


def test_a_marker_missing_in_every_frame_is_named(leg, motion, tmp_path):
    times, names, positions = motion
    positions = positions.copy()
    positions[:, names.index("PATELLA")] = np.nan
    path = write_trc(tmp_path / "gap.trc", times, names, positions)
    with pytest.warns(UserWarning, match="PATELLA have no position in any frame from 0 to 0.2 s"):
        result = inverse_kinematics(leg, path)
    assert result.converged.all()


def test_a_missing_coordinate_file(leg, trc, tmp_path):
    # OpenSim reads a named coordinate_file even when no task takes values from it.
    weights = {m.name: 1.0 for m in leg.markers}
    extra = "<coordinate_file>nowhere.mot</coordinate_file>"
    setup = write_setup(tmp_path / "s.xml", weights, extra=extra)
    _refused("nowhere.mot: file not found", inverse_kinematics, leg, trc, setup)


def test_coordinate_task_on_an_unknown_coordinate(leg, trc, tmp_path):
    setup = write_setup(
        tmp_path / "s.xml",
        {m.name: 1.0 for m in leg.markers},
        [{"name": "elbow_flex", "weight": 1, "value_type": "default_value"}],
    )
    err = _refused(
        "IKCoordinateTask 'elbow_flex': model 'ik_leg' has no such",
        inverse_kinematics,
        leg,
        trc,
        setup,
    )
    assert err.path == str(setup)


def test_from_file_without_a_coordinate_file(leg, trc, tmp_path):
    setup = write_setup(
        tmp_path / "s.xml",
        {m.name: 1.0 for m in leg.markers},
        [{"name": "hip_flexion", "weight": 1, "value_type": "from_file"}],
    )
    _refused("names no coordinate_file", inverse_kinematics, leg, trc, setup)


def test_finite_constraint_weight(leg, trc, tmp_path):
    setup = write_setup(
        tmp_path / "s.xml",
        {m.name: 1.0 for m in leg.markers},
        extra="<constraint_weight>20</constraint_weight>",
    )
    _refused("constraint_weight 20: only Inf", inverse_kinematics, leg, trc, setup)


@pytest.mark.parametrize(
    "body, match",
    [
        ("<InverseKinematicsTool><IKTaskSet>", "malformed XML"),
        ("<ScaleTool />", "holds no <InverseKinematicsTool>"),
        (
            "<InverseKinematicsTool><IKTaskSet><objects><IKMarkerTask name='a'><weight>-1"
            "</weight></IKMarkerTask></objects></IKTaskSet></InverseKinematicsTool>",
            r"<IKMarkerTask name='a'>: <weight> is -1.0; expected a finite number >= 0",
        ),
        (
            "<InverseKinematicsTool><IKTaskSet><objects><IKCoordinateTask name='a'>"
            "<value_type>spline</value_type></IKCoordinateTask></objects></IKTaskSet>"
            "</InverseKinematicsTool>",
            "<value_type> is 'spline'; expected one of default_value, manual_value, from_file",
        ),
        (
            "<InverseKinematicsTool><time_range>0 1 2</time_range></InverseKinematicsTool>",
            "<time_range> is '0 1 2'; expected two numbers",
        ),
        (
            "<InverseKinematicsTool><report_errors>maybe</report_errors></InverseKinematicsTool>",
            "<report_errors> is 'maybe'; expected true or false",
        ),
        (
            "<InverseKinematicsTool><IKTaskSet><objects><IKMarkerTask name='a'/>"
            "<IKMarkerTask name='a'/></objects></IKTaskSet></InverseKinematicsTool>",
            "tasks named a appear twice",
        ),
    ],
)
def test_bad_setup_files(tmp_path, body, match):
    path = tmp_path / "setup.xml"
    path.write_text(f"<OpenSimDocument Version='40000'>{body}</OpenSimDocument>")
    err = _refused(match, read_ik_setup, path)
    assert err.path == str(path)


def test_missing_setup_file(tmp_path):
    _refused("file not found", read_ik_setup, tmp_path / "none.xml")
