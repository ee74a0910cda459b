"""MocoInverse (OpenSim 4.6) on one muscle redundancy problem, for
``benchmarks/vs_moco.py``; imports ``opensim`` and never ``casadi`` (the two
wheels' libcasadi builds cannot share a process).

    python benchmarks/moco_worker.py SPEC.json

SPEC (JSON) names the files, the window, the mesh and the settings below,
and an output folder, into which this writes ``solution.sto`` (the
MocoTrajectory: states, controls) and ``result.json`` (status, iterations,
objective and its terms, wall and CPU times, and the DeGrooteFregly2016
properties of every muscle after the model operators, so the caller can
check that its own problem uses the same constants).

The problem is MocoInverse's own (as in ``shared/tools/moco_inverse_reference.py``:
ModOpAddExternalLoads, ModOpReplaceMusclesWithDeGrooteFregly2016,
ModOpUseImplicitTendonComplianceDynamicsDGF, ModOpAddReserves, kinematics
low-pass filtered by TabOpLowPassFilter), with these changes from the SPEC so
that it is the same problem as mrsolve's:

- ``fiber_damping``: ModOpFiberDampingDGF (the Millard muscles of
  gait10dof18musc carry 0.1 into DGF, the Thelen muscles of gait2392 0;
  mrsolve is given the same value);
- ``keep_muscles``: every other muscle is removed from the model;
- ``reserve_weights``: the MocoControlGoal weight of the reserve of each named
  coordinate; the reserves of all other coordinates get ``other_reserve_weight``
  (0: free, so their residuals do not constrain the muscles);
- ``initial_activation_goal`` false disables MocoInitialActivationGoal
  (a(t0) = e(t0); mrsolve leaves the initial state free);
- ``minimize_aux_derivatives`` false removes the solver's 0.01-weighted
  penalty on the squared tendon-force derivatives (not in mrsolve's cost);
- ``tolerance``: MocoInverse's convergence and constraint tolerances;
- ``transcription``: MocoCasADiSolver's transcription_scheme;
- ``guess``: ``bounds`` (MocoCasADiSolver's default: the middle of each
  variable's bounds, 0 when unbounded) or ``constant``: 0.2 for every
  activation, excitation and normalized tendon force, 0 for the
  tendon-force derivatives and reserves (mrsolve's ``arbitrary`` guess);
- ``max_wall_seconds``: IPOPT's ``max_wall_time``, through an ``ipopt.opt``
  file in the output folder (the working directory of the solve), so that a
  capped run still returns its last iterate.

Timing: ``wall_total`` runs from model processing to the solution (files in,
solution in memory: Moco's own kinematics preparation, model building and
the solve); ``wall_solve`` is ``MocoStudy.solve()`` alone.
"""

from __future__ import annotations

import json
import os
import resource
import sys
import time
from pathlib import Path

import opensim as osim


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _muscle_properties(model) -> dict:
    out = {}
    muscles = model.getMuscles()
    for i in range(muscles.getSize()):
        m = osim.DeGrooteFregly2016Muscle.safeDownCast(muscles.get(i))
        out[m.getName()] = {
            "F_M0": m.get_max_isometric_force(),
            "l_M0": m.get_optimal_fiber_length(),
            "l_Ts": m.get_tendon_slack_length(),
            "alpha0": m.get_pennation_angle_at_optimal(),
            "v_max": m.get_max_contraction_velocity(),
            "tau_a": m.get_activation_time_constant(),
            "tau_d": m.get_deactivation_time_constant(),
            "smoothing": m.get_activation_dynamics_smoothing(),
            "fiber_damping": m.get_fiber_damping(),
            "passive_strain": m.get_passive_fiber_strain_at_one_norm_force(),
            "tendon_strain": m.get_tendon_strain_at_one_norm_force(),
            "active_width_scale": m.get_active_force_width_scale(),
            "min_control": m.get_min_control(),
            "max_control": m.get_max_control(),
            "tendon_compliance": not m.get_ignore_tendon_compliance(),
            "mode": m.get_tendon_compliance_dynamics_mode(),
        }
    return out


def _reserves(model) -> dict[str, str]:
    """Control path of each CoordinateActuator, by coordinate name."""
    out = {}
    acts = model.getActuators()
    for i in range(acts.getSize()):
        a = osim.CoordinateActuator.safeDownCast(acts.get(i))
        if a is not None:
            out[a.getCoordinate().getName()] = a.getAbsolutePathString()
    return out


def _constant_guess(solver, reserves: dict[str, str]):
    """mrsolve's arbitrary guess on Moco's grid: 0.2 for activations,
    normalized tendon forces and muscle excitations, 0 for the rest."""
    guess = solver.createGuess("bounds")
    n = guess.getNumTimes()
    reserve_paths = set(reserves.values())
    for name in guess.getStateNames():
        if name.endswith(("/activation", "/normalized_tendon_force")):
            guess.setState(name, osim.Vector(n, 0.2))
    for name in guess.getControlNames():
        guess.setControl(name, osim.Vector(n, 0.0 if name in reserve_paths else 0.2))
    for name in guess.getDerivativeNames():
        guess.setDerivative(name, osim.Vector(n, 0.0))
    return guess


