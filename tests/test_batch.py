"""Batch files and the batch's folder, without a cluster (those tests are
tests/test_batch_cluster.py): what a trial's keys mean (the same as
``mrsolve solve``'s options), invalid trials named before any work, errors
of the file as a whole (one line, exit code 2, nothing written), the
install hint when dask is missing, the progress display, and the
completeness of a trial folder that decides what a re-run skips."""

from __future__ import annotations

import io
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from mrsolve.models.exceptions import DataFileError, MrsolveError
from mrsolve.ocp.batch import (
    BatchStatus,
    InvalidTrial,
    ProgressBar,
    Trial,
    TrialRow,
    completed_row,
    make_trials,
    read_trials,
    run_batch,
    solve_trial,
)
from mrsolve.ocp.batch.folder import _locked, _store
from mrsolve.ocp.batch.order import _largest_first
from mrsolve.ocp.commands import problem_spec
from mrsolve.viz.cli import build_parser, main
from shared_data import DATA, needs_data

GAIT = DATA / "gait10dof18musc"
RIGHT = ["hip_flexion_r", "knee_angle_r", "ankle_angle_r"]
#: Few intervals: these tests check the batch machinery, not the optimum.
INTERVALS = 10


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    return json.dumps(str(v))


def toml_text(defaults: dict, trials: list[dict]) -> str:
    """A batch file of `defaults` and `trials` (tables of keys)."""
    lines = ["[defaults]", *(f"{k} = {toml_value(v)}" for k, v in defaults.items())]
    for t in trials:
        lines += ["", "[[trial]]", *(f"{k} = {toml_value(v)}" for k, v in t.items())]
    return "\n".join(lines) + "\n"


def gait_defaults(**changes) -> dict:
    """The shared simple model's right gait cycle inputs."""
    d = {
        "model": str(GAIT / "subject01.osim"),
        "ik": str(GAIT / "subject01_walk_IK.mot"),
        "loads": str(GAIT / "subject01_walk_grf.xml"),
        "coordinates": RIGHT,
        "intervals": INTERVALS,
    }
    return d | changes


def write_batch(folder: Path, defaults: dict, trials: list[dict]) -> Path:
    path = folder / "trials.toml"
    path.write_text(toml_text(defaults, trials))
    return path


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


# ---- what a trial's keys mean ---------------------------------------------------------


@needs_data
def test_trial_keys_mean_what_solve_options_mean(tmp_path):
    (tmp_path / "data").symlink_to(GAIT)
    defaults = {
        "model": "data/subject01.osim",  # relative to the batch file
        "ik": "data/subject01_walk_IK.mot",
        "loads": "data/subject01_walk_grf.xml",
        "coordinates": RIGHT,
        "formulation": 4,
        "cutoff": 8.0,
    }
    trials = [
        {"name": "a", "t0": 0.7, "t1": 1.5},
        {
            "name": "b",
            "t0": 0.8,
            "t1": 1.6,
            "formulation": 3,
            "min_activation": 0,
            "max-reserve": 200,
            "bound": {"tendon_force": [0, 3]},
            "whole": True,
            "muscles": ["glut_max_r", "hamstrings_r", "bifemsh_r", "vasti_r", "soleus_r"],
            "intervals": 20,
            "tolerance": 1e-5,
        },
    ]
    path = write_batch(tmp_path, defaults, trials)
    a, b = read_trials(path)
    cli = [
        "solve",
        "--model",
        str(GAIT / "subject01.osim"),
        "--ik",
        str(GAIT / "subject01_walk_IK.mot"),
        "--loads",
        str(GAIT / "subject01_walk_grf.xml"),
        "--coordinates",
        ",".join(RIGHT),
        "--cutoff",
        "8",
    ]
    ea = build_parser().parse_args([*cli, "--formulation", "4", "--t0", "0.7", "--t1", "1.5"])
    eb = build_parser().parse_args(
        [
            *cli,
            "--t0=0.8",
            "--t1=1.6",
            "--formulation=3",
            "--min-activation=0",
            "--max-reserve=200",
            "--bound=tendon_force=0,3",
            "--whole",
            "--muscles=glut_max_r,hamstrings_r,bifemsh_r,vasti_r,soleus_r",
            "--intervals=20",
            "--tolerance=1e-5",
        ]
    )
    assert a.spec == problem_spec(ea).resolved()
    assert b.spec == problem_spec(eb).resolved()
    assert Path(a.spec.model).is_absolute() and Path(a.spec.model).is_file()
    assert (a.settings.formulation, a.settings.intervals) == (4, 100)
    assert (b.settings.formulation, b.settings.intervals) == (3, 20)
    assert b.spec.bounds.tendon_force == (0.0, 3.0) and b.spec.bounds.activation == (0.0, 1.0)
    assert b.settings.options.decompose is False and a.settings.options.decompose is True
    assert b.settings.options.tolerance == 1e-5
    assert a.settings.options.verbose is False  # workers print nothing


