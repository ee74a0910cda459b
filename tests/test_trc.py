"""Tests for mrsolve.kinematics.trc: marker files in metres, missing markers
as NaN, broken files refused with the file and line named."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mrsolve.kinematics.trc import read_trc
from mrsolve.models.exceptions import DataFileError
from shared_data import DATA, needs_data  # noqa: E402

HEADER = (
    "PathFileType\t4\t(X/Y/Z)\tsmall.trc\n"
    "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame"
    "\tOrigNumFrames\n"
    "100.00\t100.00\t3\t2\tmm\t100.00\t1\t3\n"
    "Frame#\tTime\tA\t\t\tB\t\t\n"
    "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n"
    "\n"
)


def _write(tmp_path: Path, body: str, header: str = HEADER) -> Path:
    p = tmp_path / "small.trc"
    p.write_text(header + body)
    return p


@needs_data
def test_walk_trc_in_metres() -> None:
    m = read_trc(DATA / "gait10dof18musc" / "subject01_walk.trc")
    times, names, xyz = m
    assert xyz.shape == (151, 41, 3)
    assert names[:3] == ("R.ASIS", "L.ASIS", "V.Sacral")
    assert m.units == "mm" and m.data_rate == 60.0
    assert times[0] == 0.0 and times[-1] == 2.5
    # First row of the file: 617.247620 1055.275020 170.781980 mm.
    np.testing.assert_allclose(
        m.marker("R.ASIS")[0], [0.61724762, 1.05527502, 0.17078198], rtol=1e-15
    )
    assert not np.isnan(xyz).any()
    np.testing.assert_array_equal(m.frames[:3], [1, 2, 3])


@needs_data
def test_emg_trc_in_metres_with_odd_labels() -> None:
    # Units m, and a 'Times' column label that OpenSim's reader refuses.
    m = read_trc(DATA / "emg_walking" / "TRC_gait.trc")
    assert m.units == "m"
    assert m.positions.shape == (461, 59, 3)
    assert m.names[:2] == ("LASI", "RASI")
    np.testing.assert_array_equal(m.marker("LASI")[0], [-2.4085, 0.92706, -0.37799])


@needs_data
@pytest.mark.opensim
def test_matches_opensim_trc_adapter() -> None:
    import opensim as osim

    osim.Logger.removeFileSink()  # no opensim.log in the cwd or beside the data
    path = DATA / "gait10dof18musc" / "subject01_static.trc"
    m = read_trc(path)
    tab = osim.TimeSeriesTableVec3(str(path))
    assert tuple(tab.getColumnLabels()) == m.names
    np.testing.assert_array_equal(np.array(tab.getIndependentColumn()), m.times)
    for i in (0, tab.getNumRows() - 1):
        row = tab.getRowAtIndex(i)
        ref = np.array([[row[j].get(k) for k in range(3)] for j in range(len(m.names))])
        np.testing.assert_allclose(ref * 1e-3, m.positions[i], rtol=1e-15, atol=0)


def test_blank_cells_make_the_marker_nan(tmp_path: Path) -> None:
    p = _write(
        tmp_path,
        "1\t0.00\t1\t2\t3\t4\t5\t6\n"
        "2\t0.01\t1\t\t3\t4\t5\t6\n"  # A's y blank -> all of A missing
        "3\t0.02\t1\t2\t3\n",
    )  # B cut off at the end of the row
    m = read_trc(p)
    np.testing.assert_allclose(m.positions[0], [[1e-3, 2e-3, 3e-3], [4e-3, 5e-3, 6e-3]])
    assert np.isnan(m.positions[1, 0]).all() and not np.isnan(m.positions[1, 1]).any()
    assert np.isnan(m.positions[2, 1]).all() and not np.isnan(m.positions[2, 0]).any()


@pytest.mark.parametrize(
    ("body", "header", "pattern"),
    [
        ("1\t0.00\t1\tx\t3\t4\t5\t6\n", HEADER, r"line 7, marker 'A': 'x' is not a number"),
        ("1\t0.00\t1\t2\t3\t4\t5\t6\t7\n", HEADER, r"line 7: 9 cells; expected at most 8"),
        (
            "1\t0.01\t1\t2\t3\t4\t5\t6\n2\t0.01\t1\t2\t3\t4\t5\t6\n",
            HEADER,
            r"line 8: time 0.01 does not increase",
        ),
        ("", HEADER, r"no data rows"),
        ("1\t0\t1\t2\t3\t4\t5\t6\n", HEADER.replace("\tmm\t", "\tinch\t"), r"Units 'inch'"),
        (
            "2\t0.01\t1\t2\t3\t4\t5\t6\n",
            HEADER.replace("\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n\n", "1\t0\t1\t2\t3\t4\t5\t6\n"),
            r"line 5 holds numbers where the X1 Y1 Z1 ... labels belong",
        ),
        (
            "1\t0\t1\t2\t3\t4\t5\t6\n",
            HEADER.replace("\t3\t2\t", "\t3\t3\t"),
            r"names 2 markers but NumMarkers is 3",
        ),
        (
            "1\t0\t1\t2\t3\t4\t5\t6\n",
            HEADER.replace("PathFileType", "Hello"),
            r"does not start with 'PathFileType'",
        ),
        (
            "1\t0\t1\t2\t3\t4\t5\t6\n2\t0.01\t1\t2\t3\t4\tinf\t6\n",
            HEADER,
            r"line 8, marker 'B' Y: not finite",
        ),
        (
            "1\t0\t1\t2\t3\t4\t5\t1e308\n",
            HEADER,
            r"line 7, marker 'B' Z: 1e\+305 m from the origin",
        ),
        ("1\tinf\t1\t2\t3\t4\t5\t6\n", HEADER, r"line 7: time inf is not finite"),
        (
            "1\t0\t1\t2\t3\t4\t5\t6\n",
            HEADER.replace("\tB\t", "\tA\t"),
            r"line 4 names marker\(s\) A more than once",
        ),
        (
            "1\t0\t1\t2\t3\t4\t5\t6\n",
            HEADER.replace("Rate\t", "Rate ").replace("\tNum", " Num").replace("\tUnits", " Units"),
            r"line 2 separates its cells with spaces; a TRC file separates them with tabs",
        ),
    ],
    ids=[
        "non-numeric",
        "long-row",
        "time-order",
        "empty",
        "units",
        "no-xyz-line",
        "num-markers",
        "not-trc",
        "inf",
        "huge",
        "inf-time",
        "duplicate",
        "spaces",
    ],
)
def test_bad_files(tmp_path: Path, body: str, header: str, pattern: str) -> None:
    p = _write(tmp_path, body, header)
    with pytest.raises(DataFileError, match=pattern) as exc:
        read_trc(p)
    assert exc.value.path == str(p)


@pytest.mark.parametrize("units", ["millimeters", "MILLIMETERS", "MM"])
def test_units_as_opensim_spells_them(tmp_path: Path, units: str) -> None:
    body = "1\t0.00\t1\t2\t3\t4\t5\t6\n"
    m = read_trc(_write(tmp_path, body, HEADER.replace("\tmm\t", f"\t{units}\t")))
    np.testing.assert_array_equal(m.positions, read_trc(_write(tmp_path, body)).positions)


def test_a_byte_order_mark_is_read_past(tmp_path: Path) -> None:
    p = tmp_path / "bom.trc"
    p.write_bytes(b"\xef\xbb\xbf" + (HEADER + "1\t0.00\t1\t2\t3\t4\t5\t6\n").encode())
    assert read_trc(p).names == ("A", "B")


def test_missing_file_and_marker(tmp_path: Path) -> None:
    with pytest.raises(DataFileError, match="file not found"):
        read_trc(tmp_path / "none.trc")
    with pytest.raises(DataFileError, match="is a folder, not a file"):
        read_trc(tmp_path)
    m = read_trc(_write(tmp_path, "1\t0.00\t1\t2\t3\t4\t5\t6\n"))
    with pytest.raises(DataFileError, match="no marker 'C'; the markers are: A, B"):
        m.marker("C")
