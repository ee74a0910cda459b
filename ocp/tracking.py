"""Measured muscle data the problem can be informed by: EMG envelopes and
ultrasound fiber lengths.

EMG. An EMG file (``.mot``/``.sto``, one column per channel, processed
envelopes normalized to about [0, 1]) and a map from channels to muscles
(one channel may drive several muscles, e.g. ``VL_l`` for ``vas_lat_l`` and
``vas_int_l``). Each channel gets a scale factor, a decision variable within
bounds (the envelope's normalization is unknown), and the scaled EMG s e_EMG
enters the problem by :attr:`EMGSpec.mode`:

- ``track``: the cost adds :attr:`EMGSpec.weight` x (e - s e_EMG)^2 of each
  mapped muscle's excitation e;
- ``bound``: each mapped muscle's activation stays within +-`bound` of
  s e_EMG (and the tracking term is added if its weight is not 0);
- ``driven``: the same with `bound` 0 (a = s e_EMG).

Ultrasound. A file of fascicle lengths [mm] (one column per muscle, named
after it); the cost adds :attr:`FiberLengthSpec.weight` x ((l_M - l_US) / l_M^0)^2,
l_M^0 the model's (generic) optimal fiber length.

Both are interpolated linearly at the collocation points (as the
MuscleRedundancySolver does) and must cover the solved window.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mrsolve.kinematics.storage import read_table
from mrsolve.models.exceptions import DataFileError, OptionError

__all__ = [
    "EMG_MODES",
    "EMGSpec",
    "EMGData",
    "FiberLengthSpec",
    "FiberLengthData",
    "read_emg_map",
    "load_emg",
    "load_fiber_lengths",
]

EMG_MODES = ("track", "bound", "driven")
#: Processed envelopes dip slightly below 0 where the filter rings; such
#: values down to this are set to 0 with a warning, lower ones refused [-].
EMG_NEGATIVE_TOLERANCE = 0.05
#: A normalized envelope above this is not normalized (raw volts or mV) [-].
EMG_MAX = 10.0
#: Ultrasound fascicle lengths in mm lie in this range; values outside are
#: in another unit (m: 0.05; um: 50000) [mm].
US_RANGE_MM = (5.0, 500.0)
#: Time tolerance for the data covering the window [s].
COVER_TOL = 1e-6


@dataclass(frozen=True)
class EMGSpec:
    """EMG in files and settings.

    Attributes:
        file: The EMG file (.mot/.sto).
        mapping: (channel, (muscles...)) pairs; channels not listed are not
            used.
        mode: ``track``, ``bound`` or ``driven``.
        bound: Half-width of the band around the scaled EMG, ``bound`` mode
            [-].
        scale: (min, max) of each channel's scale factor [-].
        weight: Weight of the tracking term [-] (any mode; 0: none).
    """

    file: str
    mapping: tuple[tuple[str, tuple[str, ...]], ...]
    mode: str = "track"
    bound: float = 0.1
    scale: tuple[float, float] = (0.01, 5.0)
    weight: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "file", str(self.file))
        pairs = self.mapping.items() if isinstance(self.mapping, dict) else self.mapping
        mapping = tuple(
            (str(ch), (m,) if isinstance(m, str) else tuple(str(x) for x in m)) for ch, m in pairs
        )
        object.__setattr__(self, "mapping", mapping)
        if not mapping:
            raise OptionError("emg map", {}, "at least one channel mapped to a muscle")
        for ch, muscles in mapping:
            if not muscles:
                raise OptionError("emg map", ch, "a channel mapped to at least one muscle")
        if self.mode not in EMG_MODES:
            raise OptionError("emg mode", self.mode, " or ".join(EMG_MODES))
        if not (math.isfinite(self.bound) and self.bound >= 0):
            raise OptionError("emg bound", self.bound, "a number >= 0")
        lo, hi = (float(v) for v in self.scale)
        if not 0 < lo <= hi < math.inf:
            raise OptionError("emg scale", self.scale, "finite bounds 0 < min <= max")
        object.__setattr__(self, "scale", (lo, hi))
        if not (math.isfinite(self.weight) and self.weight >= 0):
            raise OptionError("emg weight", self.weight, "a number >= 0")
        if self.mode == "track" and self.weight == 0:
            raise OptionError("emg weight", self.weight, "a weight > 0 to track the EMG")

    @property
    def band(self) -> float:
        """The band's half-width: `bound`, or 0 when EMG-driven."""
        return 0.0 if self.mode == "driven" else float(self.bound)

    def to_dict(self) -> dict:
        return {
            "file": self.file,
            "mapping": {ch: list(m) for ch, m in self.mapping},
            "mode": self.mode,
            "bound": self.bound,
            "scale": list(self.scale),
            "weight": self.weight,
        }

    @staticmethod
    def from_dict(d: dict) -> EMGSpec:
        return EMGSpec(
            d["file"],
            tuple(d["mapping"].items()),
            d.get("mode", "track"),
            d.get("bound", 0.1),
            tuple(d.get("scale", (0.01, 5.0))),
            d.get("weight", 1.0),
        )


