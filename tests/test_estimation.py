"""EMG-informed solving and muscle parameter estimation (issue 15).

- scaled parameters: NumPy and CasADi factors give the same muscle model;
  a scaled tendon stiffness keeps f_t(1) (the MuscleRedundancySolver's
  shift);
- derivatives: with EMG (tracking and bands), measured fiber lengths and
  estimated factors in the problem, the assembled exact derivatives equal
  CasADi's, for one trial and for two trials in one NLP sharing theta;
- identifiability (a twin experiment): gait10dof18musc's right leg solved
  with known parameters (vasti_r's optimal fiber length x 1.25, glut_max_r's
  tendon slack length and soleus_r's tendon stiffness / 1.2: the model's
  values are the truth perturbed by -20 % and +20 %) on a trapezoidal mesh
  of 300 intervals; its fiber lengths (three muscles, in mm) and excitations
  (as EMG, every muscle) written to files; estimated from those files with
  the model's values as the start, on a Radau mesh of 50 intervals: every
  factor within TWIN_TOL of the truth;
- the readers: an EMG map, old-style .mot headers with columns the model
  lacks (us_tracking), EMG and ultrasound files checked;
- bad input on the command line (exit code 2, one line): an EMG channel
  mapped to no muscle of the problem, a channel missing from the file, EMG
  or ultrasound not covering the window, negative or non-normalized EMG,
  fiber lengths in metres, a parameter for a muscle not in the problem.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from mrsolve.kinematics.storage import Table, read_table, sto_text
from mrsolve.models.exceptions import MrsolveError, OptionError
from mrsolve.muscles import MuscleParameters
from mrsolve.muscles.curves import tendon_force_length
from mrsolve.ocp.derivatives import assemble, point_derivatives
from mrsolve.ocp.estimation import Joint
from mrsolve.ocp.examples import example
from mrsolve.ocp.formulations import formulation
from mrsolve.ocp.guess import initial_guess
from mrsolve.ocp.nlp import transcribe
from mrsolve.ocp.parameters import ParameterGroup, parse_group
from mrsolve.ocp.problem import ProblemSpec, build_problem
from mrsolve.ocp.solver import SolverOptions, solve
from mrsolve.ocp.study import fixed_groups
from mrsolve.ocp.tracking import EMGSpec, FiberLengthSpec, read_emg_map
from mrsolve.ocp.transcription import make
from mrsolve.viz.cli import main
from shared_data import DATA, needs_data

pytestmark = needs_data

COORDS = ("hip_flexion_r", "knee_angle_r", "ankle_angle_r")
#: Same derivatives by two routes: round-off relative to the largest entry.
SAME_DERIVATIVE_RTOL = 1e-9
#: The twin experiment's factors recovered within this (relative) [-].
TWIN_TOL = 0.02
#: The twin's truth, relative to the model's values: the model is the truth
#: perturbed by -20 % (vasti_r's l_M0) and +20 % (glut_max_r's l_Ts,
#: soleus_r's kT).
TWIN_TRUTH = np.array([1 / 0.8, 1 / 1.2, 1 / 1.2])
TWIN_GROUPS = (
    ParameterGroup("l_M0", ("vasti_r",), (0.5, 1.5)),
    ParameterGroup("l_Ts", ("glut_max_r",), (0.5, 1.5)),
    ParameterGroup("kT", ("soleus_r",), (0.5, 1.5)),
)
MEASURED = ("vasti_r", "glut_max_r", "soleus_r")
QUIET = SolverOptions(verbose=False)


def _spec(**changes):
    return example("gait10dof18musc").spec(coordinates=COORDS, pad_frames=0, **changes)


def _write(path: Path, times, labels, values) -> Path:
    path.write_text(sto_text(path, Table(np.asarray(times), tuple(labels), np.asarray(values))))
    return path


# ---- parameters -------------------------------------------------------------------


def test_scaled_parameters_numeric_and_symbolic_agree():
    p = MuscleParameters(("a", "b"), [1000.0, 2000.0], [0.1, 0.05], [0.2, 0.3], [0.1, 0.2], 1.0)
    f = np.array([1.1, 0.8])
    numeric = p.scaled(l_M0=f, l_Ts=f[::-1], kT=f)
    theta = ca.SX.sym("f", 2)
    symbolic = p.scaled(l_M0=theta, l_Ts=theta[::-1], kT=theta)
    lt = np.array([1.0, 1.03])
    for key in ("l_M0", "l_Ts", "v_Mmax"):
        value = ca.Function("v", [theta], [getattr(symbolic, key)])(f)
        assert np.allclose(np.asarray(value).ravel(), getattr(numeric, key), rtol=1e-15)
    ft_sym = ca.Function("ft", [theta], [tendon_force_length(ca.DM(lt), symbolic.curves)])(f)
    assert np.allclose(np.asarray(ft_sym).ravel(), tendon_force_length(lt, numeric.curves))
    # The shift keeps the normalized force at lT~ = 1 (paper curve: c2 = 0.995).
    assert np.allclose(tendon_force_length(1.0, numeric.curves), tendon_force_length(1.0, p.curves))
    assert not np.allclose(
        tendon_force_length(1.03, numeric.curves), tendon_force_length(1.03, p.curves)
    )
    assert numeric.subset([1]).curves.kT == pytest.approx([p.curves.kT * 0.8])


def test_parse_group():
    g = parse_group("kT:med_gas_l,lat_gas_l=0.2,1.2")
    assert (g.parameter, g.muscles, g.bounds) == ("kT", ("med_gas_l", "lat_gas_l"), (0.2, 1.2))
    assert parse_group("lM0:soleus_l").parameter == "l_M0"
    for bad in ("kT", "stiffness:soleus_l", "kT:soleus_l=2,1", "kT:soleus_l=a,b"):
        with pytest.raises(OptionError):
            parse_group(bad)


def test_read_emg_map(tmp_path):
    path = tmp_path / "map.toml"
    path.write_text(
        '# comment\nVL_l = ["vas_lat_l", "vas_int_l"]\nTA_l = "tib_ant_l"\nGM_l = med_gas_l\n'
    )
    assert read_emg_map(path) == (
        ("VL_l", ("vas_lat_l", "vas_int_l")),
        ("TA_l", ("tib_ant_l",)),
        ("GM_l", ("med_gas_l",)),
    )
    path.write_text("VL_l vas_lat_l\n")
    with pytest.raises(MrsolveError, match="line 1"):
        read_emg_map(path)


# ---- derivatives ------------------------------------------------------------------


@pytest.fixture(scope="module")
def informed(tmp_path_factory):
    """gait10dof18musc's right leg with synthetic EMG (bands and tracking),
    measured fiber lengths and three estimated factors."""
    tmp = tmp_path_factory.mktemp("informed")
    plain = build_problem(_spec())
    t = np.linspace(plain.solve_t0 - 0.1, plain.solve_t1 + 0.1, 200)
    channels = ("c1", "c2", "c3")
    emg = _write(
        tmp / "emg.sto",
        t,
        channels,
        np.column_stack([0.3 + 0.2 * np.sin(k * t) for k in (3, 5, 7)]),
    )
    us = _write(tmp / "us.sto", t, MEASURED, np.column_stack([80 + 5 * np.sin(t)] * 3))
    mapping = (("c1", ("vasti_r",)), ("c2", ("soleus_r", "gastroc_r")), ("c3", ("tib_ant_r",)))
    spec = _spec(
        emg=EMGSpec(str(emg), mapping, mode="bound", bound=0.2, weight=0.5),
        fiber_lengths=FiberLengthSpec(str(us), 2.0),
        estimate=TWIN_GROUPS,
        activation_weight=0.1,
        averaged_cost=True,
    )
    return build_problem(spec)


def _reference(nlp):
    w, f, g = nlp["x"], nlp["f"], nlp["g"]
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
    lag = lam_f * f + ca.dot(lam_g, g)
    return ca.Function(
        "reference",
        [w, lam_f, lam_g],
        [f, ca.gradient(f, w), g, ca.jacobian(g, w), ca.triu(ca.hessian(lag, w)[0])],
    )


def _same_derivatives(nlp, fns, w, seed):
    dense = [np.asarray(ca.DM(v).full()) for v in _reference(nlp)(w, 0.7, seed)]
    f, grad = (np.asarray(ca.DM(v).full()) for v in fns["grad_f"](w, []))
    g, jac = (np.asarray(ca.DM(v).full()) for v in fns["jac_g"](w, []))
    hess = np.asarray(ca.DM(fns["hess_lag"](w, [], 0.7, seed)).full())
    for mine, ref in zip((f, grad, g, jac, np.triu(hess)), dense, strict=True):
        assert mine.shape == ref.shape
        assert np.abs(mine - ref).max() <= SAME_DERIVATIVE_RTOL * max(np.abs(ref).max(), 1.0)


def _point(t, rng):
    w = initial_guess(t, "arbitrary") * rng.uniform(0.95, 1.05, t.n_w)
    return np.clip(w, t.lbx, t.ubx)


@pytest.mark.parametrize("number", [3, 4])
def test_informed_derivatives(informed, number):
    t = transcribe(informed, formulation(number), make("lgr", 8))
    assert t.layout.n_theta == 3 + 3  # three EMG scales, three factors
    assert "emg_band" in t.layout.path and (t.ubg > 0).any()
    fns = assemble(point_derivatives(t.graph.function), [t])
    rng = np.random.default_rng(number)
    _same_derivatives(t.nlp, fns, _point(t, rng), rng.normal(size=t.n_g))


def test_joint_derivatives(informed):
    theta = ca.MX.sym("theta", 6)
    form = formulation(3)
    trials = tuple(
        transcribe(p, form, make("lgr", n), theta=theta)
        for p, n in ((informed, 6), (informed.with_(t0=0.7, t1=1.2, solved=(0.7, 1.2)), 5))
    )
    joint = Joint(trials, theta)
    fns = assemble([point_derivatives(t.graph.function) for t in trials], trials)
    rng = np.random.default_rng(7)
    w = np.clip(joint.join([_point(t, rng) for t in trials]), joint.lbx, joint.ubx)
    _same_derivatives(joint.nlp, fns, w, rng.normal(size=joint.n_g))


# ---- identifiability ----------------------------------------------------------------


def test_twin_experiment_recovers_the_parameters(tmp_path):
    truth = build_problem(_spec(estimate=fixed_groups(TWIN_GROUPS, TWIN_TRUTH)))
    made = solve(truth, transcription="trapezoidal", intervals=300, options=QUIET)
    assert made.converged
    names = truth.muscles.names
    us = _write(
        tmp_path / "us.sto",
        made.times,
        MEASURED,
        made.fiber_lengths[:, [names.index(m) for m in MEASURED]] * 1e3,
    )
    emg = _write(tmp_path / "emg.sto", made.times, [f"ch_{m}" for m in names], made.excitations)
    spec = _spec(
        estimate=TWIN_GROUPS,
        emg=EMGSpec(str(emg), tuple((f"ch_{m}", (m,)) for m in names), scale=(0.5, 2.0)),
        fiber_lengths=FiberLengthSpec(str(us), 1.0),
        effort_weight=1e-3,
    )
    sol = solve(build_problem(spec), intervals=50, options=QUIET)
    assert sol.converged
    assert np.abs(sol.factors / TWIN_TRUTH - 1).max() < TWIN_TOL, sol.factors


# ---- readers ----------------------------------------------------------------------------


def test_old_mot_header_and_extra_columns():
    folder = DATA / "us_tracking"
    table = read_table(folder / "trial_1_IK.mot")
    assert table.in_degrees  # the old header has no inDegrees line: degrees
    spec = ProblemSpec(
        model=folder / "model.osim",
        motion=folder / "trial_1_IK.mot",
        id_file=folder / "trial_1_ID.mot",
        coordinates=("ankle_angle_l", "knee_angle_l", "hip_flexion_l"),
        fiber_lengths=FiberLengthSpec(folder / "trial_1_US.mot"),
    )
    with pytest.warns(UserWarning, match="knee_vv_r"):
        problem = build_problem(spec)
    # med_gas_l's fascicles, read in mm, held in m
    assert 50e-3 < problem.fiber_lengths.values.min() < problem.fiber_lengths.values.max() < 0.1


# ---- bad input ----------------------------------------------------------------------------


@pytest.fixture
def emg_case(tmp_path):
    """emg_walking's files copied, an EMG map, and the solve arguments."""
    src = DATA / "emg_walking"
    for name in ("ScaledModel.osim", "IK_gait.mot", "ID_gait.sto", "EMG_gait.mot"):
        shutil.copy(src / name, tmp_path / name)
    (tmp_path / "map.txt").write_text("TA_l = tib_ant_l\nVL_l = vas_lat_l, vas_int_l\n")
    argv = [
        "solve",
        "--model", str(tmp_path / "ScaledModel.osim"),
        "--ik", str(tmp_path / "IK_gait.mot"),
        "--id", str(tmp_path / "ID_gait.sto"),
        "--t0", "1.2",
        "--t1", "2.3",
        "--coordinates", "ankle_angle_l,knee_angle_l",
        "--emg", str(tmp_path / "EMG_gait.mot"),
        "--emg-map", str(tmp_path / "map.txt"),
        "--out", str(tmp_path / "out"),
        "--max-iterations", "0",
    ]  # fmt: skip
    return tmp_path, argv


