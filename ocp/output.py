"""A solve's output folder: the one module that writes it, reads it and
rebuilds its problem.

A folder holds OpenSim ``.sto`` tables and ``summary.json``, whose
``"schema"`` and ``"version"`` say how to read it (:data:`SCHEMA`,
:data:`VERSION`). Version 1:

- ``kind``: ``solve`` (direct collocation) or ``static`` (static
  optimization);
- ``problem``: the :class:`~mrsolve.ocp.problem.ProblemSpec` (files, window,
  coordinates, bounds, weights, time constants), from which the problem is
  rebuilt (:func:`problem_from_summary`);
- ``constants``: the constants the solved problem had (to check a rebuild);
- the settings (``formulation``, ``transcription``, ``degree``,
  ``intervals``, ``guess``) and the outcome (``converged``,
  ``ipopt_status``, ``iterations``, ``objective``, ``max_abs_reserve``,
  times, ``blocks``), plus ``muscles``, ``coordinates``, ``t0``, ``t1``,
  ``solved_t0``, ``solved_t1``.

A solve that did not converge writes no result files: its last iterate
goes under ``failed_iterate/`` (the same tables), and ``summary.json``
says why (``diagnosis``: the largest constraint violations and the active
bounds at that iterate, :mod:`mrsolve.ocp.diagnostics`; a static
optimization's adds the frames that cannot balance and the reserve bound
they need, :class:`~mrsolve.ocp.static_optimization.StaticDiagnosis`).

A solve replaces the whole folder (:func:`mrsolve.models.files.replace_folder`):
nothing of an earlier solve stays behind, an interrupted one leaves the old
results whole, and a folder that is not an output folder is never
overwritten. Later additions (verification reports, figures) go in with
:func:`add_files`, each file atomically.
"""

from __future__ import annotations

import json
import re
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from mrsolve.kinematics.storage import Table, read_table, sto_text
from mrsolve.models.exceptions import DataFileError, MrsolveError, OptionError
from mrsolve.models.files import ensure_folder, replace_folder, write_atomic

from .problem import MuscleRedundancyProblem, ProblemSpec, build_problem
from .solution import Solution

if TYPE_CHECKING:
    from .static_optimization import StaticSolution

__all__ = [
    "SCHEMA",
    "VERSION",
    "Result",
    "problem_record",
    "solution_tables",
    "solution_summary",
    "informed_record",
    "static_tables",
    "static_summary",
    "solution_files",
    "write_solution",
    "write_static",
    "add_files",
    "read_result",
    "is_output_folder",
    "check_output_folder",
    "foreign_entries",
    "replace_output",
    "problem_from_summary",
    "solve_settings",
    "static_result",
    "ESTIMATION_SCHEMA",
    "BATCH_SCHEMA",
    "check_folder_name",
]

SCHEMA = "mrsolve-output"
VERSION = 1
SUMMARY = "summary.json"
#: The model with a solve's estimated parameters (only with ``estimate``).
ESTIMATED_MODEL = "model_estimated.osim"
#: Where a failed solve's last iterate goes (never under a result's names).
FAILED_ITERATE = "failed_iterate"

#: ``"schema"`` of the summaries of the folders that hold several solves:
#: ``mrsolve estimate``'s (:mod:`mrsolve.ocp.study`) and ``mrsolve batch``'s
#: (:mod:`mrsolve.ocp.batch`).
ESTIMATION_SCHEMA = "mrsolve-estimation"
BATCH_SCHEMA = "mrsolve-batch"
FROM_MARKERS_SCHEMA = "mrsolve-from-markers"
#: Those folders by schema: what a reader expecting one solve is told they
#: are, and what the solve folders inside are called
#: (``FROM_MARKERS_SCHEMA`` is :mod:`mrsolve.ocp.from_markers`'s).
COMPOSITE_FOLDERS = {
    ESTIMATION_SCHEMA: ("an estimate's output folder (mrsolve estimate)", "trials' solve folders"),
    BATCH_SCHEMA: ("a batch's output folder (mrsolve batch)", "trial folders"),
    FROM_MARKERS_SCHEMA: ("a from-markers folder (mrsolve from-markers)", "solve folders"),
}
#: What the name of a folder inside an output folder (a trial's) may be:
#: one plain folder name, never a path, '.', '..' or hidden.
FOLDER_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
FOLDER_NAME_RULE = (
    "a folder name of ASCII letters and digits, '.', '_' and '-', starting with an ASCII "
    "letter or digit (at most 100 characters)"
)