@needs_data
def test_invalid_trials_are_named_before_any_work(tmp_path):
    trials = [
        {"name": "good", "t0": 0.7, "t1": 1.5},
        {"name": "typo", "formulaton": 4},
        {"name": "choice", "formulation": 7},
        {"name": "text_for_number", "t0": "soon"},
        {"name": "flag_as_text", "whole": "yes"},
        {"name": "no_model_file", "model": str(tmp_path / "missing.osim")},
        {
            "name": "both_loads_and_id",  # in one trial (a trial's id replaces the defaults' loads)
            "loads": str(GAIT / "subject01_walk_grf.xml"),
            "id": str(GAIT / "subject01_walk_ID.sto"),
        },
        {"name": "window_backwards", "t0": 1.5, "t1": 0.7},
        {"name": "not_a_batch_key", "out": "elsewhere"},
    ]
    got = {t.name: t for t in read_trials(write_batch(tmp_path, gait_defaults(), trials))}
    assert isinstance(got["good"], Trial)
    expected = {
        "typo": "unknown key 'formulaton' (its own): not a mrsolve solve option; did you mean "
        "'formulation'?",
        "choice": "formulation: invalid choice: 7 (choose from 1, 2, 3, 4)",
        "text_for_number": "t0: invalid float value: 'soon'",
        "flag_as_text": "whole = 'yes': expected true or false",
        "no_model_file": "missing.osim: file not found",
        "both_loads_and_id": "loads or an inverse dynamics file, not both",
        "window_backwards": "t1: 0.7",
        "not_a_batch_key": "out cannot be set in a batch",
    }
    for name, text in expected.items():
        t = got[name]
        assert isinstance(t, InvalidTrial), name
        assert text in t.error, (name, t.error)
        assert "\n" not in t.error
        assert str(t).startswith(f"trial {name!r}: ")
    # A default that one trial cannot take makes only that trial invalid.
    trials = [{"name": "ok"}, {"name": "bad", "loads": "", "id": str(tmp_path / "no.sto")}]
    ok, bad = make_trials(trials, gait_defaults())
    assert isinstance(ok, Trial) and isinstance(bad, InvalidTrial)
    assert "no.sto: file not found" in bad.error


BAD_FILES = {
    "not toml": ("[defaults\nmodel = 1\n", "not valid TOML"),
    "no trials": ('[defaults]\nmodel = "x"\n', "no trials"),
    "unknown table": ('[default]\nmodel = "x"\n[[trial]]\nname = "a"\n', "unknown table"),
    "two of one name": ('[[trial]]\nname = "a"\n[[trial]]\nname = "a"\n', "two trials"),
    "name not a folder": ('[[trial]]\nname = "../up"\n', "trial 1: name: '../up'"),
    "no name": ("[[trial]]\nt0 = 1\n", "trial 1: no name; expected a folder name"),
    "unknown default": ('[defaults]\nformulaton = 4\n[[trial]]\nname = "a"\n', "formulaton"),
    "name in defaults": ('[defaults]\nname = "a"\n[[trial]]\nname = "b"\n', "[defaults] has"),
}


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_bad_batch_file_is_one_line_and_writes_nothing(case, tmp_path, capsys):
    text, expected = BAD_FILES[case]
    path = tmp_path / "trials.toml"
    path.write_text(text)
    with pytest.raises(DataFileError, match=re.escape(expected)):
        read_trials(path)
    out = tmp_path / "out"
    assert main(["batch", str(path), "--out", str(out)]) == 2
    line = one_error_line(capsys)
    assert line.startswith(f"mrsolve batch: error: {path}: ") and expected in line, line
    assert not out.exists()


def test_missing_batch_file(tmp_path, capsys):
    assert main(["batch", str(tmp_path / "none.toml"), "--out", str(tmp_path / "out")]) == 2
    assert "none.toml: not found" in one_error_line(capsys)


@needs_data
def test_foreign_output_folder_is_refused(tmp_path, capsys):
    path = write_batch(tmp_path, gait_defaults(), [{"name": "a"}])
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    assert main(["batch", str(path), "--out", str(mine)]) == 2
    assert "does not hold an mrsolve batch" in one_error_line(capsys)
    assert os.listdir(mine) == ["notes.txt"]


