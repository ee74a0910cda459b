"""Bad input to ``mrsolve solve``, ``static``, ``run`` and ``estimate``, as a
user meets it, refused before any work with one line and exit code 2, no
output written (a folder from an earlier solve left as it was):

- a mesh with too few mesh points inside --t0..--t1 to report results, and
  one too large for the machine's memory;
- a window holding too few motion frames;
- a missing loads data file or inverse dynamics file (the window cache
  hashes the files: it must not meet them first);
- an IK motion given as inverse dynamics (degrees, or joint angles under
  the coordinates' names);
- a balanced coordinate missing from the motion;
- repeated coordinates or muscles, a muscle spanning none of the balanced
  coordinates;
- degrees in a motion file that says radians;
- non-finite options, a negative EMG bound given to an example.

And what must be accepted: OpenSim's own ID file, whose times are rounded
by a microsecond; an all-zero EMG channel (its correlation is null in
summary.json, valid JSON); a static optimization that fails writes its
iterate under failed_iterate/, as a failed solve does.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from mrsolve.kinematics.storage import Table, read_table, sto_text
from mrsolve.viz.cli import main
from shared_data import DATA

GAIT = DATA / "gait10dof18musc"
EMG = DATA / "emg_walking"
US = DATA / "us_tracking"
FILES = ("subject01.osim", "subject01_walk_IK.mot", "subject01_walk_grf.xml")
FILES += ("subject01_walk_grf.mot", "subject01_walk_ID.sto")
RIGHT = "hip_flexion_r,knee_angle_r,ankle_angle_r"

pytestmark = pytest.mark.skipif(not GAIT.is_dir(), reason="shared data not found")


@pytest.fixture
def gait(tmp_path: Path) -> Path:
    folder = tmp_path / "in"
    folder.mkdir()
    for name in FILES:
        shutil.copy(GAIT / name, folder / name)
    return folder


def _solve(folder: Path, out: Path, *extra: str, command: str = "solve") -> list[str]:
    """The gait trial's solve (or static) command line, loads by default."""
    argv = [command, "--model", str(folder / FILES[0]), "--ik", str(folder / FILES[1])]
    if "--id" not in extra and "--loads" not in extra:
        argv += ["--loads", str(folder / FILES[2])]
    if "--coordinates" not in extra:
        argv += ["--coordinates", RIGHT]
    if command != "static" and "--intervals" not in extra:
        argv += ["--intervals", "20"]
    return [*argv, "--out", str(out), "--quiet", *extra]


def _files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*") if p.is_file()) if folder.exists() else []


def _refused(capsys, argv: list[str], *names: str) -> str:
    """Run `argv`: exit 2, one line on stderr naming `names`, no traceback,
    the output folder untouched. Returns the line."""
    out = Path(argv[argv.index("--out") + 1])
    before = {p: p.read_bytes() for p in _files(out)}
    rc = main(argv)
    captured = capsys.readouterr()
    assert rc == 2, captured
    lines = [ln for ln in captured.err.splitlines() if not ln.startswith("warning:")]
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"mrsolve {argv[0]}: error: "), lines[0]
    for name in names:
        assert name in lines[0], f"{name!r} not in: {lines[0]}"
    assert "Traceback" not in captured.out + captured.err
    assert {p: p.read_bytes() for p in _files(out)} == before
    return lines[0]


def _accepted(capsys, argv: list[str]) -> tuple[str, str]:
    rc = main(argv)
    captured = capsys.readouterr()
    assert rc == 0, captured
    assert "Traceback" not in captured.out + captured.err
    return captured.out, captured.err


def _rewrite(path: Path, change) -> None:
    """Write `path` again with its table changed by `change(table) -> Table`."""
    path.write_text(sto_text(path, change(read_table(path))))


# ---- the mesh -----------------------------------------------------------------------


@pytest.mark.parametrize("transcription", ["lgr", "trapezoidal"])
def test_mesh_without_points_in_the_window(capsys, gait, tmp_path, transcription):
    argv = _solve(gait, tmp_path / "out", "--t0", "0.7", "--t1", "1.0", "--intervals", "1")
    line = _refused(capsys, [*argv, "--transcription", transcription], "intervals", "at least")
    assert "0.7 s to 1 s" in line
    assert _files(tmp_path / "out") == []


def test_mesh_without_points_in_an_example(capsys, tmp_path):
    _refused(capsys, ["run", "--example", "gait10dof18musc", "--intervals", "1", "--out",
                      str(tmp_path / "out"), "--quiet"], "intervals", "at least 3")  # fmt: skip


def test_mesh_too_coarse_keeps_an_earlier_result(capsys, gait, tmp_path):
    out = tmp_path / "out"
    _accepted(capsys, _solve(gait, out, "--t0", "0.7", "--t1", "1.0", "--intervals", "3"))
    assert (out / "summary.json").is_file()
    _refused(capsys, _solve(gait, out, "--t0", "0.7", "--t1", "1.0", "--intervals", "1"))