def _refused(capsys, argv, *names):
    rc = main(argv)
    captured = capsys.readouterr()
    assert rc == 2, captured
    # One error line (warnings about the inputs, e.g. us_tracking's extra
    # motion columns, may come before it).
    errors = [line for line in captured.err.splitlines() if not line.startswith("warning: ")]
    assert len(errors) == 1, captured.err
    assert errors[0].startswith(f"mrsolve {argv[0]}: error: "), errors[0]
    for name in names:
        assert name in errors[0], errors[0]
    assert "Traceback" not in captured.err
    return errors[0]


def _edit_emg(folder: Path, change) -> None:
    path = folder / "EMG_gait.mot"
    table = read_table(path)
    data = table.data.copy()
    change(table.times, table.labels, data)
    path.write_text(sto_text(path, Table(table.times, table.labels, data, name="emg")))


def test_emg_channel_to_no_muscle_of_the_problem(capsys, emg_case):
    folder, argv = emg_case
    (folder / "map.txt").write_text("TA_l = tib_ant_l\nGluMed_l = glut_med2_l\n")
    line = _refused(capsys, argv, "glut_med2_l", "GluMed_l")
    (folder / "map.txt").write_text("TA_l = tibialis\n")
    _refused(capsys, argv, "tibialis")
    assert not (folder / "out").exists() or not any((folder / "out").iterdir()), line


