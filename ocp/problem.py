"""The muscle redundancy problem, declared apart from its transcription and
its solution (De Groote et al. 2016, eqs. 8-17).

A :class:`ProblemSpec` says what to solve in files and settings (model,
motion, loads, window, coordinates, bounds, weights); it is what a solve's
``summary.json`` records and what the command line and batch files fill in.
:func:`build_problem` turns it into a :class:`MuscleRedundancyProblem`: the
geometry and torques of the window (from :mod:`mrsolve.kinematics.window`,
computed before the optimization, as in the paper), the chosen muscles and
their parameters.
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import asdict, dataclass, field, fields, replace
from functools import cached_property
from pathlib import Path

import numpy as np
from mrsolve.kinematics.cubic_spline import cubic_spline
from mrsolve.kinematics.filtering import cutoff_frequency
from mrsolve.kinematics.motion import Motion, load_motion
from mrsolve.kinematics.window_cache import cached_window_data
from mrsolve.models.exceptions import DataFileError, MrsolveError, OptionError
from mrsolve.muscles import MuscleParameters
from mrsolve.muscles.curves import CURVE_SETS

from .parameters import ParameterGroup, check_groups
from .tracking import (
    EMGData,
    EMGSpec,
    FiberLengthData,
    FiberLengthSpec,
    load_emg,
    load_fiber_lengths,
)

__all__ = ["Bounds", "MuscleRedundancyProblem", "ProblemData", "ProblemSpec", "build_problem"]

#: A muscle spans a coordinate when its moment arm exceeds this anywhere [m].
MOMENT_ARM_THRESHOLD = 1e-4


def _pair(name: str, value) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise OptionError(name, value, "a pair (min, max) of numbers") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
        raise OptionError(name, value, "finite (min, max) with min <= max")
    return lo, hi


def _file(name: str, value, *, required: bool = True) -> str | None:
    """`value`, a file path, made absolute against the working folder (a
    spec records its files wherever it is used later); None or "" for an
    optional file is None. Anything but a path is refused (TypeError)."""
    if not required and (value is None or (isinstance(value, str) and not value)):
        return None
    if not isinstance(value, (str, os.PathLike)) or value == "":
        hint = {
            "Model": "; pass the path it was read from (model.source), or the loaded motion "
            "as build_problem(spec, motion)",
            "Motion": "; pass its files' paths and the motion as build_problem(spec, motion)",
        }.get(type(value).__name__, "")
        raise TypeError(
            f"ProblemSpec {name}: expected a file path (str or pathlib.Path), "
            f"got {'an empty string' if isinstance(value, str) else type(value).__name__}{hint}"
        )
    path = os.fspath(value)
    return path if os.path.isabs(path) else str(Path.cwd() / path)


def _number(name: str, value, kind: type = float, *, optional: bool = False):
    """`value` as a Python float (or int), NumPy scalars included, so that
    the spec is JSON-ready; None passes when `optional`. A value that is no
    number is refused (OptionError)."""
    if value is None and optional:
        return None
    try:
        number = kind(value)
    except (TypeError, ValueError):
        raise OptionError(name, value, "a number") from None
    if isinstance(value, (str, bytes)) or (kind is int and number != value):
        raise OptionError(name, value, "an integer" if kind is int else "a number")
    return number


def _names(option: str, value) -> tuple[str, ...]:
    """Names given as one string (one name) or a sequence of strings."""
    names = (value,) if isinstance(value, str) else tuple(value)
    for name in names:
        if not isinstance(name, str):
            raise OptionError(option, value, "a name or a sequence of names (strings)")
    return names


def _refuse_repeats(option: str, names) -> None:
    """Refuse a list of names that names one twice (OptionError): each would
    be a column of the results twice."""
    seen = set()
    for name in names:
        if name in seen:
            raise OptionError(option, ",".join(names), f"each name once ({name} is repeated)")
        seen.add(name)


@dataclass(frozen=True)
class Bounds:
    """Bounds of the paper (its defaults).

    Attributes:
        excitation: (min, max) of muscle excitations e [-].
        reserve: (min, max) of reserve inputs e_T [-].
        activation: (min, max) of activations a [-] (0.01 in Tables 1-2,
            0 in Tables 3-4).
        tendon_force: (min, max) of normalized tendon force [-].
        fiber_length: (min, max) of normalized fiber length [-].
        u_f: (min, max) of u_F, the scaled derivative of normalized tendon
            force (formulation 3) [-].
        u_v: (min, max) of u_v, normalized fiber velocity (formulation 4) [-].
    """

    excitation: tuple[float, float] = (0.0, 1.0)
    reserve: tuple[float, float] = (-1.0, 1.0)
    activation: tuple[float, float] = (0.01, 1.0)
    tendon_force: tuple[float, float] = (0.0, 5.0)
    fiber_length: tuple[float, float] = (0.2, 1.8)
    u_f: tuple[float, float] = (-50.0, 50.0)
    u_v: tuple[float, float] = (-1.0, 1.0)

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, _pair(f"{f.name} bounds", getattr(self, f.name)))
        for name in ("excitation", "activation"):
            lo, hi = getattr(self, name)
            if lo < 0 or hi > 1:
                raise OptionError(f"{name} bounds", (lo, hi), "bounds within [0, 1]")
        if self.fiber_length[0] <= 0:
            raise OptionError("fiber_length bounds", self.fiber_length, "a lower bound > 0")

    def to_dict(self) -> dict:
        return {k: list(v) for k, v in asdict(self).items()}


@dataclass(frozen=True)
class ProblemSpec:
    """A problem in files and settings.

    File paths are made absolute against the working folder when the spec
    is made (the spec means the same files wherever it is used later), and
    numbers (NumPy ones included) become Python floats and ints.

    Attributes:
        model: The OpenSim model (.osim).
        motion: Its motion (.mot/.sto, inverse kinematics).
        coordinates: Coordinates whose generalized forces the muscles
            produce (a string: one name).
        t0, t1: Reported window [s] (None: the motion's first or last frame).
        loads: ExternalLoads `.xml` for inverse dynamics; or
        id_file: an inverse dynamics `.sto` to use instead (neither:
            inverse dynamics without external loads).
        muscles: Muscle names (a string: one name; None: every muscle whose
            moment arm about a chosen coordinate exceeds 0.1 mm somewhere in
            the window).
        pad_frames: The solved window extends the reported one by this many
            motion frames at each end (the paper's 5), fewer where the motion
            ends.
        cutoff_hz: Low-pass cutoff of the coordinates [Hz]; None or negative:
            no filter.
        curves: Muscle curves, ``paper`` or ``opensim``.
        bounds: Variable bounds.
        weight: w of eq. 8, the weight of squared reserve inputs [-].
        max_reserve: T_max of eq. 11 [N m].
        tendon_force_scale: s_F of eq. 14 [1/s].
        tau_a, tau_d: Activation and deactivation time constants [s] (None:
            the paper's 0.015 and 0.060).
        kT: Tendon stiffness parameter [-] replacing the curves' (None: keep).
        fiber_damping: Fiber damping [-] (OpenSim's DGF property; 0 in the
            paper).
        rigid_tendons: ``model`` (the muscles whose file says
            ``ignore_tendon_compliance`` have a rigid tendon), ``all`` or
            ``none``.
        ignore_unsupported: Drop model elements mrsolve does not model, with
            a warning, instead of refusing the model.
        effort_weight: Weight of the squared excitations [-] (the paper's
            1; the MuscleRedundancySolver's ``wAct``).
        activation_weight: Weight of the squared activations [-] (0 in the
            paper).
        averaged_cost: Divide each cost term by its number of entries
            (muscles, coordinates, EMG muscles, measured fibers) and the
            integral by the window's duration, as the MuscleRedundancySolver
            does (its weights then mean the same here); False: the paper's
            eq. 8.
        emg: EMG informing the problem (:class:`~mrsolve.ocp.tracking.EMGSpec`).
        fiber_lengths: Measured fiber lengths to track
            (:class:`~mrsolve.ocp.tracking.FiberLengthSpec`).
        estimate: Muscle parameters estimated with the solution
            (:class:`~mrsolve.ocp.parameters.ParameterGroup`, one factor each).
    """

    model: str
    motion: str
    coordinates: tuple[str, ...]
    t0: float | None = None
    t1: float | None = None
    loads: str | None = None
    id_file: str | None = None
    muscles: tuple[str, ...] | None = None
    pad_frames: int = 5
    cutoff_hz: float | None = 6.0
    curves: str = "paper"
    bounds: Bounds = field(default_factory=Bounds)
    weight: float = 1000.0
    max_reserve: float = 150.0
    tendon_force_scale: float = 10.0
    tau_a: float | None = None
    tau_d: float | None = None
    kT: float | None = None
    fiber_damping: float = 0.0
    rigid_tendons: str = "model"
    ignore_unsupported: bool = False
    effort_weight: float = 1.0
    activation_weight: float = 0.0
    averaged_cost: bool = False
    emg: EMGSpec | None = None
    fiber_lengths: FiberLengthSpec | None = None
    estimate: tuple[ParameterGroup, ...] = ()

    def __post_init__(self) -> None:
        def put(name, value):
            object.__setattr__(self, name, value)

        put("model", _file("model", self.model))
        put("motion", _file("motion", self.motion))
        put("loads", _file("loads", self.loads, required=False))
        put("id_file", _file("id_file", self.id_file, required=False))
        put("coordinates", _names("coordinates", self.coordinates))
        if not self.coordinates:
            raise OptionError("coordinates", self.coordinates, "at least one coordinate")
        _refuse_repeats("coordinates", self.coordinates)
        if self.muscles is not None:
            put("muscles", _names("muscles", self.muscles) or None)
            _refuse_repeats("muscles", self.muscles or ())
        for name in ("t0", "t1", "tau_a", "tau_d", "kT"):
            put(name, _number(name, getattr(self, name), optional=True))
        put("cutoff_hz", _number("cutoff", self.cutoff_hz, optional=True))
        put("pad_frames", _number("pad", self.pad_frames, int))
        for name in (
            "weight",
            "max_reserve",
            "tendon_force_scale",
            "fiber_damping",
            "effort_weight",
            "activation_weight",
        ):
            put(name, _number(name, getattr(self, name)))
        put("ignore_unsupported", bool(self.ignore_unsupported))
        put("averaged_cost", bool(self.averaged_cost))
        if self.loads and self.id_file:
            raise OptionError("loads", self.loads, "loads or an inverse dynamics file, not both")
        for name in ("t0", "t1"):
            v = getattr(self, name)
            if v is not None and not math.isfinite(v):
                raise OptionError(name, v, "a finite time [s]")
        if self.t0 is not None and self.t1 is not None and not self.t1 > self.t0:
            raise OptionError("t1", self.t1, f"a time after t0 = {self.t0} s")
        if self.pad_frames < 0:
            raise OptionError("pad", self.pad_frames, "a number of frames >= 0")
        if self.cutoff_hz is not None and not math.isfinite(self.cutoff_hz):
            raise OptionError(
                "cutoff", self.cutoff_hz, "a finite cutoff > 0 Hz, or a negative value for none"
            )
        put("cutoff_hz", cutoff_frequency(self.cutoff_hz))
        if self.curves not in CURVE_SETS:
            raise OptionError("curves", self.curves, " or ".join(CURVE_SETS))
        if not isinstance(self.bounds, Bounds):
            put("bounds", Bounds(**dict(self.bounds)))
        for name in ("weight", "max_reserve", "tendon_force_scale", "effort_weight"):
            if not 0 < getattr(self, name) < math.inf:
                raise OptionError(name, getattr(self, name), "a finite number > 0")
        for name in ("tau_a", "tau_d", "kT"):
            v = getattr(self, name)
            if v is not None and not 0 < v < math.inf:
                raise OptionError(name, v, "a finite number > 0 (or none for the default)")
        for name in ("fiber_damping", "activation_weight"):
            if not 0 <= getattr(self, name) < math.inf:
                raise OptionError(name, getattr(self, name), "a finite number >= 0")
        if self.rigid_tendons not in ("model", "all", "none"):
            raise OptionError("rigid_tendons", self.rigid_tendons, "model, all or none")
        if isinstance(self.emg, dict):
            put("emg", EMGSpec.from_dict(self.emg))
        if self.emg is not None:
            if not isinstance(self.emg, EMGSpec):
                what = type(self.emg).__name__
                raise TypeError(f"ProblemSpec emg: expected an EMGSpec or its dict, got {what}")
            put("emg", replace(self.emg, file=_file("emg", self.emg.file)))
        if isinstance(self.fiber_lengths, (str, os.PathLike)):
            put("fiber_lengths", FiberLengthSpec(os.fspath(self.fiber_lengths)))
        elif isinstance(self.fiber_lengths, dict):
            put("fiber_lengths", FiberLengthSpec(**self.fiber_lengths))
        if self.fiber_lengths is not None:
            if not isinstance(self.fiber_lengths, FiberLengthSpec):
                raise TypeError(
                    "ProblemSpec fiber_lengths: expected a FiberLengthSpec, its dict or a file "
                    f"path, got {type(self.fiber_lengths).__name__}"
                )
            file = _file("fiber_lengths", self.fiber_lengths.file)
            put("fiber_lengths", replace(self.fiber_lengths, file=file))
        groups = (
            (self.estimate,) if isinstance(self.estimate, (ParameterGroup, dict)) else self.estimate
        )
        object.__setattr__(
            self,
            "estimate",
            tuple(
                g if isinstance(g, ParameterGroup) else ParameterGroup.from_dict(g) for g in groups
            ),
        )

    @property
    def informed(self) -> bool:
        """Whether measured data or estimated parameters enter the problem."""
        return bool(self.emg or self.fiber_lengths or self.estimate)

    def with_(self, **changes) -> ProblemSpec:
        return replace(self, **changes)

    def to_dict(self) -> dict:
        """JSON-ready; inverted by :meth:`from_dict`."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["coordinates"] = list(self.coordinates)
        d["muscles"] = None if self.muscles is None else list(self.muscles)
        d["bounds"] = self.bounds.to_dict()
        d["emg"] = None if self.emg is None else self.emg.to_dict()
        d["fiber_lengths"] = None if self.fiber_lengths is None else self.fiber_lengths.to_dict()
        d["estimate"] = [g.to_dict() for g in self.estimate]
        return d

    @staticmethod
    def from_dict(d: dict) -> ProblemSpec:
        """The spec of :meth:`to_dict`'s dict; unknown keys are refused
        (OptionError), missing ones take their defaults."""
        known = {f.name for f in fields(ProblemSpec)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise OptionError(unknown[0], d[unknown[0]], f"one of {', '.join(sorted(known))}")
        d = dict(d)
        if isinstance(d.get("bounds"), dict):
            d["bounds"] = Bounds(**{k: tuple(v) for k, v in d["bounds"].items()})
        return ProblemSpec(**d)

    def resolved(self) -> ProblemSpec:
        """The same spec with absolute file paths (for records read from
        another folder)."""

        def absolute(p):
            return None if p is None else str(Path(p).resolve())

        return replace(
            self,
            model=absolute(self.model),
            motion=absolute(self.motion),
            loads=absolute(self.loads),
            id_file=absolute(self.id_file),
            emg=None if self.emg is None else replace(self.emg, file=absolute(self.emg.file)),
            fiber_lengths=None
            if self.fiber_lengths is None
            else replace(self.fiber_lengths, file=absolute(self.fiber_lengths.file)),
        )


@dataclass(frozen=True, eq=False)
class ProblemData:
    """Time series the problem is made of, on the motion's frames, with cubic
    splines for sampling at any time.

    Attributes:
        times: (n,) frame times [s] of the solved window.
        length: (n, M) muscle-tendon lengths l_MT [m].
        velocity: (n, M) lengthening velocities v_MT [m/s].
        moment_arm: (n, M, K) moment arms about the balanced coordinates [m].
        torque: (n, K) inverse dynamics generalized forces [N m or N].
    """

    times: np.ndarray
    length: np.ndarray
    velocity: np.ndarray
    moment_arm: np.ndarray
    torque: np.ndarray

    @cached_property
    def _splines(self):
        """Cubic splines through the frames of length, velocity, moment arm
        and torque (fitted once per data)."""
        series = (self.length, self.velocity, self.moment_arm, self.torque)
        return tuple(cubic_spline(self.times, y) for y in series)

    def sample(self, t: np.ndarray) -> ProblemData:
        """The data at times `t` [s] (cubic splines through the frames)."""
        t = np.asarray(t, dtype=float)
        return ProblemData(t, *(s(t) for s in self._splines))

    def subset(self, muscles: np.ndarray, coordinates: np.ndarray) -> ProblemData:
        """The data of some muscles and coordinates (indices)."""
        return ProblemData(
            self.times,
            self.length[:, muscles],
            self.velocity[:, muscles],
            self.moment_arm[:, muscles][:, :, coordinates],
            self.torque[:, coordinates],
        )


@dataclass(frozen=True, eq=False)
class MuscleRedundancyProblem:
    """One problem: which muscles balance which coordinates over which window.

    Attributes:
        muscles: Muscle parameters (names, F_M0, l_M0, ...).
        coordinates: Names of the balanced coordinates (K).
        data: Geometry and torques over the solved window.
        t0, t1: The reported window [s]; the data extend past it.
        weight: w of eq. 8, the weight of squared reserve inputs.
        max_reserve: T_max of eq. 11 [N m].
        tendon_force_scale: s_F of eq. 14 [1/s].
        bounds: Variable bounds.
        spec: What it was built from (None for a problem made in code).
        solved: (start, end) of the solved window [s] within the data
            (None: the data's first and last frame).
        muscle_bounds: Bounds of single muscles that replace `bounds`':
            {muscle: {part: (min, max)}} (e.g. widened where the problem
            could not be feasible, :mod:`mrsolve.ocp.feasibility`).
        path_switches: Where the paths of the problem's muscles switch
            (a wrap engages, disengages or changes side) in the data, as
            :class:`~mrsolve.kinematics.window.WindowData` lists them.
        effort_weight, activation_weight, averaged_cost: As
            :class:`ProblemSpec`'s.
        emg: EMG of some of the muscles (:class:`~mrsolve.ocp.tracking.EMGData`).
        fiber_lengths: Measured fiber lengths of some of the muscles
            (:class:`~mrsolve.ocp.tracking.FiberLengthData`).
        estimate: Estimated parameter factors, one decision variable each.
    """

    muscles: MuscleParameters
    coordinates: tuple[str, ...]
    data: ProblemData
    t0: float
    t1: float
    weight: float = 1000.0
    max_reserve: float = 150.0
    tendon_force_scale: float = 10.0
    bounds: Bounds = field(default_factory=Bounds)
    spec: ProblemSpec | None = None
    solved: tuple[float, float] | None = None
    muscle_bounds: dict | None = None
    path_switches: tuple[dict, ...] = ()
    effort_weight: float = 1.0
    activation_weight: float = 0.0
    averaged_cost: bool = False
    emg: EMGData | None = None
    fiber_lengths: FiberLengthData | None = None
    estimate: tuple[ParameterGroup, ...] = ()

    @property
    def informed(self) -> bool:
        """Whether measured data or estimated parameters enter the problem
        (its cost or constraints couple muscles through shared decision
        variables, so it is solved as one block)."""
        return bool(self.emg is not None or self.fiber_lengths is not None or self.estimate)

    @property
    def n_muscles(self) -> int:
        return len(self.muscles.names)

    @property
    def n_coordinates(self) -> int:
        return len(self.coordinates)

    @property
    def solve_t0(self) -> float:
        """Start of the solved window [s]."""
        return float(self.data.times[0] if self.solved is None else self.solved[0])

    @property
    def solve_t1(self) -> float:
        """End of the solved window [s]."""
        return float(self.data.times[-1] if self.solved is None else self.solved[1])

    def with_(self, **changes) -> MuscleRedundancyProblem:
        """A copy with some fields changed (e.g. ``bounds=...``)."""
        return replace(self, **changes)

    def subset(self, muscles, coordinates=None) -> MuscleRedundancyProblem:
        """The problem of some of its muscles (indices) balancing some of
        its coordinates (indices; None: all), with the same window, weights
        and bounds, and the measured data of those muscles."""
        mi = np.asarray(muscles, dtype=int)
        ci = np.arange(self.n_coordinates) if coordinates is None else np.asarray(coordinates)
        names = [self.muscles.names[int(i)] for i in mi]
        for g in self.estimate:
            missing = [m for m in g.muscles if m not in names]
            if missing:
                raise MrsolveError(
                    f"cannot leave out {', '.join(missing)}: its {g.parameter} is estimated"
                )
        return self.with_(
            muscles=self.muscles.subset(mi),
            coordinates=tuple(self.coordinates[int(j)] for j in ci),
            data=self.data.subset(mi, ci),
            emg=None if self.emg is None else self.emg.subset(mi),
            fiber_lengths=None if self.fiber_lengths is None else self.fiber_lengths.subset(mi),
        )


def _check_motion_of(spec: ProblemSpec, motion) -> None:
    """Refuse a loaded `motion` that is not of `spec`'s model and motion
    files (compared as resolved paths; a model or table made in memory,
    without a file, cannot be compared and passes)."""
    if not isinstance(motion, Motion):
        raise TypeError(
            f"build_problem(spec, motion): expected a Motion, got {type(motion).__name__}; "
            "load one with mrsolve.kinematics.pipeline.load_motion(spec.model, spec.motion)"
        )
    for name, source, path in (
        ("model", motion.model.source, spec.model),
        ("motion", motion.table.source, spec.motion),
    ):
        if source and Path(source).resolve() != Path(path).resolve():
            raise DataFileError(
                source,
                f"is the {name} file of the motion given to build_problem, not the spec's "
                f"{name} ({path}); pass load_motion(spec.model, spec.motion), or no motion",
            )


def _warn_unspanned(spec: ProblemSpec, moment_arm: np.ndarray) -> None:
    """Warn of the coordinates of `spec` that none of the problem's muscles
    spans (`moment_arm` (n, M, K) [m]): their reserves alone balance them."""
    spanned = np.abs(moment_arm).max(axis=(0, 1)) > MOMENT_ARM_THRESHOLD
    alone = [c for c, s in zip(spec.coordinates, spanned, strict=True) if not s]
    if not alone:
        return
    which = "chosen muscle" if spec.muscles is not None else "muscle"
    carry = (
        "its reserve carries all of its torque"
        if len(alone) == 1
        else "their reserves carry all of their torques"
    )
    warnings.warn(
        f"no {which} spans {', '.join(alone)} (moment arms below {MOMENT_ARM_THRESHOLD:g} m): "
        f"{carry}",
        stacklevel=3,
    )


def build_problem(spec: ProblemSpec, motion: Motion | None = None) -> MuscleRedundancyProblem:
    """The problem `spec` declares.

    Args:
        spec: The problem's files and settings.
        motion: `spec`'s model and motion, when already loaded
            (:func:`mrsolve.kinematics.pipeline.load_motion`); one of other
            files is refused (DataFileError).
    """
    if not isinstance(spec, ProblemSpec):
        raise TypeError(
            f"build_problem(spec): expected a ProblemSpec, got {type(spec).__name__}; build one "
            "with ProblemSpec(model=..., motion=..., coordinates=...)"
        )
    if motion is None:
        motion = load_motion(spec.model, spec.motion, ignore_unsupported=spec.ignore_unsupported)
    else:
        _check_motion_of(spec, motion)
    window = cached_window_data(
        motion,
        spec.coordinates,
        spec.t0,
        spec.t1,
        pad_frames=int(spec.pad_frames),
        loads=spec.loads,
        id_file=spec.id_file,
        cutoff_hz=spec.cutoff_hz,
    )
    model = motion.model
    spans = np.abs(window.moment_arm).max(axis=(0, 2)) > MOMENT_ARM_THRESHOLD
    if spec.muscles is not None:
        for name in spec.muscles:
            if name not in window.muscles:
                raise OptionError("muscles", name, f"muscles of {model.source}")
            if not spans[window.muscles.index(name)]:
                raise OptionError(
                    "muscles",
                    name,
                    f"muscles that span a balanced coordinate; {name} has no moment arm "
                    f"about {', '.join(spec.coordinates)} (above {MOMENT_ARM_THRESHOLD:g} m)",
                )
        names = list(spec.muscles)
    else:
        names = [m for m, s in zip(window.muscles, spans, strict=True) if s]
    if not names:
        raise MrsolveError(f"no muscle of {model.source} spans {', '.join(spec.coordinates)}")
    mi = [window.muscles.index(m) for m in names]
    _warn_unspanned(spec, window.moment_arm[:, mi, :])
    params = MuscleParameters.from_model(
        model,
        names,
        curves=spec.curves,
        tau_a=spec.tau_a,
        tau_d=spec.tau_d,
        kT=spec.kT,
        fiber_damping=spec.fiber_damping,
        rigid_tendons=spec.rigid_tendons,
    )
    data = ProblemData(
        window.times, window.length, window.velocity, window.moment_arm, window.torque
    ).subset(np.asarray(mi), np.arange(len(spec.coordinates)))
    times = motion.table.times
    t0 = float(times[0] if spec.t0 is None else spec.t0)
    t1 = float(times[-1] if spec.t1 is None else spec.t1)
    solved = (float(data.times[0]), float(data.times[-1]))
    names = tuple(names)
    check_groups(spec.estimate, names)
    emg = None if spec.emg is None else load_emg(spec.emg, names, *solved)
    fibers = (
        None
        if spec.fiber_lengths is None
        else load_fiber_lengths(spec.fiber_lengths, names, *solved)
    )
    return MuscleRedundancyProblem(
        params,
        spec.coordinates,
        data,
        t0,
        t1,
        weight=float(spec.weight),
        max_reserve=float(spec.max_reserve),
        tendon_force_scale=float(spec.tendon_force_scale),
        bounds=spec.bounds,
        spec=spec,
        path_switches=tuple(s for s in window.switches if s["muscle"] in names),
        effort_weight=float(spec.effort_weight),
        activation_weight=float(spec.activation_weight),
        averaged_cost=bool(spec.averaged_cost),
        emg=emg,
        fiber_lengths=fibers,
        estimate=spec.estimate,
    )
