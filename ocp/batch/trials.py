"""The trials of a batch: a batch file's ``[defaults]`` and ``[[trial]]``
tables made into :class:`Trial` objects (the solve command's options, parsed
by its own argument definitions), each checked before any work; one that
cannot run is an :class:`InvalidTrial`."""

from __future__ import annotations

import argparse
import datetime
import difflib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from functools import cache
from pathlib import Path

import numpy as np
from mrsolve.models.commandline import UsageError, add_flags
from mrsolve.models.exceptions import DataFileError, MrsolveError, OptionError

from ..commands import add_problem_options, add_solver_options, problem_spec, solver_options
from ..guess import GUESSES
from ..output import SUMMARY, check_folder_name
from ..problem import ProblemSpec
from ..solver import SolverOptions
from ..transcription import make

#: Trial keys that are file names (relative ones are relative to the batch file).
FILE_KEYS = ("model", "ik", "loads", "id", "emg", "emg-map", "us")
#: ``mrsolve solve``'s options a trial cannot set, and why.
NOT_TRIAL_KEYS = {
    "out": "mrsolve batch --out OUT sets it; each trial's results go to OUT/NAME/",
    "quiet": "mrsolve batch sets it; its workers print nothing",
    "debug": "a batch records each trial's error in one line; for its traceback, solve the "
    "trial with mrsolve solve --debug",
    "compare": "a batch solves each trial once; add a trial without emg to compare with",
    **dict.fromkeys(
        ("view", "no-wait"),
        "a batch shows no viewer; view a trial's results with mrsolve view OUT/NAME",
    ),
}
#: Keys that are one choice: a trial's one replaces the defaults' other
#: (the source of the joint torques: ExternalLoads or inverse dynamics).
ONE_CHOICE = (("loads", "id"),)


class TrialError(MrsolveError):
    """A trial of a batch that cannot run (an unknown key, a value an option
    cannot take, a missing file).

    Attributes:
        trial: The trial's name.
        problem: What is wrong and what would be right.
    """

    def __init__(self, trial: str, problem: str):
        self.trial = trial
        self.problem = problem
        super().__init__(f"trial {trial!r}: {problem}")


@dataclass(frozen=True)
class SolveSettings:
    """How a trial is solved (:func:`mrsolve.ocp.solver.solve`'s arguments).

    Attributes:
        formulation: 1 to 4.
        transcription: ``lgr`` or ``trapezoidal``.
        intervals: Mesh intervals.
        degree: Collocation degree (``lgr``).
        guess: ``arbitrary``, ``hot`` or ``paper``.
        options: IPOPT settings (quiet: a worker prints nothing).
    """

    formulation: int = 3
    transcription: str = "lgr"
    intervals: int = 100
    degree: int = 3
    guess: str = "arbitrary"
    options: SolverOptions = field(default_factory=lambda: SolverOptions(verbose=False))

    def __post_init__(self) -> None:
        if self.formulation not in (1, 2, 3, 4):
            raise OptionError("formulation", self.formulation, "1, 2, 3 or 4")
        make(self.transcription, self.intervals, self.degree)
        if self.guess not in GUESSES:
            raise OptionError("guess", self.guess, " or ".join(GUESSES))
        if self.options.progress is not None:
            raise OptionError("options.progress", self.options.progress, "None in a batch")

    def to_dict(self) -> dict:
        """JSON-ready, as a trial folder's ``summary.json`` records it."""
        o = self.options
        return {
            "formulation": self.formulation,
            "transcription": self.transcription,
            "intervals": self.intervals,
            "degree": self.degree,
            "guess": self.guess,
            "options": {
                f.name: getattr(o, f.name)
                for f in fields(o)
                if f.name not in ("verbose", "progress")
            },
        }