def test_emg_channel_missing(capsys, emg_case):
    folder, argv = emg_case
    (folder / "map.txt").write_text("TA_left = tib_ant_l\n")
    _refused(capsys, argv, "EMG_gait.mot", "TA_left")


def test_emg_not_covering_the_window(capsys, emg_case):
    folder, argv = emg_case
    path = folder / "EMG_gait.mot"
    table = read_table(path)
    keep = table.times < 2.0
    path.write_text(
        sto_text(path, Table(table.times[keep], table.labels, table.data[keep], name="emg"))
    )
    _refused(capsys, argv, "EMG_gait.mot", "covers")


def test_negative_emg(capsys, emg_case):
    folder, argv = emg_case

    def negative(times, labels, data):
        data[(times > 1.5) & (times < 1.6), labels.index("TA_l")] = -0.4

    _edit_emg(folder, negative)
    _refused(capsys, argv, "EMG_gait.mot", "TA_l", "-0.4")


def test_emg_not_normalized(capsys, emg_case):
    folder, argv = emg_case

    def millivolts(times, labels, data):
        data[:, labels.index("VL_l")] *= 1000

    _edit_emg(folder, millivolts)
    _refused(capsys, argv, "EMG_gait.mot", "VL_l", "normalized")


def test_parameter_of_a_muscle_not_in_the_problem(capsys, emg_case):
    folder, argv = emg_case
    _refused(capsys, [*argv, "--estimate", "kT:soleus_r=0.5,1.5"], "soleus_r")
    _refused(capsys, [*argv, "--estimate", "stiffness:soleus_l"], "stiffness")