#: Tables a folder may hold, by name without ``.sto``.
TABLES = (
    "excitations",
    "activations",
    "tendon_forces",
    "normalized_tendon_forces",
    "fiber_lengths",
    "reserves",
)
#: Those a static optimization writes.
STATIC_TABLES = ("activations", "tendon_forces", "reserves")


# ---- writing --------------------------------------------------------------------


def _constants(problem: MuscleRedundancyProblem) -> dict:
    return {
        "weight": problem.weight,
        "max_reserve": problem.max_reserve,
        "tendon_force_scale": problem.tendon_force_scale,
        "tau_a": problem.muscles.tau_a.tolist(),
        "tau_d": problem.muscles.tau_d.tolist(),
        "kT": problem.muscles.curves.kT,
        "bounds": problem.bounds.to_dict(),
    }


def problem_record(problem: MuscleRedundancyProblem) -> dict:
    """What a summary (or a report) records of a problem: its spec, its
    constants, muscles, coordinates and windows."""
    return {
        "problem": None if problem.spec is None else problem.spec.resolved().to_dict(),
        "constants": _constants(problem),
        "muscles": list(problem.muscles.names),
        "coordinates": list(problem.coordinates),
        "t0": problem.t0,
        "t1": problem.t1,
        "solved_t0": problem.solve_t0,
        "solved_t1": problem.solve_t1,
        "path_switches": list(problem.path_switches),
    }


def _header(kind: str, problem: MuscleRedundancyProblem) -> dict:
    return {"schema": SCHEMA, "version": VERSION, "kind": kind, **problem_record(problem)}


def solution_tables(sol: Solution) -> dict[str, Table]:
    """The result tables of a solution, by file name."""
    t = sol.times
    mus = tuple(sol.problem.muscles.names)
    rlab = tuple(f"{c}_reserve" for c in sol.problem.coordinates)
    return {
        "excitations.sto": Table(t, mus, sol.excitations, name="excitations"),
        "activations.sto": Table(t, mus, sol.activations, name="activations"),
        "tendon_forces.sto": Table(t, mus, sol.tendon_forces, name="tendon_forces"),
        "normalized_tendon_forces.sto": Table(
            t, mus, sol.normalized_tendon_forces, name="normalized_tendon_forces"
        ),
        "fiber_lengths.sto": Table(t, mus, sol.fiber_lengths, name="fiber_lengths"),
        "reserves.sto": Table(t, rlab, sol.reserves, name="reserves"),
    }


def static_tables(so: StaticSolution) -> dict[str, Table]:
    """The result tables of a static optimization, by file name."""
    rlab = tuple(f"{c}_reserve" for c in so.coordinates)
    return {
        "activations.sto": Table(so.times, so.muscles, so.activations, name="activations"),
        "tendon_forces.sto": Table(so.times, so.muscles, so.tendon_forces, name="tendon_forces"),
        "reserves.sto": Table(so.times, rlab, so.reserves, name="reserves"),
    }


