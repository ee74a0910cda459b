"""A batch's inputs and what it says about them: a trial's ``id`` replacing
the defaults' ``loads`` (and back), pair options as TOML lists, messages
that show values as the batch file writes them and give the true reason, a
malformed scheduler address; a trial folder of an earlier run removed when
its trial fails without results; no dask noise on stderr (the dashboard's
port taken, Ctrl-C at a terminal, which signals every process of the
group)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mrsolve.models.exceptions import MrsolveError
from mrsolve.ocp.batch import (
    InvalidTrial,
    Trial,
    TrialOutcome,
    TrialRow,
    completed_row,
    make_trials,
    read_trials,
    run_batch,
)
from mrsolve.ocp.batch.cluster import CONNECT_SECONDS
from mrsolve.ocp.batch.folder import _store
from mrsolve.viz.cli import main
from shared_data import DATA, needs_data
from test_batch import GAIT, gait_defaults, one_error_line, write_batch
from test_batch_cluster import START_SECONDS, _environment, _live, _stop

GRF = str(GAIT / "subject01_walk_grf.xml")
ID = str(GAIT / "subject01_walk_ID.sto")
EMG = DATA / "emg_walking"
#: A trial of the shared simple model that fails on its worker: the window
#: lies outside the motion (0 to 2.5 s).
OUTSIDE = {"t0": 2.2, "t1": 3.0}


def _batch_command(path: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "mrsolve.viz.cli", "batch", str(path), "--out", str(out), *extra]


# ---- loads or id: one choice ----------------------------------------------------------


def _same(path: str | None, expected: str) -> bool:
    """The same file (a trial's paths are resolved: the data folder may be a
    symbolic link)."""
    return path is not None and Path(path).resolve() == Path(expected).resolve()


@needs_data
def test_a_trials_id_replaces_the_defaults_loads_and_back():
    loads_first = make_trials(
        [{"name": "grf"}, {"name": "with_id", "id": ID}, {"name": "both", "loads": GRF, "id": ID}],
        gait_defaults(),
    )
    grf, with_id, both = loads_first
    assert _same(grf.spec.loads, GRF) and grf.spec.id_file is None
    assert isinstance(with_id, Trial), with_id
    assert _same(with_id.spec.id_file, ID) and with_id.spec.loads is None
    # Both in one trial are still refused: that trial means both.
    assert isinstance(both, InvalidTrial) and "not both" in both.error
    id_first = make_trials(
        [{"name": "inverse"}, {"name": "with_loads", "loads": GRF}],
        {k: v for k, v in gait_defaults().items() if k != "loads"} | {"id": ID},
    )
    inverse, with_loads = id_first
    assert _same(inverse.spec.id_file, ID) and inverse.spec.loads is None
    assert _same(with_loads.spec.loads, GRF) and with_loads.spec.id_file is None
    # The defaults' other keys stay.
    assert with_id.spec.coordinates == grf.spec.coordinates == with_loads.spec.coordinates


# ---- pair options ---------------------------------------------------------------------


def _emg_defaults(tmp_path: Path) -> dict:
    (tmp_path / "map.txt").write_text("TA_l = tib_ant_l\nVL_l = vas_lat_l\n")
    return {
        "model": str(EMG / "ScaledModel.osim"),
        "ik": str(EMG / "IK_gait.mot"),
        "id": str(EMG / "ID_gait.sto"),
        "t0": 1.2,
        "t1": 2.3,
        "coordinates": ["ankle_angle_l", "knee_angle_l"],
        "emg": str(EMG / "EMG_gait.mot"),
        "emg-map": str(tmp_path / "map.txt"),
    }


@pytest.mark.skipif(not EMG.is_dir(), reason="shared EMG data not found")
def test_pair_options_take_a_toml_list(tmp_path):
    trials = [
        {"name": "text", "emg-scale": "0.02,4"},
        {"name": "listed", "emg-scale": [0.02, 4]},
        {"name": "underscored", "emg_scale": [0.02, 4.0]},
        {"name": "one_number", "emg-scale": [0.02]},
        {"name": "a_flag_inside", "emg-scale": [0.02, True]},
        {"name": "words", "emg-scale": ["low", "high"]},
        {"name": "estimate_text", "estimate": "l_M0:tib_ant_l=0.7,1.5"},
        {"name": "estimate_table", "estimate": {"l_M0:tib_ant_l": [0.7, 1.5]}},
        {"name": "estimate_list", "estimate": ["l_M0:tib_ant_l=0.7,1.5", "kT:vas_lat_l"]},
    ]
    got = {t.name: t for t in make_trials(trials, _emg_defaults(tmp_path))}
    text, listed, underscored = got["text"], got["listed"], got["underscored"]
    assert isinstance(listed, Trial), listed
    assert listed.spec.emg.scale == (0.02, 4.0)
    assert listed.spec == text.spec == underscored.spec
    for name in ("one_number", "a_flag_inside", "words"):
        t = got[name]
        assert isinstance(t, InvalidTrial), name
        assert t.error.startswith("emg-scale = [") and '[MIN, MAX] or "MIN,MAX"' in t.error
    assert got["estimate_table"].spec == got["estimate_text"].spec
    assert [g.parameter for g in got["estimate_list"].spec.estimate] == ["l_M0", "kT"]


# ---- messages -------------------------------------------------------------------------

#: A trial key (TOML) and what its error says; none shows a Python value.
MESSAGES = {
    "view = true": "view cannot be set in a batch (its own): a batch shows no viewer",
    "no_wait = true": "a batch shows no viewer; view a trial's results with mrsolve view",
    "compare = true": "compare cannot be set in a batch (its own): a batch solves each trial once",
    "debug = true": "for its traceback, solve the trial with mrsolve solve --debug",
    "quiet = true": "quiet cannot be set in a batch (its own): mrsolve batch sets it",
    "t0 = 1979-05-27": "t0 = 1979-05-27 (a date): expected a number or a string",
    "t0 = 1979-05-27T07:32:00": "t0 = 1979-05-27T07:32:00 (a date and time): expected",
    "t0 = 07:32:00": "t0 = 07:32:00 (a time of day): expected a number or a string",
    "formulation = {value = 4}": "formulation = {value = 4} (a table): expected a number",
    "t1 = []": "t1 = [] (an empty list): expected a number or a string",
    "coordinates = []": "coordinates: [] (an empty list) is not allowed; expected at least one",
    "loads = false": "loads = false: expected a value, not true or false",
    "whole = 1": "whole = 1: expected true or false",
    "t0 = nan": "t0: nan is not allowed; expected a finite time",
    "muscles = [1, true]": "muscles = [1, true]: expected a list of names",
    'emg = "e.mot"': "emg and --emg-map go together",
}


@needs_data
def test_messages_show_values_as_the_batch_file_writes_them(tmp_path):
    lines = ["[defaults]"] + [
        f"{k} = {json.dumps(v)}" for k, v in gait_defaults(t0=0.7, t1=1.5).items()
    ]
    for number, key in enumerate(MESSAGES):
        lines += ["", "[[trial]]", f'name = "m{number}"', key]
    (tmp_path / "e.mot").write_text("")
    path = tmp_path / "trials.toml"
    path.write_text("\n".join(lines) + "\n")
    got = read_trials(path)
    for (key, expected), t in zip(MESSAGES.items(), got, strict=True):
        assert isinstance(t, InvalidTrial), key
        assert expected in t.error, (key, t.error)
        for python in (
            "None",
            "True",
            "False",
            "datetime",
            "()",
            "{'",
            "not a mrsolve solve option",
        ):
            assert python not in t.error, (key, t.error)
        if "cannot be set" in t.error:
            assert "batch sets it" not in t.error or key.split()[0] in ("quiet", "out"), t.error


@pytest.mark.parametrize(
    "entry, expected",
    [
        ("t0 = 1", "trial 1: no name; expected a folder name of"),
        ('name = "Müller"', "letters and digits mean ASCII ones (A-Z, a-z, 0-9), not 'ü'"),
        ('name = "x٣"', "not '٣'"),
        ("name = true", "trial 1: name: true is not allowed"),
        ('name = "a/b"', "trial 1: name: 'a/b' is not allowed; expected a folder name"),
    ],
)
def test_trial_names_are_explained(entry, expected, tmp_path, capsys):
    path = tmp_path / "trials.toml"
    path.write_text(f"[[trial]]\n{entry}\n")
    assert main(["batch", str(path), "--out", str(tmp_path / "out")]) == 2
    line = one_error_line(capsys)
    assert expected in line, line
    assert not (tmp_path / "out").exists()


@needs_data
@pytest.mark.parametrize("address", ["garbage", "tcp://127.0.0.1:port", "nope://host:1"])
def test_a_malformed_scheduler_address_is_said_to_be_one(address, tmp_path, capsys):
    path = write_batch(tmp_path, gait_defaults(), [{"name": "a"}])
    started = time.perf_counter()
    with pytest.raises(MrsolveError, match="a malformed address .*expected tcp://HOST:PORT"):
        run_batch(read_trials(path), tmp_path / "out", scheduler=address, progress=False)
    assert main(["batch", str(path), "--out", str(tmp_path / "out"), "--scheduler", address]) == 2
    line = one_error_line(capsys)
    assert f"--scheduler {address}: a malformed address" in line and "within" not in line, line
    assert time.perf_counter() - started < CONNECT_SECONDS
    assert not (tmp_path / "out").exists()


# ---- a trial folder of an earlier run -------------------------------------------------


@needs_data
def test_a_trial_that_fails_this_run_leaves_no_earlier_results(tmp_path):
    """The tester's case: a batch that succeeded, then one trial's motion
    renamed (invalid before any work) and another's window moved outside
    the motion (fails on its worker): neither keeps its old folder, which
    plot would have drawn as the trial's results."""
    trials = [{"name": "kept"}, {"name": "broken"}, {"name": "outside"}]
    defaults = gait_defaults(t0=0.7, t1=1.5)
    out = tmp_path / "out"
    first = run_batch(make_trials(trials, defaults), out, workers=1, progress=False)
    assert first.ok == 3
    changed = [
        {"name": "kept"},
        {"name": "broken", "ik": str(tmp_path / "missing.mot")},
        {"name": "outside", **OUTSIDE},
    ]
    report = run_batch(make_trials(changed, defaults), out, workers=1, progress=False)
    kept, broken, outside = report.rows
    assert kept.status == "ok" and kept.reused
    assert broken.status == outside.status == "failed"
    assert "missing.mot: file not found; removed broken/ (an earlier run's results)" in broken.error
    assert "lies outside the motion" in outside.error
    assert outside.error.endswith("; removed outside/ (an earlier run's results)")
    assert sorted(p.name for p in out.iterdir()) == [
        ".batch.lock",
        "kept",
        "summary.csv",
        "summary.json",
    ]
    rows = {r["trial"]: r for r in json.loads((out / "summary.json").read_text())["rows"]}
    assert rows["broken"]["error"] == broken.error
    # A failure of a trial as defined now (its worker lost, say, with force)
    # keeps its complete folder: those are its results.
    lost = TrialOutcome(TrialRow(trial="kept", status="failed", error="its worker died"))
    (kept_trial,) = make_trials(changed[:1], defaults)
    assert _store(out, lost, kept_trial).error == "its worker died"
    assert completed_row(out, kept_trial) is not None
    # Failing again: nothing more to remove, nothing said.
    again = run_batch(make_trials(changed[1:], defaults), out, workers=1, progress=False)
    assert [r.error for r in again.rows] == [
        f"ik {tmp_path / 'missing.mot'}: file not found",
        outside.error.removesuffix("; removed outside/ (an earlier run's results)"),
    ]