@dataclass(frozen=True)
class Trial:
    """One solve of a batch.

    Attributes:
        name: Its name: the folder of its results under the batch's folder.
        spec: The problem (absolute file paths).
        settings: How it is solved.
    """

    name: str
    spec: ProblemSpec
    settings: SolveSettings = field(default_factory=SolveSettings)

    def __post_init__(self) -> None:
        _check_name(self.name)
        object.__setattr__(self, "spec", self.spec.resolved())


@dataclass(frozen=True)
class InvalidTrial:
    """A trial that cannot run, found before any work.

    Attributes:
        name: Its name.
        error: What is wrong with it, in one line.
    """

    name: str
    error: str

    def __str__(self) -> str:
        return f"trial {self.name!r}: {self.error}"


def _shown(value) -> str:
    """`value` as a batch file writes it (TOML: ``false``, ``'x'``, ``[0.01,
    5]``, ``{value = 4}``), with what it is where that is not plain
    (``1979-05-27 (a date)``, ``[] (an empty list)``)."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float, str)):
        return repr(value)  # nan and inf as TOML writes them; 'x' a TOML string
    if isinstance(value, (list, tuple)):
        return f"[{', '.join(map(_shown, value))}]" if value else "[] (an empty list)"
    if isinstance(value, Mapping):
        items = ", ".join(f"{k} = {_shown(v)}" for k, v in value.items())
        return f"{{{items}}} (a table)" if value else "{} (an empty table)"
    for kind, what in (
        (datetime.datetime, "a date and time"),
        (datetime.date, "a date"),
        (datetime.time, "a time of day"),
    ):
        if isinstance(value, kind):
            return f"{value.isoformat()} ({what})"
    return f"a {type(value).__name__}"


def _option_text(option: str, value, allowed: str) -> str:
    """An OptionError's message with `value` shown as the batch file writes
    it (:func:`_shown`); a missing one (None) said so."""
    if value is None:
        return f"no {option}; expected {allowed}"
    return f"{option}: {_shown(value)} is not allowed; expected {allowed}"


def _check_name(name) -> None:
    # Beside the trials' folders are the batch's summaries.
    try:
        check_folder_name(name, "name", reserved=("summary.csv", SUMMARY))
    except OptionError as e:
        allowed = e.allowed
        wide = [c for c in name if not c.isascii()] if isinstance(name, str) else []
        if any(c.isalnum() for c in wide):
            allowed += f"; letters and digits mean ASCII ones (A-Z, a-z, 0-9), not {wide[0]!r}"
        e.allowed = allowed
        e.args = (_option_text(e.option, name, allowed),)
        raise


class _TrialParser(argparse.ArgumentParser):
    """The solve command's options, raising instead of exiting."""

    def error(self, message: str):
        raise MrsolveError(message.removeprefix("argument --"))


def _pair(value) -> str | None:
    """``MIN,MAX`` of a TOML pair ``[MIN, MAX]`` of numbers; None if it is not one."""
    if not (isinstance(value, (list, tuple)) and len(value) == 2):
        return None
    numbers = [v.item() if isinstance(v, np.generic) else v for v in value]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in numbers):
        return None
    return f"{numbers[0]},{numbers[1]}"


@cache
def _parser() -> _TrialParser:
    p = _TrialParser(prog="mrsolve batch trial", add_help=False)
    add_problem_options(p, example=False)
    add_solver_options(p)
    add_flags(p)
    return p


@cache
def _options() -> dict[str, argparse.Action]:
    """The solve options a trial may set, by long name without dashes."""
    out = {}
    for action in _parser()._actions:
        for s in action.option_strings:
            if s.startswith("--") and s[2:] not in NOT_TRIAL_KEYS:
                out[s[2:]] = action
    return out