def solution_summary(sol: Solution) -> dict:
    """``summary.json`` of a solution."""
    t = sol.transcribed
    tr = t.transcription
    return {
        **_header("solve", sol.problem),
        "formulation": t.form.number,
        "transcription": tr.name,
        "degree": getattr(tr, "degree", None),
        "intervals": tr.intervals,
        "guess": sol.guess,
        "converged": sol.converged,
        "ipopt_status": sol.status,
        "iterations": sol.iterations,
        "objective": sol.objective,
        "build_seconds": round(sol.build_seconds, 4),
        "solve_seconds": round(sol.solve_seconds, 4),
        "blocks": [
            {
                "muscles": len(b.muscles),
                "coordinates": list(b.coordinates),
                "ipopt_status": b.status,
                "iterations": b.iterations,
                "solve_seconds": round(b.solve_seconds, 4),
            }
            for b in sol.blocks
        ],
        "max_abs_reserve": float(np.abs(sol.reserves).max()) if sol.times.size else 0.0,
        "feasibility": None if sol.feasibility is None else sol.feasibility.to_json(),
        "rigid_tendon_muscles": [
            sol.problem.muscles.names[i] for i in np.flatnonzero(sol.problem.muscles.rigid_tendon)
        ],
        **informed_record(sol),
    }


def informed_record(sol: Solution) -> dict:
    """What a summary records of the measured data and estimated
    parameters of a solution's problem (nothing for the paper's problem):
    ``emg`` (mode, each channel's scale factor, each muscle's agreement),
    ``fiber_lengths`` (each measured muscle's RMS and largest difference
    [mm]) and ``parameters`` (muscle, parameter, generic, estimated,
    factor)."""
    from .parameters import parameter_table
    from .tracking import emg_agreement, fiber_length_agreement

    p, out = sol.problem, {}
    if sol.times.size == 0:
        return out
    if p.emg is not None:
        out["emg"] = {
            "mode": p.emg.spec.mode,
            "scales": dict(zip(p.emg.channels, sol.emg_scales.tolist(), strict=True)),
            "muscles": emg_agreement(sol),
        }
    if p.fiber_lengths is not None:
        out["fiber_lengths"] = fiber_length_agreement(sol)
    if p.estimate:
        out["parameters"] = parameter_table(p, sol.factors)
    return out


def static_summary(so: StaticSolution, problem: MuscleRedundancyProblem) -> dict:
    """``summary.json`` of a static optimization; one that did not converge
    says why (``diagnosis``:
    :class:`~mrsolve.ocp.static_optimization.StaticDiagnosis`)."""
    summary = {
        **_header("static", problem),
        "method": "static optimization",
        "converged": so.converged,
        "ipopt_status": so.status,
        "iterations": so.iterations,
        "objective": so.objective,
        "solve_seconds": round(so.solve_seconds, 4),
        "max_abs_reserve": float(np.abs(so.reserves).max()) if so.times.size else 0.0,
    }
    if so.diagnosis is not None:
        summary["diagnosis"] = so.diagnosis.to_json()
    return summary


def _files(folder: Path, tables: Mapping[str, Table], summary: dict) -> dict[str, str]:
    files = {name: sto_text(folder / name, table) for name, table in tables.items()}
    files[SUMMARY] = json.dumps(summary, indent=1) + "\n"
    return files


def is_output_folder(folder: Path) -> bool:
    """Whether `folder` holds an mrsolve output (its ``summary.json`` says
    so)."""
    try:
        summary = json.loads((Path(folder) / SUMMARY).read_text())
    except (OSError, ValueError):
        return False
    return isinstance(summary, dict) and (
        summary.get("schema") == SCHEMA or "ipopt_status" in summary
    )


#: What mrsolve writes into an output folder besides result tables
#: (``*.sto``) and summaries: the other solves of the folder, a verification
#: report, figures (``mrsolve plot``'s default), the stages of from-markers.
_WRITTEN_FOLDERS = ("failed_iterate", "without_emg", "plots", "scale", "ik", "id", "solve")
_WRITTEN_SUFFIXES = (".sto", ".json", ".md", ".osim", ".csv")


def foreign_entries(folder: str | Path) -> list[str]:
    """The entries of an output folder that no mrsolve command writes there
    (the user's own files), sorted; hidden ones (``.DS_Store``) aside."""
    out = Path(folder)
    return sorted(
        e.name
        for e in out.iterdir()
        if not e.name.startswith(".")
        and not (e.is_file() and e.suffix.lower() in _WRITTEN_SUFFIXES)
        and not (e.is_dir() and (e.name in _WRITTEN_FOLDERS or is_output_folder(e)))
    )