def test_mesh_too_large_for_memory(capsys, gait, tmp_path):
    line = _refused(capsys, _solve(gait, tmp_path / "out", "--intervals", "100000000"))
    assert "intervals: 100000000" in line and "GB of memory" in line and "at most" in line


# ---- the window -----------------------------------------------------------------------


@pytest.mark.parametrize("command", ["solve", "static"])
def test_window_of_one_frame(capsys, gait, tmp_path, command):
    argv = _solve(gait, tmp_path / "out", "--t0", "1.0", "--t1", "1.001", "--pad", "0",
                  command=command)  # fmt: skip
    _refused(capsys, argv, "--t0 1.0", "--t1 1.001", "1 frame (1 s)", "at least 2")


def test_short_motion_still_refused_as_a_motion(capsys, gait, tmp_path):
    ik = gait / FILES[1]
    _rewrite(ik, lambda t: Table(t.times[:1], t.labels, t.data[:1], t.in_degrees, t.name))
    _refused(capsys, _solve(gait, tmp_path / "out"), "1 frame in the motion")


# ---- missing files ---------------------------------------------------------------------


def test_missing_loads_data_file(capsys, gait, tmp_path):
    (gait / "subject01_walk_grf.mot").unlink()
    line = _refused(capsys, _solve(gait, tmp_path / "out", "--t0", ".7", "--t1", "1"))
    assert "subject01_walk_grf.mot: file not found" in line and "<datafile>" in line


def test_missing_id_file(capsys, gait, tmp_path):
    argv = _solve(gait, tmp_path / "out", "--id", str(gait / "nope.sto"))
    _refused(capsys, argv, "nope.sto: file not found", "inverse dynamics")


@pytest.mark.skipif(not US.is_dir(), reason="us_tracking data not found")
def test_missing_id_file_of_an_estimation_trial(capsys, tmp_path):
    trial = f"ik={US / 'trial_1_IK.mot'},id={tmp_path / 'nope.mot'},us={US / 'trial_1_US.mot'}"
    argv = ["estimate", "--model", str(US / "model.osim"), "--coordinates",
            "ankle_angle_l,knee_angle_l,hip_flexion_l", "--estimate", "kT:med_gas_l=0.2,1.2",
            "--trial", trial, "--out", str(tmp_path / "out"), "--quiet"]  # fmt: skip
    _refused(capsys, argv, "nope.mot: file not found")


# ---- the inverse dynamics file --------------------------------------------------------


def test_ik_motion_given_as_inverse_dynamics(capsys, gait, tmp_path):
    argv = _solve(gait, tmp_path / "out", "--id", str(gait / FILES[1]), "--t0", ".7", "--t1",
                  "1", "--coordinates", "hip_flexion_r")  # fmt: skip
    _refused(capsys, argv, FILES[1], "looks like a motion", "inDegrees")


def test_ik_motion_in_radians_given_as_inverse_dynamics(capsys, gait, tmp_path):
    radians = gait / "ik_radians.sto"
    table = read_table(gait / FILES[1])
    rotational = [lab not in ("pelvis_tx", "pelvis_ty") for lab in table.labels]
    data = np.where(rotational, np.radians(table.data), table.data)
    radians.write_text(sto_text(radians, Table(table.times, table.labels, data, False, "ik")))
    argv = _solve(gait, tmp_path / "out", "--id", str(radians), "--t0", ".7", "--t1", "1",
                  "--coordinates", "hip_flexion_r")  # fmt: skip
    _refused(capsys, argv, "ik_radians.sto", "looks like a motion", "range")


def test_opensim_id_file_with_rounded_times(capsys, gait, tmp_path):
    # OpenSim writes -5e-07 s and 2.4999985 s for a motion of 0 s to 2.5 s.
    times = read_table(gait / "subject01_walk_ID.sto").times
    assert times[0] < 0 and times[-1] < 2.5
    argv = _solve(gait, tmp_path / "out", "--id", str(gait / "subject01_walk_ID.sto"),
                  "--coordinates", "hip_flexion_r", "--intervals", "10")  # fmt: skip
    _accepted(capsys, argv)


# ---- coordinates and muscles ------------------------------------------------------------


def test_balanced_coordinate_missing_from_the_motion(capsys, gait, tmp_path):
    ik = gait / FILES[1]

    def drop(name):
        def change(t):
            keep = [k for k, lab in enumerate(t.labels) if lab != name]
            labels = tuple(t.labels[k] for k in keep)
            return Table(t.times, labels, t.data[:, keep], t.in_degrees, t.name)

        return change

    _rewrite(ik, drop("knee_angle_r"))
    _refused(capsys, _solve(gait, tmp_path / "out", "--t0", ".7", "--t1", "1"), "knee_angle_r")
    # A coordinate the problem does not balance may be missing (with a warning).
    _, err = _accepted(
        capsys,
        _solve(
            gait,
            tmp_path / "out",
            "--t0",
            ".7",
            "--t1",
            "1",
            "--coordinates",
            "hip_flexion_r",
            "--intervals",
            "10",
        ),  # fmt: skip
    )
    assert "held at their default values" in err


