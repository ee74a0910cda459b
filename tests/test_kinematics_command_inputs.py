"""``mrsolve geometry``, ``id``, ``fk``, ``ik`` and ``scale`` on input that
used to end in a traceback, an empty or non-finite result, or a mixed
output folder.

A refusal is exit code 2 and one line ``mrsolve CMD: error: ...`` naming the
file or option at fault, with nothing written (an earlier output stays as
it was). Cases: a motion too short for the quintic spline of the velocities
(6 frames, or 4 with the low-pass filter, which pads them); a time window
holding no frame, or a NaN time; an empty ``--out``; an output folder
holding files the command does not write (refused) or an earlier run of it
for another model (replaced as a whole); a coordinate value of 1e300 (named
in the input, not as NaN or inf in the output); a scaled model that cannot
be written.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from mrsolve.kinematics.storage import Table, sto_text
from mrsolve.models.exceptions import DataFileError
from mrsolve.viz.cli import main
from scale_data import write_parts_setup, write_parts_trial
from shared_data import DATA

GAIT = DATA / "gait10dof18musc"
MODEL, IK = GAIT / "subject01.osim", GAIT / "subject01_walk_IK.mot"
LOADS = GAIT / "subject01_walk_grf.xml"
G2392 = DATA / "gait2392"

needs_data = pytest.mark.skipif(not GAIT.is_dir(), reason="shared data not found")


def _files(folder: Path) -> dict[str, bytes]:
    if not folder.exists():
        return {}
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def _refused(capsys, argv: list[str], watched: Path, *names: str) -> str:
    """Run `argv`: exit 2, one line naming `names`, `watched` unchanged."""
    before = _files(watched)
    rc = main(argv)
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert rc == 2, captured
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"mrsolve {argv[0]}: error: "), lines[0]
    for name in names:
        assert name in lines[0], f"{name!r} not in: {lines[0]}"
    assert _files(watched) == before
    return lines[0]


def _accepted(capsys, argv: list[str]) -> str:
    rc = main(argv)
    captured = capsys.readouterr()
    assert rc == 0, captured
    assert "warning" not in captured.err, captured.err
    return captured.out


def _argv(command: str, out: Path, *extra: str, ik: Path = IK, model: Path = MODEL) -> list[str]:
    argv = [command, "--model", str(model), "--ik", str(ik), "--out", str(out)]
    return argv + (["--loads", str(LOADS)] if command == "id" else []) + list(extra)


def _first_rows(tmp_path: Path, n: int) -> Path:
    """The IK motion cut to its first `n` frames (nRows kept right)."""
    lines = IK.read_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.startswith("time"))
    header = [f"nRows={n}" if ln.startswith("nRows=") else ln for ln in lines[: k + 1]]
    path = tmp_path / f"ik_{n}rows.mot"
    path.write_text("\n".join(header + lines[k + 1 : k + 1 + n]) + "\n")
    return path


# ---- 1. a motion too short for the velocities -----------------------------------


@needs_data
@pytest.mark.parametrize(
    "command, rows, extra, need",
    [
        ("geometry", 1, (), 6),
        ("geometry", 5, (), 6),
        ("geometry", 3, ("--cutoff", "6"), 4),
        ("id", 1, (), 4),  # id low-passes at 6 Hz by default
        ("id", 3, (), 4),
        ("id", 5, ("--cutoff", "-1"), 6),
    ],
)
def test_a_motion_too_short_for_the_spline(capsys, tmp_path, command, rows, extra, need):
    ik = _first_rows(tmp_path, rows)
    out = tmp_path / "out"
    line = _refused(capsys, _argv(command, out, *extra, ik=ik), tmp_path, str(ik))
    assert f"{rows} frame" in line and f"at least {need}" in line, line
    assert not out.exists()


@needs_data
@pytest.mark.parametrize(
    "command, rows, extra",
    [
        ("geometry", 6, ()),
        ("geometry", 4, ("--cutoff", "6")),
        ("id", 4, ()),
        ("fk", 1, ()),  # no velocities: one frame is enough
    ],
)
def test_the_shortest_motions_each_command_takes(capsys, tmp_path, command, rows, extra):
    out = tmp_path / "out"
    _accepted(capsys, _argv(command, out, *extra, ik=_first_rows(tmp_path, rows)))
    assert _files(out)


# ---- 2. a window without frames, a NaN time -------------------------------------


@needs_data
@pytest.mark.parametrize("command", ["geometry", "id", "fk"])
@pytest.mark.parametrize(
    "window",
    [("--t0", "1.001", "--t1", "1.002"), ("--t1", "nan"), ("--t0", "nan")],
    ids=["no_frame", "t1_nan", "t0_nan"],
)
def test_a_window_without_frames_or_a_nan_time(capsys, tmp_path, command, window):
    out = tmp_path / "out"
    option = window[-2] if "nan" in window else "--t0"
    line = _refused(capsys, _argv(command, out, *window), tmp_path, str(IK), option, "2.5 s")
    if "nan" not in window:
        assert "--t1" in line and "1.0 s and 1.01666667 s" in line, line
    assert not out.exists()


# ---- 3. an empty --out ------------------------------------------------------------


@needs_data
@pytest.mark.parametrize("command", ["geometry", "id", "fk", "ik", "scale"])
def test_an_empty_out_is_refused(capsys, tmp_path, monkeypatch, command):
    monkeypatch.chdir(tmp_path)
    if command == "ik":
        argv = ["ik", "--model", str(MODEL), "--markers", str(GAIT / "subject01_walk.trc")]
        argv += ["--out", ""]
    elif command == "scale":
        write_parts_trial(tmp_path)
        argv = ["scale", "--setup", str(write_parts_setup(tmp_path)), "--out", ""]
    else:
        argv = _argv(command, Path("x"), "--t0", "1", "--t1", "1.1")
        argv[argv.index("--out") + 1] = ""
    _refused(capsys, argv, tmp_path, "--out", "current folder")


@needs_data
def test_the_current_folder_is_refused(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _refused(capsys, _argv("fk", Path(".")), tmp_path, "current")


# ---- 4. the output folder ---------------------------------------------------------


@needs_data
@pytest.mark.parametrize("command", ["geometry", "id", "fk"])
def test_a_folder_holding_other_files_is_refused(capsys, tmp_path, command):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    _refused(capsys, _argv(command, out), out, str(out), "notes.txt")


@needs_data
def test_another_commands_output_is_refused(capsys, tmp_path):
    out = tmp_path / "out"
    _accepted(capsys, _argv("fk", out))
    _refused(capsys, _argv("id", out), out, "body_origins.sto")


@needs_data
@pytest.mark.skipif(not G2392.is_dir(), reason="gait2392 data not found")
def test_an_earlier_geometry_of_another_model_is_replaced_whole(capsys, tmp_path):
    fresh, reused = tmp_path / "fresh", tmp_path / "reused"
    model, ik = G2392 / "subject01_simbody.osim", G2392 / "subject01_walk1_ik.mot"
    _accepted(capsys, _argv("geometry", reused, "--t0", "0.6", "--t1", "0.7", ik=ik, model=model))
    earlier = set(_files(reused))
    _accepted(capsys, _argv("geometry", reused))
    _accepted(capsys, _argv("geometry", fresh))
    assert _files(reused) == _files(fresh)
    assert earlier - set(_files(fresh)), "the two models should have different moment arms"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


@needs_data
def test_a_rerun_replaces_its_own_output(capsys, tmp_path):
    out = tmp_path / "out"
    _accepted(capsys, _argv("id", out, "--t0", "0.5", "--t1", "0.6"))
    _accepted(capsys, _argv("id", out))
    assert set(_files(out)) == {"inverse_dynamics.sto"}


# ---- 5. non-finite and implausible values -----------------------------------------


def _huge(tmp_path: Path) -> Path:
    """The IK motion with knee_angle_r at 1e300 deg in its 12th frame."""
    lines = IK.read_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.startswith("time"))
    cells = lines[k + 12].split("\t")
    cells[lines[k].split("\t").index("knee_angle_r")] = "1e300"
    lines[k + 12] = "\t".join(cells)
    path = tmp_path / "ik_huge.mot"
    path.write_text("\n".join(lines) + "\n")
    return path


@needs_data
@pytest.mark.parametrize("command", ["geometry", "id", "fk"])
def test_an_implausible_coordinate_names_the_input(capsys, tmp_path, command):
    ik, out = _huge(tmp_path), tmp_path / "out"
    line = _refused(capsys, _argv(command, out, ik=ik), tmp_path, str(ik), "knee_angle_r")
    assert "time 0.18333333 s" in line and "1e+300" in line, line
    assert not out.exists()


@pytest.mark.parametrize("value", [np.inf, -np.inf, np.nan])
def test_the_sto_writer_refuses_non_finite_cells(value):
    table = Table([0.0, 0.1], ("a",), [[1.0], [value]])
    with pytest.raises(DataFileError, match=r"x\.sto: refusing to write (inf|-inf|NaN)"):
        sto_text("x.sto", table)


# ---- 6. a scaled model that cannot be written -------------------------------------


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs /proc")
def test_an_unwritable_scaled_model_is_one_line(capsys, tmp_path):
    write_parts_trial(tmp_path)
    argv = ["scale", "--setup", str(write_parts_setup(tmp_path)), "--out", "/proc/x.osim"]
    argv.append("--quiet")
    _refused(capsys, argv, tmp_path, "/proc/x.osim", "cannot write the scaled model")


@needs_data
def test_a_states_file_with_state_paths_is_read_as_its_coordinates(tmp_path):
    # Moco's and OpenSim 4's states files name columns by state path
    # (/jointset/<joint>/<coordinate>/value, .../speed): read as the
    # coordinates (in radians), as OpenSim's AnalyzeTool reads them.
    from mrsolve.kinematics.motion import load_motion
    from mrsolve.kinematics.storage import read_table

    motion = load_motion(MODEL, IK)
    table = read_table(IK)
    values = np.radians(table.data)
    rotational = motion.rotational_labels()
    values = np.where([lab in rotational for lab in table.labels], values, table.data)
    joint = {a.coordinate: j.name for j in motion.model.joints for a in j.axes if a.coordinate}
    labels = [f"/jointset/{joint[lab]}/{lab}/value" for lab in table.labels]
    speeds = [lab.replace("/value", "/speed") for lab in labels]
    states = Table(table.times, (*labels, *speeds), np.hstack([values, 0 * values]))
    path = tmp_path / "states.sto"
    path.write_text(sto_text(path, states))
    with pytest.warns(UserWarning, match="speed"):
        read = load_motion(MODEL, path)
    np.testing.assert_allclose(read.q, motion.q, atol=1e-12)