def test_a_folder_of_other_files_is_never_removed(tmp_path):
    out = tmp_path / "out"
    (out / "a").mkdir(parents=True)
    (out / "a" / "notes.txt").write_text("mine")
    failed = TrialOutcome(TrialRow(trial="a", status="failed", error="its worker died"))
    assert _store(out, failed).error == "its worker died"
    assert (out / "a" / "notes.txt").read_text() == "mine"


# ---- no dask noise --------------------------------------------------------------------


@needs_data
def test_the_dashboards_port_taken_says_nothing(tmp_path):
    """dask's default port of its HTTP server, 8787, held by another
    program (another cluster): the batch's stderr stays empty."""
    path = write_batch(tmp_path, gait_defaults(t0=0.7, t1=1.5), [{"name": "a"}])
    holder = socket.socket()
    try:
        holder.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            holder.bind(("0.0.0.0", 8787))
            holder.listen()
        except OSError:
            pass  # taken already
        done = subprocess.run(
            _batch_command(path, tmp_path / "out", "--workers", "1"),
            env=_environment(tmp_path),
            capture_output=True,
            text=True,
            timeout=START_SECONDS,
        )
    finally:
        holder.close()
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""


def _workers_spawned(pgid: int) -> bool:
    """Whether the batch of process group `pgid` has started a worker
    process (beside itself and multiprocessing's resource tracker)."""
    return len(_live(pgid)) > 2