@pytest.mark.parametrize(
    "option, value, name",
    [
        ("--coordinates", "hip_flexion_r,hip_flexion_r", "hip_flexion_r is repeated"),
        ("--muscles", "soleus_r,soleus_r", "soleus_r is repeated"),
        ("--muscles", "soleus_r,hamstrings_l", "hamstrings_l has no moment arm"),
    ],
)
def test_repeated_names_and_a_muscle_spanning_none(capsys, gait, tmp_path, option, value, name):
    line = _refused(capsys, _solve(gait, tmp_path / "out", option, value), name)
    if "hamstrings_l" in name:
        assert RIGHT.replace(",", ", ") in line


# ---- the motion's units -------------------------------------------------------------------


def _degrees_labelled_radians(gait: Path) -> None:
    ik = gait / FILES[1]
    _rewrite(ik, lambda t: Table(t.times, t.labels, t.data, False, t.name))


@pytest.mark.parametrize("command", ["solve", "static"])
def test_degrees_in_a_file_that_says_radians(capsys, gait, tmp_path, command):
    _degrees_labelled_radians(gait)
    argv = _solve(gait, tmp_path / "out", "--t0", ".7", "--t1", "1", command=command)
    _refused(capsys, argv, FILES[1], "hip_flexion_r", "inDegrees=yes", "-29.1")


def test_failed_static_optimization_writes_its_iterate_apart(capsys, gait, tmp_path):
    out = tmp_path / "out"
    argv = _solve(gait, out, "--t0", ".7", "--t1", "1", "--bound", "activation=0.01,0.02",
                  "--max-reserve", "0.001", command="static")  # fmt: skip
    rc = main(argv)
    captured = capsys.readouterr()
    assert rc == 1, captured
    assert "failed_iterate" in captured.out
    names = {p.relative_to(out).as_posix() for p in _files(out)}
    assert "summary.json" in names and "activations.sto" not in names
    assert "failed_iterate/activations.sto" in names
    assert json.loads((out / "summary.json").read_text())["converged"] is False


# ---- option values ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "option, value",
    [
        ("--weight", "inf"),
        ("--max-reserve", "inf"),
        ("--tau-a", "inf"),
        ("--effort-weight", "inf"),
        ("--activation-weight", "inf"),
        ("--cutoff", "inf"),
    ],
)
def test_non_finite_options(capsys, gait, tmp_path, option, value):
    _refused(capsys, _solve(gait, tmp_path / "out", option, value), "inf", "finite")


@pytest.mark.skipif(not EMG.is_dir(), reason="emg_walking data not found")
def test_negative_emg_bound_of_an_example(capsys, tmp_path):
    argv = ["run", "--example", "emg_walking", "--emg-mode", "bound", "--emg-bound", "-1"]
    _refused(capsys, [*argv, "--out", str(tmp_path / "out"), "--quiet"], "emg bound", "-1")


def test_emg_option_without_emg(capsys, gait, tmp_path):
    _refused(capsys, _solve(gait, tmp_path / "out", "--emg-bound", "0.2"), "emg-bound", "--emg")


@pytest.mark.skipif(not EMG.is_dir(), reason="emg_walking data not found")
def test_all_zero_emg_channel_gives_valid_json(capsys, tmp_path):
    emg = tmp_path / "emg_zero.mot"
    table = read_table(EMG / "EMG_gait.mot")
    emg.write_text(sto_text(emg, Table(table.times, table.labels, 0 * table.data, False, "emg")))
    (tmp_path / "map.txt").write_text("TA_l = tib_ant_l\nSol_l = soleus_l\n")
    out = tmp_path / "out"
    argv = ["solve", "--model", str(EMG / "ScaledModel.osim"), "--ik", str(EMG / "IK_gait.mot"),
            "--id", str(EMG / "ID_gait.sto"), "--coordinates", "ankle_angle_l", "--t0", "1.3",
            "--t1", "1.6", "--emg", str(emg), "--emg-map", str(tmp_path / "map.txt"),
            "--intervals", "10", "--out", str(out), "--quiet"]  # fmt: skip
    _, err = _accepted(capsys, argv)
    assert "no signal" in err
    summary = json.loads(
        (out / "summary.json").read_text(),
        parse_constant=lambda c: pytest.fail(f"{c} in summary.json"),
    )
    rows = summary["emg"]["muscles"]
    assert rows and all(r["correlation"] is None for r in rows)
    assert all("constant" in r["correlation_undefined"] for r in rows)
    assert all(math.isfinite(r["rms"]) for r in rows)