@dataclass(frozen=True)
class FiberLengthSpec:
    """Measured fiber lengths in a file.

    Attributes:
        file: Fascicle lengths [mm], one column per muscle, named after it.
        weight: Weight of the tracking term [-].
    """

    file: str
    weight: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "file", str(self.file))
        if not (math.isfinite(self.weight) and self.weight > 0):
            raise OptionError("us weight", self.weight, "a number > 0")

    def to_dict(self) -> dict:
        return {"file": self.file, "weight": self.weight}


def read_emg_map(path: str | Path) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """Channel -> muscles from a file of ``CHANNEL = muscle`` or ``CHANNEL =
    muscle, copy`` lines (``#`` starts a comment; quotes and brackets
    around the names are allowed, so a TOML table of strings or lists of
    strings reads the same)."""
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise DataFileError(str(p), "EMG map not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise DataFileError(str(p), f"cannot read the EMG map ({e})") from None
    out, seen = [], set()
    for number, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        channel, sep, value = (part.strip() for part in line.partition("="))
        muscles = [m.strip().strip("\"'") for m in value.strip("[]").split(",")]
        muscles = [m for m in muscles if m]
        channel = channel.strip("\"'")
        if not sep or not channel or not muscles:
            raise DataFileError(
                str(p), f"line {number}: {line!r}: give CHANNEL = muscle[, muscle...]"
            )
        if channel in seen:
            raise DataFileError(str(p), f"line {number}: channel {channel!r} mapped twice")
        seen.add(channel)
        out.append((channel, tuple(muscles)))
    if not out:
        raise DataFileError(str(p), "maps no channel to a muscle")
    return tuple(out)


@dataclass(frozen=True, eq=False)
class EMGData:
    """EMG of the problem's muscles.

    Attributes:
        spec: What it came from.
        channels: The channels used, in map order.
        muscles: Indices of the problem's muscles that have EMG.
        channel_of: (len(muscles),) each such muscle's channel (index).
        times: (n,) sample times [s].
        values: (n, n_channels) envelopes [-].
    """

    spec: EMGSpec
    channels: tuple[str, ...]
    muscles: np.ndarray
    channel_of: np.ndarray
    times: np.ndarray
    values: np.ndarray = field(repr=False)

    def sample(self, t: np.ndarray) -> np.ndarray:
        """(len(t), n_channels) envelopes at times `t` [s] (linear)."""
        return _linear(self.times, self.values, t)

    def subset(self, muscles: np.ndarray) -> EMGData:
        """The EMG of some of the problem's muscles (indices), renumbered."""
        keep, renumbered = _renumber(self.muscles, muscles)
        return EMGData(
            self.spec, self.channels, renumbered, self.channel_of[keep], self.times, self.values
        )


@dataclass(frozen=True, eq=False)
class FiberLengthData:
    """Measured fiber lengths of some of the problem's muscles.

    Attributes:
        spec: What they came from.
        muscles: Indices of the problem's muscles measured.
        times: (n,) sample times [s].
        values: (n, len(muscles)) fiber lengths [m].
    """

    spec: FiberLengthSpec
    muscles: np.ndarray
    times: np.ndarray
    values: np.ndarray = field(repr=False)

    def sample(self, t: np.ndarray) -> np.ndarray:
        """(len(t), len(muscles)) fiber lengths at times `t` [s] [m] (linear)."""
        return _linear(self.times, self.values, t)

    def subset(self, muscles: np.ndarray) -> FiberLengthData:
        """The measurements of some of the problem's muscles (indices), renumbered."""
        keep, renumbered = _renumber(self.muscles, muscles)
        return FiberLengthData(self.spec, renumbered, self.times, self.values[:, keep])


def _linear(times: np.ndarray, values: np.ndarray, t) -> np.ndarray:
    """(len(t), columns) of `values` interpolated linearly at `t` [s]."""
    t = np.asarray(t, dtype=float)
    return np.column_stack([np.interp(t, times, v) for v in values.T])


def _renumber(members: np.ndarray, muscles) -> tuple[np.ndarray, np.ndarray]:
    """Which of `members` (muscle indices) are among `muscles` (indices of
    a subproblem's muscles), and their indices in the subproblem."""
    muscles = np.asarray(muscles)
    keep = np.isin(members, muscles)
    where = {int(m): k for k, m in enumerate(muscles)}
    return keep, np.array([where[int(m)] for m in members[keep]], dtype=int)


def _covers(path, times: np.ndarray, t0: float, t1: float, what: str) -> None:
    if times[0] > t0 + COVER_TOL or times[-1] < t1 - COVER_TOL:
        raise DataFileError(
            str(path),
            f"{what} covers {times[0]:g} s to {times[-1]:g} s; the problem needs "
            f"{t0:g} s to {t1:g} s",
        )


def load_emg(spec: EMGSpec, muscles: tuple[str, ...], t0: float, t1: float) -> EMGData:
    """The EMG of `spec` for the problem's `muscles` over its solved window
    [t0, t1] [s], checked: every mapped channel in the file and every mapped
    muscle in the problem, the window covered, the envelopes non-negative
    (small negative dips set to 0 with a warning) and normalized."""
    table = read_table(spec.file)
    channels, rows, of = [], [], []
    for ch, names in spec.mapping:
        if ch not in table.labels:
            raise DataFileError(
                spec.file,
                f"no channel {ch!r} for muscles {', '.join(names)}; channels: "
                f"{', '.join(table.labels)}",
            )
        for name in names:
            if name not in muscles:
                raise OptionError(
                    "emg map", f"{ch} -> {name}", f"muscles of the problem ({', '.join(muscles)})"
                )
            if muscles.index(name) in rows:
                raise OptionError("emg map", name, "each muscle mapped from one channel")
            rows.append(muscles.index(name))
            of.append(len(channels))
        channels.append(ch)
    _covers(spec.file, table.times, t0, t1, "the EMG")
    inside = (table.times >= t0 - 0.05) & (table.times <= t1 + 0.05)
    values = np.column_stack([table.column(ch) for ch in channels])
    low = values[inside].min(axis=0)
    if (low < -EMG_NEGATIVE_TOLERANCE).any():
        k = int(np.argmin(low))
        raise DataFileError(
            spec.file,
            f"channel {channels[k]!r} goes down to {low[k]:.3g}; processed EMG envelopes are "
            f">= 0 (dips to -{EMG_NEGATIVE_TOLERANCE:g} are set to 0)",
        )
    if (low < 0).any():
        dipping = [channels[k] for k in np.flatnonzero(low < 0)]
        warnings.warn(
            f"{spec.file}: channels {', '.join(dipping)} dip below 0 (to {low.min():.3g}); "
            "set to 0",
            stacklevel=2,
        )
    high = values[inside].max(axis=0)
    if (high > EMG_MAX).any():
        k = int(np.argmax(high))
        raise DataFileError(
            spec.file,
            f"channel {channels[k]!r} reaches {high[k]:.4g}; give envelopes normalized to "
            f"about [0, 1] (at most {EMG_MAX:g})",
        )
    silent = [ch for k, ch in enumerate(channels) if not values[inside, k].any()]
    if silent:
        warnings.warn(
            f"{spec.file}: channels {', '.join(silent)} are 0 throughout {t0:g} s to {t1:g} s "
            "(no signal): their muscles are informed towards 0, and their correlation with "
            "the excitations is undefined (null in summary.json)",
            stacklevel=2,
        )
    order = np.argsort(rows, kind="stable")
    return EMGData(
        spec,
        tuple(channels),
        np.asarray(rows, dtype=int)[order],
        np.asarray(of, dtype=int)[order],
        table.times,
        np.maximum(values, 0.0),
    )


def load_fiber_lengths(
    spec: FiberLengthSpec, muscles: tuple[str, ...], t0: float, t1: float
) -> FiberLengthData:
    """Ultrasound fiber lengths of `spec` (mm; columns named after the
    problem's muscles) over [t0, t1] [s], checked: the muscles in the
    problem, the window covered, values that are millimetres."""
    path = spec.file
    table = read_table(path)
    unknown = [m for m in table.labels if m not in muscles]
    if unknown:
        raise OptionError(
            "us",
            ", ".join(unknown),
            f"columns named after muscles of the problem ({', '.join(muscles)})",
        )
    _covers(path, table.times, t0, t1, "the ultrasound")
    lo, hi = float(table.data.min()), float(table.data.max())
    if lo < US_RANGE_MM[0] or hi > US_RANGE_MM[1]:
        unit = "metres" if hi < US_RANGE_MM[0] else "micrometres" if lo > US_RANGE_MM[1] else ""
        raise DataFileError(
            str(path),
            f"fiber lengths from {lo:.4g} to {hi:.4g}: not millimetres"
            + (f" (they look like {unit})" if unit else "")
            + f"; give them in mm ({US_RANGE_MM[0]:g} to {US_RANGE_MM[1]:g})",
        )
    rows = [muscles.index(m) for m in table.labels]
    order = np.argsort(rows, kind="stable")
    return FiberLengthData(
        spec,
        np.asarray(rows, dtype=int)[order],
        table.times,
        table.data[:, order] * 1e-3,
    )


def emg_agreement(sol, emg: EMGData | None = None, scales: np.ndarray | None = None) -> list[dict]:
    """How a solution's excitations agree with EMG, per EMG muscle, over the
    reported window's mesh points: Pearson correlation [-] (None where
    the EMG or the excitation is constant, with ``correlation_undefined``
    saying which) and RMS of excitation minus scaled EMG [-].

    Args:
        sol: A :class:`~mrsolve.ocp.solution.Solution`.
        emg: The EMG (default: the solution's problem's).
        scales: Each channel's scale factor (default: the solution's; give
            an EMG-informed solution's to compare a solution without EMG on
            the same terms).
    """
    emg = emg if emg is not None else sol.problem.emg
    scales = sol.emg_scales if scales is None else np.asarray(scales, dtype=float)
    envelope = emg.sample(sol.times)
    names = sol.problem.muscles.names
    rows = []
    for muscle, channel in zip(emg.muscles, emg.channel_of, strict=True):
        e = sol.excitations[:, muscle]
        x = envelope[:, channel]
        row = {
            "muscle": names[muscle],
            "channel": emg.channels[channel],
            "scale": float(scales[channel]),
            "correlation": None,
            "rms": float(np.sqrt(np.mean((e - scales[channel] * x) ** 2))),
        }
        # Pearson's r of a constant series is 0/0: null (valid JSON), with why.
        if x.std() == 0:
            row["correlation_undefined"] = "the EMG channel is constant over the window"
        elif e.std() == 0:
            row["correlation_undefined"] = "the excitation is constant over the window"
        else:
            row["correlation"] = float(np.corrcoef(e, x)[0, 1])
        rows.append(row)
    return rows


def fiber_length_agreement(sol, measured: FiberLengthData | None = None) -> list[dict]:
    """RMS and largest difference [mm] between a solution's fiber lengths
    and measured ones, per measured muscle, over the reported window's mesh
    points (`measured` default: the solution's problem's)."""
    measured = measured if measured is not None else sol.problem.fiber_lengths
    values = measured.sample(sol.times)
    rows = []
    for k, muscle in enumerate(measured.muscles):
        d = (sol.fiber_lengths[:, muscle] - values[:, k]) * 1e3
        rows.append(
            {
                "muscle": sol.problem.muscles.names[muscle],
                "rms_mm": float(np.sqrt(np.mean(d**2))),
                "max_mm": float(np.abs(d).max()),
            }
        )
    return rows


def emg_comparison(informed, baseline) -> dict:
    """How EMG changed a solution: each EMG muscle's correlation and RMS
    between excitations and EMG in the solution without EMG (`baseline`,
    with the informed solution's scale factors) and with it (`informed`),
    their means, and each coordinate's RMS reserve [N m] in both."""
    emg = informed.problem.emg
    scales = informed.emg_scales
    before = emg_agreement(baseline, emg, scales)
    after = emg_agreement(informed, emg, scales)
    muscles = [
        {
            "muscle": a["muscle"],
            "channel": a["channel"],
            "scale": a["scale"],
            "correlation_without_emg": b["correlation"],
            "correlation_with_emg": a["correlation"],
            "rms_without_emg": b["rms"],
            "rms_with_emg": a["rms"],
        }
        for a, b in zip(after, before, strict=True)
    ]

    def mean(key):
        values = [m[key] for m in muscles if m[key] is not None]
        return float(np.mean(values)) if values else None

    def reserves(sol):
        rms = np.sqrt(np.mean(sol.reserves**2, axis=0))
        return dict(zip(sol.problem.coordinates, rms.tolist(), strict=True))

    return {
        "muscles": muscles,
        "mean_correlation_without_emg": mean("correlation_without_emg"),
        "mean_correlation_with_emg": mean("correlation_with_emg"),
        "mean_rms_without_emg": mean("rms_without_emg"),
        "mean_rms_with_emg": mean("rms_with_emg"),
        "reserve_rms_without_emg": reserves(baseline),
        "reserve_rms_with_emg": reserves(informed),
    }