@pytest.fixture
def us_case(tmp_path):
    src = DATA / "us_tracking"
    for name in ("model.osim", "trial_1_IK.mot", "trial_1_ID.mot", "trial_1_US.mot"):
        shutil.copy(src / name, tmp_path / name)
    argv = [
        "solve",
        "--model", str(tmp_path / "model.osim"),
        "--ik", str(tmp_path / "trial_1_IK.mot"),
        "--id", str(tmp_path / "trial_1_ID.mot"),
        "--coordinates", "ankle_angle_l,knee_angle_l,hip_flexion_l",
        "--us", str(tmp_path / "trial_1_US.mot"),
        "--out", str(tmp_path / "out"),
        "--max-iterations", "0",
    ]  # fmt: skip
    return tmp_path, argv


def _edit_us(folder: Path, times=None, scale: float = 1.0, label: str | None = None) -> None:
    path = folder / "trial_1_US.mot"
    table = read_table(path)
    keep = np.ones(table.times.size, bool) if times is None else times(table.times)
    labels = (label,) if label else table.labels
    path.write_text(
        sto_text(path, Table(table.times[keep], labels, table.data[keep] * scale, name="us"))
    )


def test_us_in_metres(capsys, us_case):
    folder, argv = us_case
    _edit_us(folder, scale=1e-3)
    _refused(capsys, argv, "trial_1_US.mot", "metres", "mm")


