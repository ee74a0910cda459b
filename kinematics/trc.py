"""Marker trajectories from ``.trc`` files, in metres.

A TRC file (tab separated) has five header lines::

    PathFileType  4  (X/Y/Z)  subject01_walk1.trc
    DataRate  CameraRate  NumFrames  NumMarkers  Units  OrigDataRate  ...
    60.00     60.00       151        41          mm     60.00         ...
    Frame#  Time  R.ASIS  <blank>  <blank>  L.ASIS ...
    <blank> <blank> X1  Y1  Z1  X2 ...

then one row per frame: frame number, time [s], and x, y, z of every marker
in ``Units``. As OpenSim's ``TRCFileAdapter`` does, marker names are the
non-blank entries of the fourth line after ``Frame#`` and ``Time``, their
count must equal ``NumMarkers``, and a marker with any blank coordinate in a
row is missing in that frame: all three of its coordinates become NaN (cells
missing at the end of a row count as blank). Zeros are kept as zeros (some
exporters write 0 for a missing marker; this reader cannot tell). An empty
line ends the data. The second label of line 4 may be ``Time`` or anything
else (``TRC_gait.trc`` says ``Times``, which OpenSim refuses). Positions
are converted to [m] from ``Units`` (``mm``, ``cm``, ``m``, or spelt out
as OpenSim also reads them: ``millimeters``, ...).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mrsolve.models.exceptions import DataFileError
from mrsolve.models.files import not_a_file

__all__ = ["MarkerTrajectories", "read_trc"]

#: Length of one unit of the Units header, in [m]: OpenSim's spellings
#: (``Units.cpp``: mm, millimeters, cm, centimeters, m, meters, in lower or
#: upper case), and dm.
_UNIT_TO_M = {
    "mm": 1e-3,
    "millimeters": 1e-3,
    "cm": 1e-2,
    "centimeters": 1e-2,
    "dm": 1e-1,
    "m": 1.0,
    "meters": 1.0,
}

#: Farthest a marker coordinate may be from the origin [m]: a larger (or
#: infinite) value is an export fault, not a position in a laboratory.
LARGEST_POSITION = 1e6


@dataclass(frozen=True, eq=False)
class MarkerTrajectories:
    """Markers read from a ``.trc`` file.

    Attributes:
        times: Frame times, shape ``(n,)`` [s].
        names: Marker names, length ``k``.
        positions: Marker positions, shape ``(n, k, 3)`` [m]; NaN where a
            marker is missing.
        data_rate: The DataRate header [Hz].
        units: The Units header as written (values were scaled from it).
        frames: Frame numbers, shape ``(n,)``.
        metadata: All header keys and values, as text.
        source: The file.

    Unpacks as ``times, names, positions = read_trc(path)``.
    """

    times: np.ndarray
    names: tuple[str, ...]
    positions: np.ndarray
    data_rate: float
    units: str
    frames: np.ndarray
    metadata: dict[str, str] = field(default_factory=dict)
    source: str = ""

    def __iter__(self):
        return iter((self.times, self.names, self.positions))

    @property
    def unit(self) -> float:
        """Length of one unit of the file (``units``) [m]."""
        return _UNIT_TO_M[self.units.lower()]

    def marker(self, name: str) -> np.ndarray:
        """Trajectory of one marker, shape ``(n, 3)`` [m]."""
        try:
            return self.positions[:, self.names.index(name), :]
        except ValueError:
            raise DataFileError(
                self.source, f"no marker '{name}'; the markers are: {', '.join(self.names)}"
            ) from None


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.rstrip("\r\n").split("\t")]


def read_trc(path: str | os.PathLike[str]) -> MarkerTrajectories:
    """Read a ``.trc`` marker file.

    Args:
        path: The file.

    Returns:
        The :class:`MarkerTrajectories`, positions in [m].

    Raises:
        DataFileError: Missing file; header not TRC (``PathFileType`` first,
            the keys line, the values line); ``NumMarkers`` not matching the
            names; unknown Units; a cell that is not a number; a row longer
            than the markers allow; time not strictly increasing; no data.
    """
    p = Path(path)
    if problem := not_a_file(p, "a .trc marker file"):
        raise DataFileError(str(p), problem)
    try:
        lines = p.read_text(encoding="utf-8-sig", errors="replace").splitlines()
    except OSError as exc:
        raise DataFileError(str(p), f"cannot be read: {exc.strerror}") from exc
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise DataFileError(
            str(p), "line 1 does not start with 'PathFileType'; expected a TRC header of 5 lines"
        )
    for i in (1, 2):
        if any(len(c.split()) > 1 for c in _cells(lines[i])):
            raise DataFileError(
                str(p),
                f"line {i + 1} separates its cells with spaces; a TRC file separates them with "
                "tabs (as OpenSim's TRCFileAdapter reads it)",
            )
    keys = [c for c in _cells(lines[1]) if c]
    values = [c for c in _cells(lines[2]) if c]
    if len(keys) != len(values):
        raise DataFileError(
            str(p), f"line 2 has {len(keys)} header keys but line 3 has {len(values)} values"
        )
    meta = dict(zip(keys, values, strict=True))
    for key in ("NumMarkers", "Units"):
        if key not in meta:
            raise DataFileError(str(p), f"header (line 2) has no '{key}'; it has {', '.join(keys)}")
    try:
        n_markers = int(meta["NumMarkers"])
    except ValueError:
        raise DataFileError(
            str(p), f"NumMarkers {meta['NumMarkers']!r} is not an integer"
        ) from None
    units = meta["Units"]
    if units.lower() not in _UNIT_TO_M:
        raise DataFileError(
            str(p), f"Units {units!r} not known; expected one of {', '.join(_UNIT_TO_M)}"
        )
    scale = _UNIT_TO_M[units.lower()]
    try:
        rate = float(meta.get("DataRate", "nan"))
    except ValueError:
        rate = math.nan

    labels = [c for c in _cells(lines[3]) if c]
    if len(labels) < 2 or labels[0] != "Frame#":
        raise DataFileError(str(p), "line 4 should start with 'Frame#' and 'Time'")
    names = tuple(labels[2:])
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise DataFileError(
            str(p), f"line 4 names marker(s) {', '.join(twice)} more than once; names must differ"
        )
    if len(names) != n_markers:
        raise DataFileError(
            str(p), f"line 4 names {len(names)} markers but NumMarkers is {n_markers}"
        )

    if (components := [c for c in _cells(lines[4]) if c]) and all(map(_is_number, components)):
        raise DataFileError(
            str(p),
            "line 5 holds numbers where the X1 Y1 Z1 ... labels belong: a header line is "
            "missing (a TRC header has 5 lines: PathFileType, the keys, their values, the "
            "marker names, the X/Y/Z labels)",
        )
    width = 2 + 3 * n_markers
    first = 5
    while first < len(lines) and not lines[first].strip():
        first += 1
    last = first
    while last < len(lines) and lines[last].strip():
        last += 1
    dense = _dense_rows(lines[first:last], width)
    if dense is not None:
        frames, times = dense[:, 0], dense[:, 1]
        positions = dense[:, 2:].reshape(-1, n_markers, 3) * scale
        positions[np.isnan(positions).any(axis=2)] = np.nan
    else:
        frames, times, positions = _rows(p, lines, first, last, names, scale)
    _check_finite(p, first, times, positions, names)
    positions.setflags(write=False)
    return MarkerTrajectories(
        times=np.array(times),
        names=names,
        positions=positions,
        data_rate=rate,
        units=units,
        frames=np.array(frames),
        metadata=meta,
        source=str(p),
    )


def _check_finite(p: Path, first: int, times, positions, names) -> None:
    """Refuse an infinite time, or a coordinate that is infinite or farther
    than :data:`LARGEST_POSITION` from the origin (NaN is a gap)."""
    bad_time = ~np.isfinite(np.asarray(times))
    far = np.abs(np.nan_to_num(positions, nan=0.0)) > LARGEST_POSITION
    if not (bad_time.any() or far.any()):
        return
    row = int(np.flatnonzero(bad_time | far.any(axis=(1, 2)))[0])
    line = first + row + 1  # data rows follow each other from line `first` + 1
    if bad_time[row]:
        raise DataFileError(str(p), f"line {line}: time {times[row]} is not finite")
    c = int(np.flatnonzero(far[row].ravel())[0])
    value = positions[row].ravel()[c]
    raise DataFileError(
        str(p),
        f"line {line}, marker '{names[c // 3]}' {'XYZ'[c % 3]}: "
        f"{'not finite' if np.isinf(value) else f'{value:g} m from the origin'}; a marker lies "
        f"within {LARGEST_POSITION:g} m of it (a missing one is a blank cell)",
    )


def _dense_rows(lines: list[str], width: int) -> np.ndarray | None:
    """The data rows (n, width) when every row has all its cells, each a
    number, and the times strictly increase; else None (then :func:`_rows`
    reads them one cell at a time, with the gaps and the errors)."""
    if not lines:
        return None
    # Blank cells at the end of a row (a trailing tab) are gaps or nothing:
    # without them a full row still has `width` cells.
    cells = [line.rstrip().split("\t") for line in lines]
    if any(len(row) != width for row in cells):
        return None
    try:
        data = np.array(cells, dtype=float)
    except ValueError:  # a blank cell, or not a number
        return None
    if not (np.diff(data[:, 1]) > 0).all():
        return None
    return data


def _rows(p: Path, lines: list[str], first: int, last: int, names, scale: float):
    """Frames, times and positions (n, k, 3) [m] of the rows `first` to
    `last`, cell by cell: blank cells are gaps."""
    n_markers = len(names)
    width = 2 + 3 * n_markers
    frames: list[float] = []
    times: list[float] = []
    rows: list[np.ndarray] = []
    for i in range(first, last):
        line_no = i + 1
        cells = _cells(lines[i])
        if len(cells) > width and any(cells[width:]):
            raise DataFileError(
                str(p),
                f"line {line_no}: {len(cells)} cells; expected at most {width} "
                f"(frame, time and 3 per marker for {n_markers} markers)",
            )
        cells = (cells + [""] * width)[:width]
        xyz = np.full(3 * n_markers, np.nan)
        for c, text in enumerate(cells):
            if not text:
                if c < 2:
                    raise DataFileError(str(p), f"line {line_no}: frame or time is blank")
                continue
            try:
                v = float(text)
            except ValueError:
                what = ("frame", "time")[c] if c < 2 else f"marker '{names[(c - 2) // 3]}'"
                raise DataFileError(
                    str(p), f"line {line_no}, {what}: {text!r} is not a number"
                ) from None
            if c == 0:
                frames.append(v)
            elif c == 1:
                if times and not v > times[-1]:
                    raise DataFileError(
                        str(p),
                        f"line {line_no}: time {text} does not increase "
                        f"(previous {times[-1]}); times must be strictly increasing",
                    )
                times.append(v)
            else:
                xyz[c - 2] = v
        m = xyz.reshape(n_markers, 3)
        m[np.isnan(m).any(axis=1)] = np.nan
        rows.append(m * scale)
    if not rows:
        raise DataFileError(str(p), "no data rows after the 5 header lines")
    return frames, times, np.array(rows)