def _argv(trial: str, key: str, value, action: argparse.Action) -> list[str]:
    """The command-line arguments of one trial key."""
    flag = f"--{key}"

    def refuse(what: str):
        return TrialError(trial, f"{key} = {_shown(value)}: expected {what}")

    if isinstance(value, np.generic):  # a NumPy number of trials made in code
        value = value.item()
    if action.nargs == 0:  # --whole, --ignore-unsupported
        if not isinstance(value, bool):
            raise refuse("true or false")
        return [flag] if value else []
    if isinstance(value, bool):
        raise refuse("a value, not true or false")
    metavar = str(action.metavar or "")
    if isinstance(action, argparse._AppendAction):  # bound, estimate: NAME=MIN,MAX, repeatable
        name = metavar.partition("=")[0].rstrip("[")
        table = f"a table of {name} = [MIN, MAX]"
        if isinstance(value, Mapping):  # bound = {tendon_force = [0, 3]}
            if any(_pair(pair) is None for pair in value.values()):
                raise refuse(table)
            items = [f"{k}={_pair(pair)}" for k, pair in value.items()]
        else:
            items = value if isinstance(value, list) else [value]
        if not all(isinstance(v, str) for v in items):
            raise refuse(f"a string {metavar}, a list of them or {table}")
        return [f"{flag}={v}" for v in items]
    if metavar == "MIN,MAX" and isinstance(value, (list, tuple)):  # emg-scale = [0.01, 5]
        if _pair(value) is None:
            raise refuse('two numbers, [MIN, MAX] or "MIN,MAX"')
        value = _pair(value)
    if key in ("coordinates", "muscles") and isinstance(value, list):
        if not all(isinstance(v, str) for v in value):
            raise refuse("a list of names")
        value = ",".join(value)
    if not isinstance(value, (str, int, float)):
        raise refuse("a number or a string")
    return [f"{flag}={value}"]