def test_us_not_covering_the_window(capsys, us_case):
    folder, argv = us_case
    _edit_us(folder, times=lambda t: t > 2.6)
    _refused(capsys, argv, "trial_1_US.mot", "covers")


def test_us_column_of_no_muscle(capsys, us_case):
    folder, argv = us_case
    _edit_us(folder, label="gastrocnemius")
    _refused(capsys, argv, "gastrocnemius")


# ---- mrsolve estimate -------------------------------------------------------------------


def test_the_us_tracking_example_builds():
    # `mrsolve run --example us_tracking` (the solves themselves take a minute,
    # benchmarks/estimation_speed.py runs them).
    from mrsolve.ocp.examples import STUDIES

    study = STUDIES["us_tracking"]()
    assert [name for name, _ in study.trials] == ["trial_1", "trial_2", "trial_4"]
    assert [name for name, _ in study.validation] == ["trial_3", "trial_5"]
    assert all(Path(spec.motion).is_file() for _, spec in study.trials + study.validation)


def test_estimate_command(tmp_path, capsys):
    """Two estimation trials (halves of us_tracking's trial 1) and a
    held-out one (part of trial 2): the folder's summary carries the
    parameters and the validation, and model_estimated.osim the estimated
    optimal fiber length."""
    import json

    from mrsolve.models.osim import read_osim

    d = DATA / "us_tracking"

    def trial(i, t0, t1):
        files = f"ik={d}/trial_{i}_IK.mot,id={d}/trial_{i}_ID.mot,us={d}/trial_{i}_US.mot"
        return f"{files},t0={t0},t1={t1}"

    out = tmp_path / "out"
    argv = [
        "estimate",
        "--model", str(d / "model.osim"),
        "--coordinates", "ankle_angle_l,knee_angle_l",
        "--muscles", "med_gas_l,lat_gas_l,soleus_l,tib_ant_l,bifemsh_l,vas_lat_l,rect_fem_l",
        "--trial", trial(1, 2.45, 2.95),
        "--trial", trial(1, 3.0, 3.5),
        "--validate", trial(2, 3.7, 4.2),
        "--estimate", "l_M0:med_gas_l=0.7,1.5",
        "--out", str(out),
        "--quiet",
    ]  # fmt: skip
    assert main(argv) == 0, capsys.readouterr()
    summary = json.loads((out / "summary.json").read_text())
    (row,) = summary["parameters"]
    assert row["muscle"] == "med_gas_l" and row["parameter"] == "l_M0"
    assert row["estimated"] == pytest.approx(row["generic"] * row["factor"])
    check = summary["validation"]["trial_3"]
    assert check["fiber_length_rms_generic"] > 0 and check["fiber_length_rms_estimated"] > 0
    model = read_osim(out / "model_estimated.osim")
    assert model.muscle("med_gas_l").optimal_fiber_length == pytest.approx(row["estimated"])
    assert (out / "estimation" / "trial_1" / "summary.json").is_file()
    assert (out / "validation" / "trial_3_estimated" / "summary.json").is_file()


def test_estimate_command_bad_input(tmp_path, capsys):
    d = DATA / "us_tracking"
    base = [
        "estimate",
        "--model", str(d / "model.osim"),
        "--coordinates", "ankle_angle_l",
        "--estimate", "l_M0:med_gas_l",
        "--out", str(tmp_path / "out"),
    ]  # fmt: skip
    _refused(capsys, [*base, "--trial", f"id={d}/trial_1_ID.mot"], "ik=")
    _refused(capsys, [*base, "--trial", f"ik={d}/trial_1_IK.mot,speed=3"], "speed=3")
    good = f"ik={d}/trial_1_IK.mot,id={d}/trial_1_ID.mot,us={d}/trial_1_US.mot"
    _refused(capsys, [*base, "--trial", good, "--validate", f"ik={d}/trial_2_IK.mot"], "us=FILE")
    assert not (tmp_path / "out").exists()
