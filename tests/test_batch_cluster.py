"""Batches on real dask clusters: a LocalCluster of 2 worker processes, and a
``dask scheduler`` with ``dask worker`` processes that the test starts on
127.0.0.1 (free ports) and stops; each batch with bad trials among good
ones. Also: an interrupted batch leaves no half-written trial folder and no
process behind, and the converted-model cache filled by several processes at
once holds whole files."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import distributed  # noqa: F401  (the test extra installs dask[distributed])
import pytest
from mrsolve.models.conversion_reader import read_conversion
from mrsolve.models.osim import read_osim
from mrsolve.ocp import SolverOptions, build_problem, read_result, solve
from mrsolve.ocp.batch import (
    COLUMNS,
    WORKER_ENV,
    InvalidTrial,
    completed_row,
    make_trials,
    run_batch,
)
from mrsolve.viz.cli import main
from shared_data import DATA, needs_data
from test_batch import GAIT, gait_defaults, write_batch

#: Starting a scheduler or workers, and a batch's end after a signal [s].
START_SECONDS = 60.0
#: A worker solves the same NLP as this process; only the BLAS threads differ
#: (one per worker), which may change MUMPS's rounding, not the optimum.
OBJECTIVE_RTOL = 1e-8

GOOD = [
    {"name": "cycle", "t0": 0.618, "t1": 1.853},
    {"name": "early", "t0": 0.5, "t1": 1.4},
    {"name": "late_f4", "t0": 0.9, "t1": 1.9, "formulation": 4},
    {"name": "mid_trapezoidal", "t0": 0.7, "t1": 1.6, "transcription": "trapezoidal"},
]
BAD = [
    # Fails on its worker: the window lies outside the motion (0 to 2.5 s).
    {"name": "outside", "t0": 2.2, "t1": 3.0},
    # Invalid before any work: a key that is no solve option.
    {"name": "typo", "formulaton": 4},
]
#: Stopped by IPOPT far from the optimum: a failed solve, with its folder.
STOPPED = {"name": "stopped", "t0": 0.618, "t1": 1.853, "max-iterations": 3}


class Recorder:
    """Keeps every progress status a batch reports."""

    def __init__(self):
        self.statuses = []

    def __call__(self, status):
        self.statuses.append(status)


def _check_summary(out: Path, report, names) -> list[dict]:
    rows = json.loads((out / "summary.json").read_text())
    assert rows["schema"] == "mrsolve-batch" and rows["complete"] is True
    assert [r["trial"] for r in rows["rows"]] == names
    csv = (out / "summary.csv").read_text().splitlines()
    header = csv[0].split(",")
    assert header == list(COLUMNS) == rows["columns"]
    for column in ("trial", "status", "objective", "iterations", "max_reserve", "error"):
        assert column in header
    assert [c for c in header if c.endswith("_seconds")] == [
        "build_seconds",
        "solve_seconds",
        "wall_seconds",
        "cpu_seconds",
    ]
    assert len(csv) == 1 + len(names)
    assert [r.trial for r in report.rows] == names
    return rows["rows"]


@needs_data
def test_local_cluster_two_workers(tmp_path):
    tables = [*GOOD, *BAD, STOPPED]
    path = write_batch(tmp_path, gait_defaults(), tables)
    trials = make_trials(tables, gait_defaults())
    out = tmp_path / "out"
    progress = Recorder()
    report = run_batch(trials, out, workers=2, progress=progress)
    names = [t["name"] for t in tables]
    rows = _check_summary(out, report, names)
    assert report.workers == 2
    by = {r.trial: r for r in report.rows}
    for t in GOOD:
        r = by[t["name"]]
        assert r.status == "ok" and r.ipopt_status == "Solve_Succeeded", r
        assert r.iterations > 0 and r.objective > 0 and r.max_reserve >= 0
        assert r.solve_seconds > 0 and r.wall_seconds >= r.solve_seconds
        result = read_result(out / t["name"])
        assert result.summary["objective"] == r.objective
        assert result.summary["batch"]["trial"] == t["name"]
        assert not any("OMP_NUM_THREADS" in w for w in r.warnings)  # WORKER_ENV applied
    assert by["outside"].status == "failed" and "lies outside the motion" in by["outside"].error
    assert by["typo"].status == "failed" and "did you mean 'formulation'" in by["typo"].error
    assert not (out / "outside").exists() and not (out / "typo").exists()
    assert rows[names.index("outside")]["error"] == by["outside"].error
    stopped = by["stopped"]
    assert stopped.status == "failed" and stopped.ipopt_status == "Maximum_Iterations_Exceeded"
    assert stopped.error.startswith("IPOPT: Maximum_Iterations_Exceeded; worst: ")
    assert not read_result(out / "stopped").converged  # its folder, with the last iterate
    # Both workers solved, and each loaded the model and motion at most once.
    solved = [r for r in report.rows if r.worker]
    assert len({r.worker for r in solved}) == 2
    loads = Counter(r.worker for r in solved if r.motion_cached is False)
    assert set(loads.values()) == {1}, loads
    # The progress: counts add up, at most 2 running, the last one complete.
    for s in progress.statuses:
        assert s.ok + s.failed + s.running + s.queued == s.total and s.running <= 2
    last = progress.statuses[-1]
    assert last.complete and (last.ok, last.failed) == (4, 3)
    # The worker solved the problem this process solves.
    spec = trials[0].spec
    here = solve(build_problem(spec), intervals=10, options=SolverOptions(verbose=False))
    assert by["cycle"].objective == pytest.approx(here.objective, rel=OBJECTIVE_RTOL)

    # Re-run: the complete trials are skipped (no cluster for them), also the
    # one IPOPT stopped; those that failed without results are tried again;
    # --force redoes one.
    again = run_batch(make_trials(GOOD[:2], gait_defaults()), out, progress=False)
    assert again.reused == 2 and again.workers == 0
    assert [r.objective for r in again.rows] == [by["cycle"].objective, by["early"].objective]
    assert main(["batch", str(path), "--out", str(out), "--workers", "2"]) == 1
    redone = json.loads((out / "summary.json").read_text())["rows"]
    assert [r["reused"] for r in redone] == [True] * 4 + [False] * 2 + [True]
    forced = run_batch(
        make_trials(GOOD[:1], gait_defaults()), out, workers=1, force=True, progress=False
    )
    assert forced.reused == 0
    assert forced.rows[0].objective == pytest.approx(by["cycle"].objective, rel=OBJECTIVE_RTOL)


def _live(pgid: int) -> list[str]:
    """Processes of process group `pgid` that are not zombies."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            found.append(stat.parent.name)
    return found