def check_output_folder(folder: str | Path) -> Path:
    """`folder`, if a solve may write its results there (missing, empty, or
    an earlier output folder, which is replaced as a whole, its figures and
    verification included, so one holding files of the user's is refused);
    checked before any work (DataFileError)."""
    out = Path(folder)
    if out.exists() and (not out.is_dir() or (any(out.iterdir()) and not is_output_folder(out))):
        what = "is a file" if not out.is_dir() else "exists and does not hold mrsolve results"
        raise DataFileError(str(out), f"{what}; choose an empty or new folder for the results")
    if out.is_dir() and (others := foreign_entries(out)):
        listed = ", ".join(others[:3]) + (" ..." if len(others) > 3 else "")
        raise DataFileError(
            str(out),
            f"holds an earlier output and {listed}, which mrsolve did not write: replacing the "
            "output as a whole would delete it; move it away or choose another folder",
        )
    return out


def replace_output(folder: str | Path, files: Mapping[str, str | bytes]) -> list[Path]:
    """Make `folder` hold exactly `files` (:func:`~mrsolve.models.files.replace_folder`),
    once :func:`check_output_folder` allows it."""
    return replace_folder(check_output_folder(folder), files, is_output_folder)


def _json_ready(key: str, value):
    """`value` of summary entry `key` with NumPy scalars and arrays as
    Python numbers and lists; OptionError naming `key` for what JSON cannot
    hold."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Mapping):
        return {
            k.item() if isinstance(k, np.generic) else k: _json_ready(f"{key}.{k}", v)
            for k, v in value.items()
        }
    if isinstance(value, (list, tuple)):
        return [_json_ready(key, v) for v in value]
    if value is None or isinstance(value, (str, int, float, bool)):
        return value
    raise OptionError(
        f"extra[{key!r}]", type(value).__name__, "numbers, strings, lists and dicts (JSON)"
    )


def _extra_entries(summary: dict, extra: Mapping | None) -> dict:
    """`extra` as JSON-ready summary entries; keys of the summary's own are
    refused (OptionError): they would replace what the solve recorded."""
    if extra is None:
        return {}
    if not isinstance(extra, Mapping):
        raise TypeError(f"extra: expected a dict of summary entries, got {type(extra).__name__}")
    taken = sorted(str(k) for k in extra if k in summary or k == "diagnosis")
    if taken:
        raise OptionError(
            "extra",
            ", ".join(taken),
            "keys other than the summary's own (they would replace what the solve recorded)",
        )
    return {k: _json_ready(str(k), v) for k, v in extra.items()}


def solution_files(folder: Path, sol: Solution, extra: dict | None = None) -> dict[str, str]:
    """The files (name -> text) of a solution's folder: its tables and
    ``summary.json`` (with `extra` entries, NumPy values as numbers and
    lists; none may have the name of one of the summary's own); a solve
    that did not converge has its iterate under ``failed_iterate/`` and its
    diagnosis in the summary."""
    if not isinstance(sol, Solution):
        hint = (
            "; write a static optimization with write_static(folder, so, problem)"
            if type(sol).__name__ == "StaticSolution"
            else ""
        )
        raise TypeError(
            f"write_solution(folder, sol): expected a Solution (from solve()), got "
            f"{type(sol).__name__}{hint}"
        )
    summary = solution_summary(sol)
    summary |= _extra_entries(summary, extra)
    tables = solution_tables(sol)
    if not sol.converged:
        summary["diagnosis"] = sol.diagnosis.to_json()
        tables = {f"{FAILED_ITERATE}/{name}": t for name, t in tables.items()}
    files = _files(folder, tables, summary)
    if sol.converged and sol.problem.estimate and sol.problem.spec is not None:
        from .parameters import estimated_model_text

        files[ESTIMATED_MODEL] = estimated_model_text(sol.problem.spec.model, sol)
    return files


def _folder(function: str, folder) -> Path:
    """`folder` as a Path; TypeError for anything but a path."""
    if not isinstance(folder, (str, PathLike)):
        raise TypeError(
            f"{function}(folder, ...): folder: expected a folder path (str or pathlib.Path), "
            f"got {type(folder).__name__}"
        )
    return Path(folder)


def write_solution(
    folder: str | Path,
    sol: Solution,
    extra: dict | None = None,
    subfolders: Mapping[str, Solution] | None = None,
) -> list[Path]:
    """Write a solution (:func:`solution_files`) as the whole content of
    `folder`, with other solutions (e.g. the same problem without its EMG)
    in `subfolders` (name -> solution)."""
    out = _folder("write_solution", folder)
    files = solution_files(out, sol, extra)
    for name, other in (subfolders or {}).items():
        for key, text in solution_files(out / name, other).items():
            files[f"{name}/{key}"] = text
    return replace_output(out, files)


def write_static(
    folder: str | Path, so: StaticSolution, problem: MuscleRedundancyProblem
) -> list[Path]:
    """Write a static optimization's tables and ``summary.json`` as the
    whole content of `folder`; one that did not converge has its iterate
    under ``failed_iterate/``, as a failed solve."""
    from .static_optimization import StaticSolution

    out = _folder("write_static", folder)
    for name, value, kind, what in (
        ("so", so, StaticSolution, "a StaticSolution (from static_optimization())"),
        ("problem", problem, MuscleRedundancyProblem, "the MuscleRedundancyProblem solved"),
    ):
        if not isinstance(value, kind):
            raise TypeError(
                f"write_static(folder, so, problem): {name}: expected {what}, got "
                f"{type(value).__name__}"
            )
    tables = static_tables(so)
    if not so.converged:
        tables = {f"{FAILED_ITERATE}/{name}": t for name, t in tables.items()}
    files = _files(out, tables, static_summary(so, problem))
    return replace_output(out, files)


def add_files(
    folder: str | Path, files: Mapping[str, str | bytes | Callable[[Path], None]]
) -> list[Path]:
    """Add files (name -> content, see :func:`~mrsolve.models.files.write_atomic`)
    to an output folder (created if missing), each atomically."""
    out = ensure_folder(folder)
    return [write_atomic(out / name, content) for name, content in files.items()]


# ---- reading ----------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Result:
    """What one solve (or static optimization) wrote.

    Attributes:
        folder: The output folder.
        summary: ``summary.json`` as a dict.
        tables: The tables found, by name without ``.sto`` (``activations``,
            ``excitations``, ``tendon_forces``, ...).
    """

    folder: Path
    summary: dict
    tables: dict[str, Table] = field(default_factory=dict)

    @property
    def times(self) -> np.ndarray:
        """(n,) times of the activations [s]."""
        return self.tables["activations"].times

    @property
    def muscles(self) -> tuple[str, ...]:
        return tuple(self.tables["activations"].labels)

    @property
    def window(self) -> tuple[float, float]:
        """(t0, t1) [s]: the reported window of the summary, else the times."""
        t = self.times
        return float(self.summary.get("t0", t[0])), float(self.summary.get("t1", t[-1]))

    @property
    def is_static(self) -> bool:
        return self.summary.get("kind") == "static"

    @property
    def converged(self) -> bool:
        return bool(self.summary.get("converged", False))

    @property
    def status(self) -> str:
        return str(self.summary.get("ipopt_status", ""))

    @property
    def label(self) -> str:
        """A short name for legends: the formulation and transcription, or
        ``static optimization``, with the folder name, and whether it did not
        converge."""
        s = self.summary
        if self.is_static:
            what = "static optimization"
        elif "formulation" in s:
            tr, n = s.get("transcription", "?"), s.get("intervals", "?")
            what = f"formulation {s['formulation']}, {tr} {n}"
        else:
            what = "solution"
        failed = "" if self.converged else f", NOT CONVERGED: {self.status}"
        return f"{what} ({self.folder.name}{failed})"

    def spec(self) -> ProblemSpec:
        """The problem's files and settings (DataFileError when the summary
        has none)."""
        return _spec(self.summary, str(self.folder / SUMMARY))

    def table(self, name: str) -> Table | None:
        return self.tables.get(name)


def _read_summary(path: Path) -> dict:
    if not path.is_file():
        raise DataFileError(str(path), "not found: is this a solve's output folder?")
    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise DataFileError(str(path), f"cannot read it as JSON ({e})") from None
    if not isinstance(summary, dict):
        raise DataFileError(str(path), "is not a JSON object")
    schema = summary.get("schema")
    if schema in COMPOSITE_FOLDERS:
        raise DataFileError(str(path), _composite_problem(path.parent, schema))
    if schema != SCHEMA:
        what = (
            f"is of schema {schema!r}, not a solve's ({SCHEMA!r})"
            if isinstance(schema, str) and schema
            else "has no mrsolve output schema (written by an older mrsolve?)"
        )
        raise DataFileError(str(path), f"{what}; re-run the solve")
    if summary.get("version") != VERSION:
        raise DataFileError(
            str(path),
            f"schema version {summary.get('version')!r}; this mrsolve reads version {VERSION}",
        )
    return summary


def _solve_folders(folder: Path, depth: int = 2) -> list[Path]:
    """The solve output folders under `folder`, `depth` levels deep at
    most, sorted."""
    found = []
    for sub in sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith(".")):
        try:
            summary = json.loads((sub / SUMMARY).read_text())
        except (OSError, ValueError):
            summary = None
        if isinstance(summary, dict) and summary.get("schema") == SCHEMA:
            found.append(sub)
        elif depth > 1:
            found += _solve_folders(sub, depth - 1)
    return found


def _composite_problem(folder: Path, schema: str) -> str:
    """What is wrong with reading `folder`, a folder of several solves, as
    one solve, and which of its folders would be right."""
    what, parts = COMPOSITE_FOLDERS[schema]
    inside = _solve_folders(folder)
    if not inside:
        right = f"give one of its {parts} (it holds none yet)"
    else:
        listed = ", ".join(str(p) for p in inside[:3])
        more = f", ... ({len(inside)} in all)" if len(inside) > 3 else ""
        right = f"give one of its {parts}: {listed}{more}"
    return f"is {what}, not a solve's output folder; {right}"


def read_result(folder: str | Path) -> Result:
    """Read a solve's output folder.

    Raises:
        DataFileError: The folder, its ``summary.json`` or its
            ``activations.sto`` is missing or unreadable, or the summary is
            of another schema or version (an estimate's or a batch's folder:
            the message names the solve folders inside it).
    """
    out = Path(folder)
    if not out.is_dir():
        raise DataFileError(str(out), "no such folder (give a solve's output folder)")
    summary = _read_summary(out / SUMMARY)
    where = out if summary.get("converged", True) else out / FAILED_ITERATE
    if not (where / "activations.sto").is_file():
        raise DataFileError(
            str(where / "activations.sto"), "not found: is this a solve's output folder?"
        )
    tables = {}
    expected = STATIC_TABLES if summary.get("kind") == "static" else TABLES
    for name in TABLES:
        p = where / f"{name}.sto"
        if p.is_file():
            tables[name] = read_table(p)
        elif name in expected:
            warnings.warn(f"{where}: no {name}.sto (what uses it is left out)", stacklevel=2)
    return Result(out, summary, tables)


def _spec(summary: dict, where: str) -> ProblemSpec:
    d = summary.get("problem")
    if not isinstance(d, dict):
        raise DataFileError(
            where, "records no problem (it was built in code); it cannot be rebuilt"
        )
    try:
        return ProblemSpec.from_dict(d)
    except MrsolveError as e:
        raise DataFileError(where, f"its problem entry is invalid: {e}") from None
    except TypeError as e:
        raise DataFileError(where, f"its problem entry is invalid: {e}") from None


def problem_from_summary(summary: dict, *, where: str = SUMMARY) -> MuscleRedundancyProblem:
    """Rebuild the problem of a solve from its ``summary.json`` contents
    (`where` names the file in errors); DataFileError when the rebuilt
    problem is not the one solved (another window or other constants)."""
    spec = _spec(summary, where)
    for key in ("model", "motion"):
        if not Path(getattr(spec, key)).is_file():
            raise DataFileError(getattr(spec, key), f"not found (the {key} named by {where})")
    problem = build_problem(spec)
    for key, value in (("solved_t0", problem.solve_t0), ("solved_t1", problem.solve_t1)):
        if key in summary and abs(float(summary[key]) - value) > 1e-6:
            raise DataFileError(
                where, f"{key} is {summary[key]} s but the rebuilt problem's is {value:.8g} s"
            )
    if summary.get("muscles") and list(problem.muscles.names) != list(summary["muscles"]):
        raise DataFileError(where, "the rebuilt problem has other muscles than the solve")
    recorded, rebuilt = summary.get("constants", {}), _constants(problem)
    for key, value in rebuilt.items():
        if key in recorded and not np.allclose(
            np.asarray(_flat(recorded[key]), dtype=float), np.asarray(_flat(value), dtype=float)
        ):
            raise DataFileError(
                where,
                f"the solved problem's {key} ({recorded[key]}) is not what its files give "
                f"({value}): it was changed in code after building",
            )
    return problem


def _flat(v):
    if isinstance(v, dict):
        return [x for k in sorted(v) for x in np.ravel(v[k])]
    return np.ravel(v)


def solve_settings(summary: dict, *, where: str = SUMMARY) -> dict:
    """The settings (formulation, transcription, intervals, degree, guess)
    of a converged solve, to solve its problem again as it was
    (:func:`mrsolve.ocp.solver.solve` takes them; ``mrsolve verify``).

    Raises:
        DataFileError: The summary is of a static optimization, of a solve
            that did not converge (it has no solution to solve again or to
            check), or lacks a setting.
    """
    from .guess import GUESSES

    if summary.get("kind") == "static":
        raise DataFileError(
            where, "is a static optimization's; give the output folder of mrsolve solve or run"
        )
    if summary.get("converged") is False:
        raise DataFileError(
            where,
            f"records a solve that did not converge (IPOPT: {summary.get('ipopt_status')}), "
            "so there is no solution to check; solve until it converges (see its diagnosis), "
            "then verify that folder",
        )
    try:
        return {
            "formulation": int(summary["formulation"]),
            "transcription": str(summary["transcription"]),
            "intervals": int(summary["intervals"]),
            "degree": int(summary.get("degree") or 3),
            "guess": summary["guess"] if summary.get("guess") in GUESSES else "arbitrary",
        }
    except (KeyError, TypeError, ValueError) as e:
        raise DataFileError(where, f"no valid {e} entry") from None


def check_folder_name(name, option: str, reserved: tuple[str, ...] = ()) -> str:
    """`name`, if it names one folder inside an output folder
    (:data:`FOLDER_NAME`) and is none of `reserved`; OptionError naming
    `option` otherwise (a trial name of ``../x`` would write outside)."""
    if not isinstance(name, str) or not FOLDER_NAME.fullmatch(name) or name in reserved:
        rule = FOLDER_NAME_RULE + (f", not {' or '.join(reserved)}" if reserved else "")
        raise OptionError(option, name, rule)
    return name


def static_result(dynamic: Result) -> Result:
    """Static optimization of `dynamic`'s problem (rebuilt from its summary)
    at its times, as a :class:`Result` (not written anywhere)."""
    problem = problem_from_summary(dynamic.summary, where=str(dynamic.folder / SUMMARY))
    times = dynamic.times
    times = times[(times >= problem.solve_t0) & (times <= problem.solve_t1)]
    from .static_optimization import static_optimization  # for plots only

    so = static_optimization(problem, times)
    summary = static_summary(so, problem)
    tables = {name.removesuffix(".sto"): t for name, t in static_tables(so).items()}
    return Result(dynamic.folder / "(static optimization)", summary, tables)
