"""What ``mrsolve verify``, ``batch`` and ``estimate`` do with inputs they
cannot use, and with a check that cannot be carried out.

- A verification check whose re-solve cannot be posed (here the limit
  check: a third muscle of the two-muscle problem of test_verification.py,
  its fiber at 2 l_M0 beside a slack tendon, is held by its compliant
  tendon (kT = 35) at the original parameters, while the nearly rigid
  one of kT = 1000 leaves it stretched beyond any force bound) fails with
  the reason, and the other checks still run and report; a solution that
  did not converge is not checked.
- ``mrsolve verify`` refuses the folder of a solve that did not converge,
  and names an estimate's or a batch's folder as such, with the solve
  folders inside it (one line, exit 2, nothing written).
- ``mrsolve batch`` with a scheduler it cannot reach writes nothing: no
  folder, lock or summary; an earlier batch's folder stays as it was.
- A study (``mrsolve estimate``, :class:`mrsolve.ocp.study.Study`) refuses
  trial names that are not plain folder names before any work.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mrsolve.models.exceptions import MrsolveError, OptionError
from mrsolve.muscles import MuscleParameters
from mrsolve.ocp.output import SCHEMA
from mrsolve.ocp.problem import Bounds, MuscleRedundancyProblem, ProblemData, ProblemSpec
from mrsolve.ocp.solver import SolverOptions, solve
from mrsolve.ocp.study import Study
from mrsolve.ocp.verification import verify, verify_solution
from mrsolve.viz.cli import main
from shared_data import DATA, needs_data

QUIET = SolverOptions(verbose=False)
GAIT = DATA / "gait10dof18musc"


def stretched_problem() -> MuscleRedundancyProblem:
    """test_verification's flexor and extensor about one joint, with a third
    muscle (l_Ts = 0.4 m, l_M0 = 0.05 m) of l_MT ~ 0.5 m: its fiber would be
    2 l_M0 along a tendon of slack length."""
    t = np.linspace(0.0, 0.4, 41)  # [s]
    omega = 2 * np.pi / 0.4  # [rad/s]
    q, qd = 0.3 * np.sin(omega * t), 0.3 * omega * np.cos(omega * t)  # [rad], [rad/s]
    arm = np.array([0.04, -0.05, 0.001])  # [m]
    params = MuscleParameters(
        names=("flexor", "extensor", "stretched"),
        F_M0=[1000.0, 1500.0, 300.0],
        l_M0=[0.1, 0.09, 0.05],
        l_Ts=[0.2, 0.25, 0.4],
        alpha0=[0.0, 0.1, 0.0],
        v_Mmax=[1.0, 0.9, 1.0],
    )
    neutral = params.l_Ts + params.l_M0 * np.cos(params.alpha0)  # [m]
    neutral[2] = 0.5
    data = ProblemData(
        t,
        neutral - q[:, None] * arm,
        -qd[:, None] * arm,
        np.broadcast_to(arm[None, :, None], (t.size, 3, 1)).copy(),
        (4.0 + 15.0 * np.sin(omega * t))[:, None],
    )
    return MuscleRedundancyProblem(
        params, ("joint",), data, 0.05, 0.35, bounds=Bounds(activation=(0.0, 1.0))
    )


@pytest.fixture(scope="module")
def stretched():
    problem = stretched_problem()
    sol = solve(problem, formulation=3, intervals=20, options=QUIET)
    assert sol.converged
    return problem, sol


@pytest.mark.filterwarnings("ignore")
def test_a_check_that_cannot_be_carried_out_fails_with_its_reason(stretched, tmp_path):
    problem, sol = stretched
    lines: list[str] = []
    limit, mesh = verify_solution(sol, ("limit", "mesh"), options=QUIET, progress=lines.append)
    assert limit.name == "limit" and not limit.passed
    assert "limit problem" in limit.error and "stretched" in limit.error
    assert limit.outcome == "FAIL (not carried out)"
    assert any("not carried out" in line and "stretched" in line for line in lines)
    # The mesh check still ran, after it.
    assert mesh.name == "mesh" and mesh.error is None and mesh.figures["rms"] > 0
    report = verify(problem, checks=("limit", "mesh"), solutions={3: sol}, options=QUIET)
    assert not report.passed
    data = report.to_json()
    assert data["checks"][0]["error"] == report.checks[0].error
    assert data["checks"][1]["error"] is None
    assert "NOT CARRIED OUT" in report.to_markdown()


def test_an_unconverged_solution_is_not_checked(stretched):
    problem, _ = stretched
    sol = solve(problem, formulation=3, intervals=20, options=QUIET.with_(max_iterations=1))
    assert not sol.converged
    (check,) = verify_solution(sol, options=QUIET)
    assert check.name == "solve" and not check.passed


def _one_error_line(capsys, command: str) -> str:
    captured = capsys.readouterr()
    errors = [line for line in captured.err.splitlines() if not line.startswith("warning: ")]
    assert len(errors) == 1, captured.err
    assert errors[0].startswith(f"mrsolve {command}: error: "), errors[0]
    assert "Traceback" not in captured.err
    return errors[0]


def _contents(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


@needs_data
def test_verify_refuses_a_failed_solve(tmp_path, capsys):
    out = tmp_path / "failed"
    run = ["run", "--example", "gait10dof18musc", "--intervals", "10", "--quiet"]
    assert main([*run, "--max-iterations", "1", "--out", str(out)]) == 1
    capsys.readouterr()
    before = _contents(out)
    assert main(["verify", str(out), "--quiet"]) == 2
    error = _one_error_line(capsys, "verify")
    assert "summary.json" in error and "did not converge" in error
    assert _contents(out) == before


def _summary(folder: Path, schema: str) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "summary.json").write_text(json.dumps({"schema": schema, "version": 1}))


def test_verify_names_an_estimate_or_batch_folder(tmp_path, capsys):
    est = tmp_path / "est"
    _summary(est, "mrsolve-estimation")
    for sub in ("estimation/trial_1", "estimation/trial_2", "validation/trial_3_generic"):
        _summary(est / sub, SCHEMA)
    batch = tmp_path / "bg"
    _summary(batch, "mrsolve-batch")
    _summary(batch / "a", SCHEMA)
    (batch / "b").mkdir()  # a trial that has not run
    cases = [
        (est, "estimate's output folder", [est / "estimation" / "trial_1"]),
        (batch, "batch's output folder", [batch / "a", "trial folders"]),
    ]
    for folder, what, named in cases:
        before = _contents(folder)
        assert main(["verify", str(folder)]) == 2
        error = _one_error_line(capsys, "verify")
        assert str(folder / "summary.json") in error and what in error, error
        assert "older mrsolve" not in error
        for name in named:
            assert str(name) in error, error
        assert _contents(folder) == before


def test_every_folder_of_several_solves_is_known():
    from mrsolve.ocp import from_markers, study
    from mrsolve.ocp.batch import BATCH_SCHEMA
    from mrsolve.ocp.output import COMPOSITE_FOLDERS

    assert {study.SCHEMA, BATCH_SCHEMA, from_markers.SCHEMA} == set(COMPOSITE_FOLDERS)


@needs_data
def test_batch_with_an_unreachable_scheduler_writes_nothing(tmp_path, capsys, monkeypatch):
    from mrsolve.ocp.batch import cluster, make_trials, run_batch

    monkeypatch.setattr(cluster, "CONNECT_SECONDS", 0.5)
    unreachable = "tcp://127.0.0.1:1"
    keys = {
        "model": str(GAIT / "subject01.osim"),
        "ik": str(GAIT / "subject01_walk_IK.mot"),
        "loads": str(GAIT / "subject01_walk_grf.xml"),
        "coordinates": ["hip_flexion_r", "knee_angle_r", "ankle_angle_r"],
        "intervals": 10,
    }
    trials = make_trials([{"name": "a", "t0": 0.7, "t1": 1.0}], keys)
    new = tmp_path / "new"
    with pytest.raises(MrsolveError, match="--scheduler"):
        run_batch(trials, new, scheduler=unreachable, progress=False)
    assert not new.exists()
    earlier = tmp_path / "earlier"
    _summary(earlier, "mrsolve-batch")
    (earlier / ".x.tmp").write_text("a killed batch's leftover")
    before = _contents(earlier)
    with pytest.raises(MrsolveError, match="--scheduler"):
        run_batch(trials, earlier, scheduler=unreachable, progress=False, force=True)
    assert _contents(earlier) == before
    # The command: exit 2, one line, no progress shown.
    batch_file = tmp_path / "batch.toml"
    batch_file.write_text(
        "[defaults]\n"
        + "".join(f"{k} = {json.dumps(v)}\n" for k, v in keys.items())
        + '\n[[trial]]\nname = "a"\nt0 = 0.7\nt1 = 1.0\n'
    )
    capsys.readouterr()
    argv = ["batch", str(batch_file), "--out", str(new), "--scheduler", unreachable]
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert (
        captured.err.startswith("mrsolve batch: error: --scheduler") and "done" not in captured.out
    )
    assert captured.err.count("\n") == 1
    assert not new.exists()


@pytest.mark.parametrize("name", ["../../escaped", "a/b", ".", "..", "", ".hidden", "/abs"])
def test_study_refuses_a_name_that_is_no_folder_name(name):
    spec = ProblemSpec(model="m.osim", motion="ik.mot", coordinates=("knee",))
    with pytest.raises(OptionError, match="trial name"):
        Study(((name, spec),))
    with pytest.raises(OptionError, match="trial name"):
        Study((("trial_1", spec),), ((name, spec),))


def test_study_refuses_two_trials_of_one_name():
    spec = ProblemSpec(model="m.osim", motion="ik.mot", coordinates=("knee",))
    assert Study((("trial_1", spec), ("trial_2", spec))).trials[1][0] == "trial_2"
    with pytest.raises(OptionError, match="different names"):
        Study((("trial_1", spec), ("trial_1", spec)))


@needs_data
def test_estimate_refuses_a_trial_name_outside_its_folder(tmp_path, capsys):
    d = DATA / "us_tracking"
    files = f"ik={d}/trial_1_IK.mot,id={d}/trial_1_ID.mot,us={d}/trial_1_US.mot"
    argv = [
        "estimate",
        "--model", str(d / "model.osim"),
        "--coordinates", "ankle_angle_l",
        "--estimate", "l_M0:med_gas_l",
        "--trial", f"{files},name=../../escaped",
        "--out", str(tmp_path / "esc" / "out"),
    ]  # fmt: skip
    assert main(argv) == 2
    error = _one_error_line(capsys, "estimate")
    assert "trial name" in error and "../../escaped" in error and "folder name" in error
    assert list(tmp_path.iterdir()) == []