def _normalized(trial: str, table: Mapping, what: str) -> dict:
    """`table`'s keys in their dashed form (``min_activation`` ->
    ``min-activation``), each a solve option."""
    known = _options()
    out = {}
    for key, value in table.items():
        k = str(key).replace("_", "-")
        if k in NOT_TRIAL_KEYS:
            raise TrialError(trial, f"{key} cannot be set in a batch ({what}): {NOT_TRIAL_KEYS[k]}")
        if k not in known:
            close = difflib.get_close_matches(k, known, n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise TrialError(
                trial,
                f"unknown key {key!r} ({what}): not a mrsolve solve option; {hint}"
                "mrsolve solve --help lists them",
            )
        if k in out:
            raise TrialError(trial, f"{key!r} given twice ({what})")
        out[k] = value
    return out


def make_trial(
    options: Mapping, defaults: Mapping | None = None, *, base: str | Path | None = None
) -> Trial:
    """The trial of `options` (``name`` and solve options by long name) over
    `defaults`; relative file names are relative to `base` (default: the
    working folder).

    Raises:
        TrialError: A key is not a solve option, a value is not one it can
            take, or a file is missing (the message names the trial).
        OptionError: The name cannot name a folder.
    """
    name = options.get("name")
    _check_name(name)
    merged = _normalized(name, dict(defaults or {}), "in [defaults]")
    own = _normalized(name, {k: v for k, v in options.items() if k != "name"}, "its own")
    for keys in ONE_CHOICE:  # a trial's id replaces the defaults' loads
        if any(k in own for k in keys):
            for k in keys:
                merged.pop(k, None)
    merged.update(own)
    missing = [k for k in ("model", "ik", "coordinates") if k not in merged]
    if missing:
        raise TrialError(name, f"no {', '.join(missing)}; every trial needs model, ik, coordinates")
    root = Path(base) if base is not None else Path.cwd()
    argv = []
    for key, value in merged.items():
        if key in FILE_KEYS and isinstance(value, str) and value:
            value = str(root / Path(value).expanduser())
        argv += _argv(name, key, value, _options()[key])
    try:
        a = _parser().parse_args(argv)
        a.example = None
        spec = problem_spec(a)
        options_ = solver_options(a, verbose=False, decompose=not a.whole, infeasible=a.infeasible)
        settings = SolveSettings(
            a.formulation or 3, a.transcription, a.intervals, a.degree, a.guess, options_
        )
    except OptionError as e:
        raise TrialError(name, _option_text(e.option, e.value, e.allowed)) from None
    except (MrsolveError, UsageError) as e:
        raise TrialError(name, str(e)) from None
    files = {"model": spec.model, "ik": spec.motion, "loads": spec.loads, "id": spec.id_file}
    files |= {
        "emg": spec.emg and spec.emg.file,
        "us": spec.fiber_lengths and spec.fiber_lengths.file,
    }
    for key, path in files.items():
        if path is not None and not Path(path).is_file():
            raise TrialError(name, f"{key} {path}: file not found")
    return Trial(name, spec, settings)


def make_trials(
    entries: Sequence[Mapping],
    defaults: Mapping | None = None,
    *,
    base: str | Path | None = None,
    source: str = "trials",
) -> list[Trial | InvalidTrial]:
    """Every trial of `entries` over `defaults`, checked before any work: a
    trial that cannot run is an :class:`InvalidTrial` with its error.

    Raises:
        DataFileError: What no single trial can be blamed for (`source`
            names the batch): no trials, a trial without a usable name, two
            trials of one name, an unknown key in the defaults.
    """
    if not entries:
        raise DataFileError(source, "no trials; add [[trial]] entries with a name each")
    defaults = dict(defaults or {})
    if "name" in defaults:
        raise DataFileError(source, "[defaults] has a name; names belong to each [[trial]]")
    try:
        _normalized("(defaults)", defaults, "in [defaults]")
    except TrialError as e:
        raise DataFileError(source, e.problem) from None
    out, seen = [], set()
    for number, entry in enumerate(entries, 1):
        if not isinstance(entry, Mapping):
            raise DataFileError(source, f"trial {number} is not a table of keys")
        name = entry.get("name")
        try:
            _check_name(name)
        except OptionError as e:
            raise DataFileError(source, f"trial {number}: {e}") from None
        if name in seen:
            raise DataFileError(source, f"two trials are named {name!r}; names name folders")
        seen.add(name)
        try:
            out.append(make_trial(entry, defaults, base=base))
        except TrialError as e:
            out.append(InvalidTrial(name, e.problem))
    return out


def _toml():
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        try:
            import tomli as tomllib
        except ModuleNotFoundError:
            raise MrsolveError(
                'reading a batch file needs Python 3.11 or tomli: pip install "mrsolve[batch]"'
            ) from None
    return tomllib


def read_trials(path: str | Path) -> list[Trial | InvalidTrial]:
    """The trials of a batch file (``[defaults]`` and ``[[trial]]``; file
    names relative to its folder), each checked (:func:`make_trials`).

    Raises:
        DataFileError: The file is missing, is not TOML or not a batch.
    """
    p = Path(path)
    tomllib = _toml()
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DataFileError(str(p), "not found (give the batch file, TRIALS.toml)") from None
    except (OSError, UnicodeDecodeError) as e:
        raise DataFileError(str(p), f"cannot read it ({e})") from None
    except tomllib.TOMLDecodeError as e:
        raise DataFileError(str(p), f"not valid TOML: {e}") from None
    extra = sorted(set(doc) - {"defaults", "trial"})
    if extra:
        raise DataFileError(
            str(p), f"unknown table or key {extra[0]!r}; a batch file has [defaults] and [[trial]]"
        )
    defaults, entries = doc.get("defaults", {}), doc.get("trial", [])
    if not isinstance(defaults, dict):
        raise DataFileError(str(p), "defaults is not a table; write [defaults]")
    if not isinstance(entries, list):
        raise DataFileError(str(p), "trial is not an array of tables; write [[trial]]")
    return make_trials(entries, defaults, base=p.resolve().parent, source=str(p))
