"""Independent blocks of a problem (:mod:`mrsolve.ocp.blocks`) on
gait10dof18musc with both legs balanced (18 muscles, 6 coordinates).

- the blocks are the two legs; one muscle spanning a coordinate of the other
  leg joins them into one block; the right leg alone is one block;
- the blocks' variables and constraints partition the whole NLP's, and the
  whole NLP's constraints and cost at any point are the blocks' put
  together (the whole NLP is the direct sum of the blocks');
- solving the blocks one after the other reaches the optimum of the whole
  problem solved at once: same objective, activations and multipliers;
- ``mrsolve solve`` solves in blocks and lists them in summary.json;
  ``--whole`` solves one NLP.
"""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest
from mrsolve.ocp.blocks import blocks, subproblem
from mrsolve.ocp.examples import example
from mrsolve.ocp.formulations import formulation
from mrsolve.ocp.nlp import transcribe
from mrsolve.ocp.output import solution_summary
from mrsolve.ocp.problem import build_problem
from mrsolve.ocp.solver import SolverOptions, solve
from mrsolve.ocp.transcription import make
from mrsolve.viz.cli import main

LEG = ("hip_flexion", "knee_angle", "ankle_angle")
BOTH_LEGS = tuple(f"{c}_{side}" for side in "rl" for c in LEG)
#: Mesh intervals (enough for two IPOPT solves to be compared).
INTERVALS = 30
#: The NLP functions of the whole problem and of its blocks are the same
#: expressions, evaluated in another order: round-off only.
EVAL_TOL = 1e-10
#: Two IPOPT runs (tolerance 1e-6) to the same optimum of the same NLP, one
#: of them split in two: objectives within 1e-7 relative (seen: 9e-10),
#: activations (seen: RMS 1.8e-8) and constraint multipliers (seen: largest
#: difference 9e-7 against a largest multiplier of 0.11) as IPOPT's tolerance
#: leaves them.
SAME_OBJECTIVE_RTOL = 1e-7
SAME_ACTIVATION_RMS = 1e-4
SAME_MULTIPLIER_TOL = 1e-4


@pytest.fixture(scope="module")
def problem():
    return build_problem(example("gait10dof18musc").spec(coordinates=BOTH_LEGS))


def test_blocks_are_the_legs(problem):
    parts = blocks(problem)
    assert len(parts) == 2
    for block, side in zip(parts, "rl", strict=True):
        names = [problem.muscles.names[i] for i in block.muscles]
        assert names and all(n.endswith(f"_{side}") for n in names)
        assert [problem.coordinates[j] for j in block.coordinates] == [f"{c}_{side}" for c in LEG]
    right = subproblem(problem, parts[0])
    assert len(blocks(right)) == 1
    assert right.n_muscles == 9 and right.coordinates == BOTH_LEGS[:3]


def test_a_muscle_across_the_legs_joins_them(problem):
    arms = problem.data.moment_arm.copy()
    arms[:, 0, BOTH_LEGS.index("knee_angle_l")] = 0.01
    d = problem.data
    joined = problem.with_(
        data=type(d)(d.times, d.length, d.velocity, arms, d.torque),
    )
    (only,) = blocks(joined)
    assert only.muscles.tolist() == list(range(18))
    assert only.coordinates.tolist() == list(range(6))


@pytest.mark.parametrize("number", [1, 3, 4])
def test_whole_nlp_is_the_sum_of_the_blocks(problem, number):
    form = formulation(number)
    tr = make("lgr", 5, 3)
    t = transcribe(problem, form, tr)
    n_w, n_g = t.nlp["x"].numel(), t.nlp["g"].numel()
    parts = blocks(problem)
    iw = np.concatenate([t.layout.variable_index(b.muscles, b.coordinates) for b in parts])
    ig = np.concatenate([t.layout.constraint_index(b.muscles, b.coordinates) for b in parts])
    assert np.array_equal(np.sort(iw), np.arange(n_w))
    assert np.array_equal(np.sort(ig), np.arange(n_g))

    rng = np.random.default_rng(0)
    w = rng.uniform(np.maximum(t.lbx, -1.0), np.minimum(t.ubx, 1.0))
    whole = ca.Function("whole", [t.nlp["x"]], [t.nlp["f"], t.nlp["g"]])
    f_all, g_all = (np.asarray(v).ravel() for v in whole(w))
    f_sum = 0.0
    for b in parts:
        tb = transcribe(subproblem(problem, b), form, tr)
        fb, gb = ca.Function("b", [tb.nlp["x"]], [tb.nlp["f"], tb.nlp["g"]])(
            w[t.layout.variable_index(b.muscles, b.coordinates)]
        )
        np.testing.assert_allclose(
            np.asarray(gb).ravel(),
            g_all[t.layout.constraint_index(b.muscles, b.coordinates)],
            rtol=EVAL_TOL,
            atol=EVAL_TOL,
        )
        np.testing.assert_allclose(tb.lbx, t.lbx[t.layout.variable_index(b.muscles, b.coordinates)])
        f_sum += float(fb)
    assert f_sum == pytest.approx(float(f_all[0]), rel=EVAL_TOL)


def test_blocks_reach_the_whole_problems_optimum(problem, record_property):
    quiet = SolverOptions(verbose=False)
    split = solve(problem, intervals=INTERVALS, options=quiet)
    whole = solve(
        problem, intervals=INTERVALS, options=SolverOptions(verbose=False, decompose=False)
    )
    assert split.converged and whole.converged
    assert len(split.blocks) == 2 and not whole.blocks
    assert split.iterations == max(b.iterations for b in split.blocks)
    assert split.objective == pytest.approx(sum(b.objective for b in split.blocks), rel=1e-12)
    record_property("iterations", [b.iterations for b in split.blocks] + [whole.iterations])
    assert split.objective == pytest.approx(whole.objective, rel=SAME_OBJECTIVE_RTOL)
    rms = float(np.sqrt(np.mean((split.activations - whole.activations) ** 2)))
    record_property("activation_rms", rms)
    assert rms < SAME_ACTIVATION_RMS
    assert np.abs(split.lam_g - whole.lam_g).max() < SAME_MULTIPLIER_TOL
    summary = solution_summary(split)
    assert [b["muscles"] for b in summary["blocks"]] == [9, 9]


@pytest.mark.parametrize("whole", [False, True])
def test_cli_solve_blocks_or_whole(tmp_path, capsys, whole):
    ex = example("gait10dof18musc")
    out = tmp_path / "solve"
    args = [
        "solve",
        "--model",
        str(ex.path("model")),
        "--ik",
        str(ex.path("ik")),
        "--loads",
        str(ex.path("loads")),
        "--coordinates",
        ",".join(BOTH_LEGS),
        "--t0",
        str(ex.t0),
        "--t1",
        str(ex.t1),
        "--intervals",
        str(INTERVALS),
        "--quiet",
        "--out",
        str(out),
        *(["--whole"] if whole else []),
    ]
    assert main(args) == 0
    printed = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["converged"] is True
    assert len(summary["muscles"]) == 18
    if whole:
        assert summary["blocks"] == [] and "blocks:" not in printed
    else:
        assert [b["coordinates"] for b in summary["blocks"]] == [
            list(BOTH_LEGS[:3]),
            list(BOTH_LEGS[3:]),
        ]
        assert "(blocks: " in printed
