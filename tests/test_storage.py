"""Tests for mrsolve.kinematics.storage: reading every shared .mot/.sto file,
refusing broken ones with the file and line named, and writing the
reference .sto format atomically.

Shared data are read in place from ``data_dir()``; every file this test
writes goes to pytest's ``tmp_path``.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import pytest
from mrsolve.kinematics.storage import (
    Table,
    format_sto,
    read_table,
    write_sto,
    write_sto_files,
)
from mrsolve.models import files
from mrsolve.models.exceptions import DataFileError
from shared_data import DATA, needs_data  # noqa: E402

STORAGE_FILES = (
    sorted([*DATA.glob("*/*.mot"), *DATA.glob("*/*.sto"), *DATA.glob("*/reference_opensim/*.sto")])
    if DATA.is_dir()
    else []
)


def _write(tmp_path: Path, text: str, name: str = "broken.mot") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


GOOD = (
    "Coordinates\nversion=1\nnRows=3\nnColumns=3\ninDegrees=yes\nendheader\n"
    "time\tknee\tpelvis_tx\n"
    "0.0\t1.0\t0.5\n"
    "0.1\t2.0\t0.6\n"
    "0.2\t3.0\t0.7\n"
)


@needs_data
def test_reads_ik_motion() -> None:
    t = read_table(DATA / "gait10dof18musc" / "subject01_walk_IK.mot")
    assert t.name == "Coordinates"
    assert t.in_degrees
    assert t.data.shape == (151, 10)
    assert t.labels[0] == "pelvis_tilt" and t.labels[-1] == "lumbar_extension"
    assert t.times[0] == 0.0 and t.times[-1] == 2.5
    assert t.column("pelvis_tilt")[0] == pytest.approx(10.32995988, abs=0)
    assert "Angles are in degrees." in t.metadata["description"]


@needs_data
def test_reads_grf_with_trailing_tabs_and_emg_old_header() -> None:
    grf = read_table(DATA / "gait10dof18musc" / "subject01_walk_grf.mot")
    assert grf.data.shape == (1501, 18)
    assert grf.labels[:3] == ("ground_force_vx", "ground_force_vy", "ground_force_vz")
    assert grf.times[1] == 0.0017
    emg = read_table(DATA / "emg_walking" / "EMG_gait.mot")
    assert emg.data.shape == (4610, 24)
    assert emg.in_degrees  # no version/inDegrees in a .mot: SIMM motion, OpenSim assumes degrees
    assert emg.labels[:2] == ("HamL_r", "TA_r")
    assert emg.metadata["datacolumns"] == "25"
    assert emg.metadata["range"] == "0.001000 4.610000"


@needs_data
@pytest.mark.parametrize("path", STORAGE_FILES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_shared_storage_file_reads(path: Path) -> None:
    t = read_table(path)
    assert t.data.shape == (int(t.metadata["nRows"]), int(t.metadata["nColumns"]) - 1)
    assert np.all(np.diff(t.times) > 0)


@needs_data
@pytest.mark.opensim
def test_matches_opensim_storage() -> None:
    import opensim as osim

    osim.Logger.removeFileSink()  # no opensim.log in the cwd or beside the data
    # (EMG_gait.mot is left out: its label 'Time' is not 'time', so OpenSim
    # reads it as a SIMM motion without a time column and reorders labels.)
    for path in (
        DATA / "gait10dof18musc" / "subject01_walk_grf.mot",
        DATA / "gait2392" / "subject01_walk1_ik.mot",
    ):
        mine = read_table(path)
        s = osim.Storage(str(path))
        labels = [s.getColumnLabels().get(i) for i in range(s.getColumnLabels().getSize())]
        assert tuple(labels[1:]) == mine.labels
        assert s.isInDegrees() == mine.in_degrees
        times = osim.ArrayDouble()
        s.getTimeColumn(times)
        assert np.array_equal([times.get(i) for i in range(times.getSize())], mine.times)
        for j in (0, len(mine.labels) - 1):
            col = osim.ArrayDouble()
            s.getDataColumn(j, col)
            assert np.array_equal([col.get(i) for i in range(col.getSize())], mine.data[:, j])


def test_whitespace_separated_and_table_helpers(tmp_path: Path) -> None:
    p = _write(tmp_path, GOOD.replace("\t", "   "), "spaces.mot")
    t = read_table(p)
    assert t.labels == ("knee", "pelvis_tx")
    assert t.in_degrees
    np.testing.assert_array_equal(t.column("knee"), [1.0, 2.0, 3.0])
    sel = t.select(["pelvis_tx"])
    assert sel.labels == ("pelvis_tx",) and sel.data.shape == (3, 1)
    w = t.window(0.05, 0.2)
    np.testing.assert_array_equal(w.times, [0.1, 0.2])
    with pytest.raises(DataFileError, match="no column 'hip'.*knee, pelvis_tx"):
        t.column("hip")
    with pytest.raises(DataFileError, match="no samples between"):
        t.window(5.0, 6.0)
    assert not t.data.flags.writeable  # frozen table, read-only arrays


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        (GOOD.replace("endheader\n", ""), r"no 'endheader' line"),
        (GOOD.replace("0.1\t2.0", "0.1\tabc"), r"line 9, column 'knee': 'abc' is not a number"),
        (GOOD.replace("0.1\t2.0\t0.6", "0.1\t2.0"), r"line 9: 2 cells; expected 3"),
        (GOOD.replace("0.1\t2.0", "0.1\tnan"), r"line 9, column 'knee': NaN"),
        (GOOD.replace("0.2\t3.0", "0.1\t3.0"), r"line 10: time 0.1 does not increase"),
        (GOOD.replace("nRows=3", "nRows=4"), r"nRows=4 but the file has 3 data rows"),
        (GOOD.replace("inDegrees=yes", "inDegrees=maybe"), r"inDegrees='maybe'; expected yes"),
        (GOOD.split("time\t")[0], r"no column labels after 'endheader'"),
        (GOOD.replace("time\t", "frame\t"), r"first column label is 'frame'; expected 'time'"),
    ],
    ids=[
        "endheader",
        "non-numeric",
        "short-row",
        "nan",
        "time-order",
        "nrows",
        "indegrees",
        "no-labels",
        "no-time",
    ],
)
def test_bad_files_name_file_and_line(tmp_path: Path, text: str, pattern: str) -> None:
    p = _write(tmp_path, text)
    with pytest.raises(DataFileError, match=pattern) as exc:
        read_table(p)
    assert exc.value.path == str(p)
    assert str(p) in str(exc.value)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(DataFileError, match="file not found"):
        read_table(tmp_path / "nope.mot")
    with pytest.raises(DataFileError, match="is a folder, not a file"):
        read_table(tmp_path)


@needs_data
def test_write_reproduces_reference_file_byte_for_byte(tmp_path: Path) -> None:
    ref = DATA / "gait10dof18musc" / "reference_opensim" / "muscle_tendon_length.sto"
    t = read_table(ref)
    out = write_sto(tmp_path / "lmt.sto", t)
    assert out.read_bytes() == ref.read_bytes()


def test_write_round_trip_and_header(tmp_path: Path) -> None:
    times = np.array([0.0, 1 / 60, 2 / 60])
    data = np.array([[1.0, -2.5e-7], [3.25, 0.0], [1e6, 7.0]])
    p = write_sto(tmp_path / "x.sto", (times, ["a", "b"], data), name="Results")
    text = p.read_text()
    assert text.startswith(
        "Results\nversion=1\nnRows=3\nnColumns=3\ninDegrees=no\nendheader\ntime\ta\tb\n"
        "0.00000000\t1\t-2.5e-07\n0.01666667\t"
    )
    back = read_table(p)
    assert back.labels == ("a", "b")
    np.testing.assert_array_equal(back.data, data)
    np.testing.assert_allclose(back.times, times, atol=5e-9)  # time printed with 8 decimals
    assert format_sto((times, ["a", "b"], data), name="Results") == text


def test_write_refuses_nan_and_missing_folder(tmp_path: Path) -> None:
    with pytest.raises(DataFileError, match="refusing to write NaN"):
        write_sto(tmp_path / "x.sto", ([0.0], ["a"], [[np.nan]]))
    with pytest.raises(DataFileError, match="does not exist"):
        write_sto(tmp_path / "no" / "x.sto", ([0.0], ["a"], [[1.0]]))
    assert list(tmp_path.iterdir()) == []


def test_a_set_of_tables_with_one_unwritable_writes_none(tmp_path: Path) -> None:
    good = Table(np.array([0.0, 1.0]), ("a",), np.array([[1.0], [2.0]]))
    bad = Table(np.array([0.0, 1.0]), ("a",), np.array([[1.0], [np.nan]]))
    out = tmp_path / "out"
    with pytest.raises(DataFileError, match=r"b\.sto: refusing to write NaN"):
        write_sto_files(out, {"a.sto": good, "b.sto": bad})
    assert not out.exists()
    assert [p.name for p in write_sto_files(out, {"a.sto": good})] == ["a.sto"]
    # With write_sto's options per file (as the IK results are written).
    with pytest.raises(DataFileError, match="refusing to write NaN"):
        write_sto_files(tmp_path / "ik", {"m.mot": (good, {"description": "x\n"}), "e.sto": bad})
    assert not (tmp_path / "ik").exists()
    (path,) = write_sto_files(tmp_path / "ik", {"m.mot": (good, {"description": "a note\n"})})
    assert "inDegrees=no\na note\nendheader" in path.read_text()


def test_write_is_atomic(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "result.sto"
    write_sto(target, ([0.0, 1.0], ["a"], [[1.0], [2.0]]))
    before = target.read_bytes()

    def fail(*args: object, **kwargs: object) -> None:
        raise OSError(28, "No space left on device")

    # A failure after part of the new content is on disk (at fsync) leaves
    # the old file whole and no temporary file behind.
    monkeypatch.setattr(files.os, "fsync", fail)
    with pytest.raises(DataFileError, match="could not be written"):
        write_sto(target, ([0.0, 1.0, 2.0], ["a"], [[5.0], [6.0], [7.0]]))
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.sto"]
    monkeypatch.undo()

    # An interruption (KeyboardInterrupt) just before the rename: same.
    def interrupt(src: str, dst: str) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(files.os, "replace", interrupt)
    with pytest.raises(KeyboardInterrupt):
        write_sto(target, ([0.0, 1.0, 2.0], ["a"], [[5.0], [6.0], [7.0]]))
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.sto"]
    monkeypatch.undo()

    write_sto(target, ([0.0, 1.0, 2.0], ["a"], [[5.0], [6.0], [7.0]]))
    assert read_table(target).n_rows == 3
    assert os.stat(target).st_mode & 0o777 == 0o644


def test_table_rejects_inconsistent_shapes() -> None:
    with pytest.raises(ValueError, match="shape"):
        Table(np.zeros(3), ("a", "b"), np.zeros((3, 3)))


@pytest.mark.parametrize(
    ("suffix", "header", "degrees", "warned"),
    [
        (".mot", "nRows=2\nnColumns=2\ninDegrees=no\n", True, True),
        (".mot", "nRows=2\nnColumns=2\nAngles are in radians.\n", True, True),
        (".mot", "nRows=2\nnColumns=2\n", True, False),
        (".sto", "nRows=2\nnColumns=2\ninDegrees=no\n", False, False),
        (".mot", "version=1\nnRows=2\nnColumns=2\ninDegrees=no\n", False, False),
        (".mot", "version=1\nnRows=2\nnColumns=2\ninDegrees=yes\n", True, False),
    ],
    ids=["old-mot-no", "old-mot-radians-text", "old-mot", "old-sto-no", "v1-no", "v1-yes"],
)
def test_angle_units_as_opensims_storage(tmp_path, suffix, header, degrees, warned):
    # OpenSim's Storage reads an old-version .mot (a SIMM motion) in degrees
    # whatever its header says; mrsolve does too, and says so.
    path = tmp_path / f"old{suffix}"
    path.write_text(f"Coordinates\n{header}endheader\ntime\tknee\n0\t10\n1\t20\n")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        table = read_table(path)
    assert table.in_degrees is degrees
    assert any("read in degrees, as OpenSim" in str(w.message) for w in caught) is warned