def run(spec: dict) -> dict:
    out = Path(spec["out"])
    out.mkdir(parents=True, exist_ok=True)
    os.chdir(out)  # IPOPT reads ipopt.opt from the working directory
    opt_lines = []
    if spec.get("max_wall_seconds"):
        opt_lines.append(f"max_wall_time {float(spec['max_wall_seconds'])}")
    Path("ipopt.opt").write_text("\n".join(opt_lines) + "\n")
    osim.Logger.setLevelString(spec.get("log_level", "warn"))

    wall0, cpu0 = time.perf_counter(), _cpu()
    mp = osim.ModelProcessor(spec["model"])
    mp.append(osim.ModOpAddExternalLoads(spec["loads"]))
    mp.append(osim.ModOpReplaceMusclesWithDeGrooteFregly2016())
    mp.append(osim.ModOpUseImplicitTendonComplianceDynamicsDGF())
    if spec.get("fiber_damping") is not None:
        mp.append(osim.ModOpFiberDampingDGF(float(spec["fiber_damping"])))
    mp.append(osim.ModOpAddReserves(float(spec["reserve_optimal_force"])))
    model = mp.process()
    keep = spec.get("keep_muscles")
    if keep is not None:
        keep = set(keep)
        forces = model.updForceSet()
        for i in reversed(range(forces.getSize())):
            if osim.Muscle.safeDownCast(forces.get(i)) and forces.get(i).getName() not in keep:
                forces.remove(i)
        model.finalizeConnections()
    model.initSystem()
    muscles = _muscle_properties(model)
    reserves = _reserves(model)

    inv = osim.MocoInverse()
    inv.setModel(osim.ModelProcessor(model))
    tp = osim.TableProcessor(spec["ik"])
    tp.append(osim.TabOpLowPassFilter(float(spec["cutoff_hz"])))
    tp.append(osim.TabOpUseAbsoluteStateNames())
    inv.setKinematics(tp)
    t0, t1, n = float(spec["t0"]), float(spec["t1"]), int(spec["intervals"])
    inv.set_initial_time(t0)
    inv.set_final_time(t1)
    inv.set_mesh_interval((t1 - t0) / n)
    inv.set_kinematics_allow_extra_columns(True)
    inv.set_convergence_tolerance(float(spec["tolerance"]))
    inv.set_constraint_tolerance(float(spec["tolerance"]))
    if spec.get("max_iterations"):
        inv.set_max_iterations(int(spec["max_iterations"]))
    study = inv.initialize()

    problem = study.updProblem()
    effort = osim.MocoControlGoal.safeDownCast(problem.updGoal("excitation_effort"))
    weights = spec.get("reserve_weights", {})
    other = float(spec.get("other_reserve_weight", 1.0))
    unknown = set(weights) - set(reserves)
    if unknown:
        raise SystemExit(f"no reserve for {', '.join(sorted(unknown))}")
    for coord, path in reserves.items():
        effort.setWeightForControl(path, float(weights.get(coord, other)))
    if not spec.get("initial_activation_goal", True):
        problem.updGoal("initial_activation").setEnabled(False)

    solver = osim.MocoCasADiSolver.safeDownCast(study.updSolver())
    solver.set_num_mesh_intervals(n)
    solver.set_transcription_scheme(spec.get("transcription", "hermite-simpson"))
    if not spec.get("minimize_aux_derivatives", True):
        solver.set_minimize_implicit_auxiliary_derivatives(False)
    if spec.get("parallel") is not None:
        solver.set_parallel(int(spec["parallel"]))
    if spec.get("verbose"):
        solver.set_optim_ipopt_print_level(5)
    else:
        solver.set_verbosity(0)

    if spec.get("guess", "bounds") == "constant":
        solver.resetProblem(study.getProblem())  # the guess needs the (changed) problem
        solver.setGuess(_constant_guess(solver, reserves))

    wall1, cpu1 = time.perf_counter(), _cpu()
    solution = study.solve()
    wall2, cpu2 = time.perf_counter(), _cpu()
    solution.unseal()
    solution.write(str(out / "solution.sto"))
    terms = {}
    try:
        for name in solution.getObjectiveTermNames():
            terms[name] = solution.getObjectiveTerm(name)
    except Exception:  # older MocoTrajectory without named terms
        terms = {}
    result = {
        "success": bool(solution.success()),
        "status": solution.getStatus(),
        "iterations": int(solution.getNumIterations()),
        "objective": float(solution.getObjective()),
        "objective_terms": terms,
        "wall_total": wall2 - wall0,
        "wall_solve": wall2 - wall1,
        "cpu_total": cpu2 - cpu0,
        "cpu_solve": cpu2 - cpu1,
        "max_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "num_mesh_intervals": solver.get_num_mesh_intervals(),
        "transcription": solver.get_transcription_scheme(),
        "muscles": muscles,
        "reserves": reserves,
        "opensim": osim.__version__,
    }
    (out / "result.json").write_text(json.dumps(result, indent=1))
    return result


def main() -> None:
    spec = json.loads(Path(sys.argv[1]).read_text())
    result = run(spec)
    print(
        f"moco: success {result['success']} iterations {result['iterations']} "
        f"objective {result['objective']:.6g} wall {result['wall_total']:.1f} s",
        flush=True,
    )


if __name__ == "__main__":
    main()