def _stop(procs: list[subprocess.Popen]) -> None:
    """Stop processes started in sessions of their own, and check that none
    of theirs is left."""
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    deadline = time.monotonic() + START_SECONDS
    for p in procs:
        try:
            p.wait(timeout=max(deadline - time.monotonic(), 0.1))
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    for p in procs:
        while _live(p.pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = _live(p.pid)
        if left:
            os.killpg(p.pid, signal.SIGKILL)
        assert not left, f"processes of {p.args[:4]} left running: {left}"


def _environment(tmp_path: Path) -> dict:
    env = dict(os.environ)
    env.update(WORKER_ENV)
    env["MRSOLVE_CACHE"] = str(tmp_path / "cache")
    return env


def _dask(*args) -> list[str]:
    return [sys.executable, "-m", "dask", *args]


@needs_data
def test_dask_scheduler_and_workers(tmp_path, capsys):
    env = _environment(tmp_path)
    file = tmp_path / "scheduler.json"
    procs = []
    try:
        procs.append(
            subprocess.Popen(
                _dask("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard")
                + ["--scheduler-file", str(file)],
                env=env,
                start_new_session=True,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
        deadline = time.monotonic() + START_SECONDS
        while not file.is_file() and time.monotonic() < deadline:
            assert procs[0].poll() is None, "dask scheduler ended"
            time.sleep(0.1)
        address = json.loads(file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    _dask("worker", address, "--nthreads", "1", "--host", "127.0.0.1")
                    + ["--no-dashboard", "--local-directory", str(tmp_path / "scratch")],
                    env=env,
                    start_new_session=True,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
        path = write_batch(tmp_path, gait_defaults(), GOOD[:3] + BAD)
        out = tmp_path / "out"
        code = main(
            ["batch", str(path), "--out", str(out), "--scheduler", address, "--workers", "2"]
        )
        printed = capsys.readouterr()
        assert code == 1, printed
        assert "batch: 3 of 5 trials ok, 2 failed (outside, typo)" in printed.out
        summary = json.loads((out / "summary.json").read_text())
        assert summary["cluster"] == address and summary["workers"] == 2
        rows = {r["trial"]: r for r in summary["rows"]}
        assert [rows[t["name"]]["status"] for t in GOOD[:3]] == ["ok"] * 3
        assert {rows[t["name"]]["worker"] for t in GOOD[:3]} <= {
            r["worker"] for r in summary["rows"] if r["worker"]
        }
        assert len({r["worker"] for r in summary["rows"] if r["worker"]}) == 2
        assert rows["outside"]["status"] == "failed" and rows["typo"]["status"] == "failed"
        for t in GOOD[:3]:
            assert read_result(out / t["name"]).converged
    finally:
        _stop(procs)


def _interrupted_batch(tmp_path: Path, path: Path, out: Path) -> subprocess.Popen:
    """`mrsolve batch` in a session of its own, sent SIGINT once its first
    trial is in the summary."""
    cmd = [sys.executable, "-m", "mrsolve.viz.cli", "batch", str(path), "--out", str(out)]
    proc = subprocess.Popen(
        cmd,
        env=_environment(tmp_path),
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    deadline = time.monotonic() + START_SECONDS
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            if json.loads((out / "summary.json").read_text())["rows"]:
                break
        except (OSError, ValueError, KeyError):
            pass
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    return proc


@needs_data
def test_interrupted_batch_leaves_whole_folders_only(tmp_path):
    trials = [{"name": f"w{k}", "t0": 0.5 + 0.05 * k, "t1": 1.5 + 0.05 * k} for k in range(8)]
    path = write_batch(tmp_path, gait_defaults(intervals=20), trials)
    out = tmp_path / "out"
    out.mkdir()
    # What a batch killed while renaming a folder into place leaves behind.
    (out / ".w0.new.abc123").mkdir()
    (out / ".w0.new.abc123" / "activations.sto").write_text("half")
    (out / ".summary.json.x1y2.tmp").write_text("{")
    (out / "summary.json").write_text('{"schema": "mrsolve-batch", "rows": []}')
    proc = _interrupted_batch(tmp_path, path, out)
    try:
        printed, _ = proc.communicate(timeout=START_SECONDS)
    finally:
        _stop([proc])
    assert proc.returncode == 130, printed
    assert "interrupted" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["pending"], summary
    assert not [p.name for p in out.iterdir() if p.name.startswith(".") and p.name != ".batch.lock"]
    by_name = {t.name: t for t in make_trials(trials, gait_defaults(intervals=20))}
    folders = [p for p in out.iterdir() if p.is_dir()]
    assert {p.name for p in folders} == {r["trial"] for r in summary["rows"]}
    for folder in folders:  # each whole, and the trial's
        assert completed_row(out, by_name[folder.name]) is not None, folder.name
    # Run again: the finished ones are skipped, the rest solved.
    report = run_batch(list(by_name.values()), out, workers=2, progress=False)
    assert report.ok == len(trials) and report.reused == len(folders)


def test_converted_model_cache_filled_by_several_processes_at_once(tmp_path):
    """Three processes convert one model into an empty cache at the same
    moment: each gets whole files, the same as the others'."""
    model = Path(__file__).parent / "data" / "wrapping.osim"
    if DATA.is_dir():  # with bone meshes: more files, a longer race
        model = GAIT / "subject01.osim"
    go = tmp_path / "go"
    code = (
        "import json, sys, time\n"
        "from pathlib import Path\n"
        "from mrsolve.models.convert import cached_conversion\n"
        f"while not Path({str(go)!r}).exists(): time.sleep(0.005)\n"
        f"c = cached_conversion({str(model)!r})\n"
        "print(json.dumps([str(c.urdf), str(c.muscles), [str(m) for m in c.meshes]]))\n"
    )
    env = _environment(tmp_path)
    procs = [
        subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)
        for _ in range(3)
    ]
    time.sleep(2.0)  # all three imported and waiting
    go.touch()
    results = [json.loads(p.communicate(timeout=START_SECONDS)[0]) for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert results[0] == results[1] == results[2]
    urdf, muscles, meshes = results[0]
    folder = Path(urdf).parent
    assert not [p for p in folder.rglob("*") if p.name.endswith(".tmp")]
    converted = read_conversion(urdf, muscles)
    assert converted.muscle_names == read_osim(model).muscle_names
    assert sorted(str(p) for p in (folder / "meshes").glob("*.stl")) == sorted(meshes)
    # Converted again in one process: the same bytes.
    again = tmp_path / "again"
    env["MRSOLVE_CACHE"] = str(again)
    done = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
    )
    urdf2, muscles2, _ = json.loads(done.stdout)
    assert Path(urdf2).read_bytes() == Path(urdf).read_bytes()
    assert Path(muscles2).read_bytes() == Path(muscles).read_bytes()


def test_invalid_trials_alone_need_no_cluster(tmp_path):
    report = run_batch([InvalidTrial("a", "unknown key 'x'")], tmp_path / "out", progress=False)
    assert report.workers == 0 and report.failed == 1
    assert report.rows[0].error == "unknown key 'x'"


def test_local_cluster_runs_with_mrsolves_dask_settings():
    """mrsolve's own LocalCluster: its scheduler and each worker process see
    LOCAL_CONFIG (no stack-sampling profiler, no work stealing), and the
    caller's settings are back afterwards."""
    from mrsolve.ocp.batch.cluster import LOCAL_CONFIG, _client

    def settings():
        import dask

        return {k: dask.config.get(k) for k in LOCAL_CONFIG}

    before = settings()
    with _client(2, None) as client:
        on_workers = client.run(settings)
        assert len(on_workers) == 2
        for seen in on_workers.values():
            assert seen == LOCAL_CONFIG
        assert client.run_on_scheduler(settings) == LOCAL_CONFIG
        assert "stealing" not in client.run_on_scheduler(
            lambda dask_scheduler: list(dask_scheduler.extensions)
        )
    assert settings() == before