@needs_data
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("when", ["starting", "solving"])
def test_ctrl_c_at_a_terminal_prints_only_interrupted(when, tmp_path):
    """SIGINT to the batch's whole process group, as Ctrl-C at a terminal
    sends it: while the cluster starts (held back until it has, then the
    batch stops) or once a trial is done. Only "interrupted" on stderr,
    exit code 130, no process left; a re-run completes the batch."""
    trials = [{"name": f"w{k}", "t0": 0.5 + 0.05 * k, "t1": 1.5 + 0.05 * k} for k in range(6)]
    defaults = gait_defaults(intervals=20)
    path = write_batch(tmp_path, defaults, trials)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        _batch_command(path, out, "--workers", "2"),
        env=_environment(tmp_path),
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + START_SECONDS
        while time.monotonic() < deadline and proc.poll() is None:
            if when == "starting" and _workers_spawned(proc.pid):
                break
            try:
                if when == "solving" and json.loads((out / "summary.json").read_text())["rows"]:
                    break
            except (OSError, ValueError, KeyError):
                pass
            time.sleep(0.01)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=START_SECONDS)
    finally:
        _stop([proc])
    assert proc.returncode == 130, err
    assert err == "interrupted\n"
    # Interrupted while the cluster started: nothing written yet.
    done = [p.name for p in out.iterdir() if p.is_dir()] if out.exists() else []
    by_name = {t.name: t for t in make_trials(trials, defaults)}
    assert all(completed_row(out, by_name[name]) is not None for name in done)
    report = run_batch(list(by_name.values()), out, workers=2, progress=False)
    assert report.ok == len(trials) and report.reused == len(done)