@needs_data
def test_missing_dask_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    path = write_batch(tmp_path, gait_defaults(), [{"name": "a"}])
    monkeypatch.setitem(sys.modules, "dask", None)  # import dask fails
    with pytest.raises(MrsolveError, match="pip install"):
        run_batch(read_trials(path), tmp_path / "out", progress=False)
    assert main(["batch", str(path), "--out", str(tmp_path / "out")]) == 2
    line = one_error_line(capsys)
    assert 'pip install "mrsolve[batch]"' in line, line
    assert not (tmp_path / "out").exists()


def test_the_rest_of_mrsolve_does_not_import_dask(tmp_path):
    path = tmp_path / "trials.toml"
    path.write_text('[[trial]]\nname = "a"\nmodel = "m.osim"\n')
    code = (
        "import sys\n"
        "from mrsolve.viz.cli import build_parser\n"
        "from mrsolve.ocp.batch import read_trials\n"
        "build_parser()\n"
        f"read_trials({str(path)!r})\n"
        "loaded = sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed'))\n"
        "print(loaded)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


# ---- progress -------------------------------------------------------------------------


class _Stream(io.StringIO):
    def __init__(self, tty: bool):
        super().__init__()
        self.tty = tty

    def isatty(self) -> bool:
        return self.tty


def _status(**changes) -> BatchStatus:
    s = {
        "total": 10,
        "ok": 3,
        "failed": 1,
        "reused": 2,
        "running": 2,
        "queued": 4,
        "elapsed": 75.0,
        "remaining": 130.0,
    }
    return BatchStatus(**(s | changes))


def test_progress_on_a_terminal_is_one_line_redrawn(monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    stream = _Stream(tty=True)
    bar = ProgressBar(stream)
    bar(_status())
    bar(_status(ok=4, queued=3, elapsed=80.0))
    text = stream.getvalue()
    assert "\n" not in text and text.count("\r") == 2
    assert "5/10 done (1 failed, 2 earlier), 2 running, 3 queued, 1:20 elapsed, ~2:10 left" in text
    failed = TrialRow("walk_3", "failed", error="IPOPT: Restoration_Failed")
    bar(_status(ok=8, failed=2, running=0, queued=0, finished=(failed,), complete=True))
    lines = stream.getvalue().split("\r")
    assert any(
        line.startswith("trial 'walk_3' failed: IPOPT: Restoration_Failed\n") for line in lines
    )
    assert stream.getvalue().endswith("\n") and "10/10 done" in lines[-1]


def test_progress_without_a_terminal_is_a_line_every_few_seconds():
    stream = _Stream(tty=False)
    bar = ProgressBar(stream, every=3600.0)
    bar(_status(remaining=None))
    for k in range(5):
        bar(_status(ok=4 + k))
    bar(_status(ok=9, failed=1, running=0, queued=0, complete=True))
    lines = stream.getvalue().splitlines()
    assert len(lines) == 2, lines  # the first, then nothing for an hour, and the last
    assert "\r" not in stream.getvalue()
    assert lines[0].endswith("estimating time left") and "10/10 done" in lines[1]


# ---- trial folders --------------------------------------------------------------------


@needs_data
def test_trial_folder_completeness_decides_the_rerun(tmp_path):
    motion = tmp_path / "walk_IK.mot"
    motion.write_bytes((GAIT / "subject01_walk_IK.mot").read_bytes())
    (trial,) = make_trials([{"name": "a", "t0": 0.7, "t1": 1.5}], gait_defaults(ik=str(motion)))
    first = solve_trial(trial)
    assert first.row.status == "ok" and first.row.motion_cached is False
    again = solve_trial(trial)
    assert again.row.motion_cached is True  # this process's cache
    assert again.row.objective == first.row.objective
    out = tmp_path / "out"
    out.mkdir()
    assert completed_row(out, trial) is None
    _store(out, first)
    row = completed_row(out, trial)
    assert row is not None and row.reused and row.status == "ok"
    assert row.objective == first.row.objective and row.iterations == first.row.iterations
    # Another setting, another window or a changed input: not this trial's results.
    (f4,) = make_trials([{"name": "a", "t0": 0.7, "t1": 1.5, "formulation": 4}], gait_defaults())
    assert completed_row(out, f4) is None
    (later,) = make_trials([{"name": "a", "t0": 0.8, "t1": 1.5}], gait_defaults(ik=str(motion)))
    assert completed_row(out, later) is None
    stamp = motion.stat().st_mtime_ns
    os.utime(motion, ns=(stamp + 10**9, stamp + 10**9))
    assert completed_row(out, trial) is None
    after = solve_trial(trial)
    assert after.row.motion_cached is False  # the cache saw the file change too


# ---- the order of submission ----------------------------------------------------------


@needs_data
@pytest.mark.parametrize(
    ("name", "side"),
    [("gait10dof18musc", "r"), ("gait10dof18musc", "l"), ("gait2392", "r"), ("rajagopal2016", "l")],
)
def test_spanning_muscles_are_the_problems_muscles(name, side):
    """The count that orders the trials, from the model's joints and path
    points alone, is the number of muscles the problem gets from its moment
    arms."""
    from mrsolve.models.osim import read_osim
    from mrsolve.ocp.batch import spanning_muscles
    from mrsolve.ocp.examples import example
    from mrsolve.ocp.problem import build_problem

    spec = example(name).spec()
    coords = tuple(c.removesuffix("_r") + f"_{side}" for c in spec.coordinates)
    problem = build_problem(spec.with_(coordinates=coords))
    assert spanning_muscles(read_osim(spec.model), coords) == problem.n_muscles


@needs_data
def test_largest_trials_are_submitted_first():
    rajagopal = DATA / "rajagopal2016"
    big = {
        "model": str(rajagopal / "subject_scaled_walk.osim"),
        "ik": str(rajagopal / "ik_walk.mot"),
        "loads": str(rajagopal / "grf_walk.xml"),
        "coordinates": ["knee_angle_r", "ankle_angle_r"],
    }
    tables = [
        {"name": "small_1"},
        {"name": "big", **big},
        {"name": "small_2"},
        {"name": "small_many_intervals", "intervals": 1000},
        {"name": "big_few_muscles", **big, "muscles": ["soleus_r"]},
    ]
    trials = make_trials(tables, gait_defaults())
    order = [t.name for t in _largest_first(trials)]
    # 9 muscles x 1000 intervals, 22 x 10, 9 x 10 (twice, in the batch's order), 1 x 10.
    assert order == ["small_many_intervals", "big", "small_1", "small_2", "big_few_muscles"]


@needs_data
def test_one_batch_at_a_time_writes_a_folder(tmp_path):
    trials = make_trials([{"name": "a"}], gait_defaults())
    out = tmp_path / "out"
    out.mkdir()
    with _locked(out):  # another batch is running there
        with pytest.raises(DataFileError, match="another mrsolve batch is writing this folder"):
            run_batch(trials, out, progress=False)
    assert os.listdir(out) == [".batch.lock"]


# ---- EMG, ultrasound and estimation keys ----------------------------------------------


@needs_data
def test_an_estimating_trial_keeps_its_parameters_and_estimated_model(tmp_path):
    """A trial with ``us`` and ``estimate`` keys (files relative to the batch
    file): its folder has the estimated parameters and model_estimated.osim,
    a changed ultrasound file makes it incomplete, and a missing one makes a
    trial invalid, by name."""
    src = DATA / "us_tracking"
    for name in ("model.osim", "trial_1_IK.mot", "trial_1_ID.mot", "trial_1_US.mot"):
        (tmp_path / name).write_bytes((src / name).read_bytes())
    defaults = {
        "model": "model.osim",
        "ik": "trial_1_IK.mot",
        "id": "trial_1_ID.mot",
        "coordinates": ["ankle_angle_l"],
        "muscles": ["med_gas_l", "lat_gas_l", "soleus_l", "tib_ant_l"],
        "intervals": 15,
        "t0": 2.45,
        "t1": 2.95,
    }
    good = {"name": "us", "us": "trial_1_US.mot", "estimate": "l_M0:med_gas_l=0.7,1.5"}
    lost = {"name": "lost", "us": "nowhere_US.mot"}
    got = {t.name: t for t in read_trials(write_batch(tmp_path, defaults, [good, lost]))}
    assert got["lost"].error.startswith("us ") and got["lost"].error.endswith(
        "nowhere_US.mot: file not found"
    )
    trial = got["us"]
    assert Path(trial.spec.fiber_lengths.file) == tmp_path / "trial_1_US.mot"
    outcome = solve_trial(trial)
    assert outcome.row.status == "ok", outcome.row.error
    out = tmp_path / "out"
    out.mkdir()
    _store(out, outcome)
    summary = json.loads((out / "us" / "summary.json").read_text())
    (row,) = summary["parameters"]
    assert (row["muscle"], row["parameter"]) == ("med_gas_l", "l_M0")
    assert 0.7 <= row["factor"] <= 1.5
    assert (out / "us" / "model_estimated.osim").is_file()
    assert completed_row(out, trial) is not None
    us = tmp_path / "trial_1_US.mot"
    stamp = us.stat().st_mtime_ns
    os.utime(us, ns=(stamp + 10**9, stamp + 10**9))
    assert completed_row(out, trial) is None
