"""OpenSim ``.mot`` / ``.sto`` tables: reading, and writing atomically.

A storage file is a header ending with a line ``endheader``, a line of column
labels whose first entry is the time column, then one row of numbers per
sample. Two header styles occur in the example data and both are read:

- version 1 (what OpenSim 4 writes)::

      Coordinates
      version=1
      nRows=151
      nColumns=11
      inDegrees=yes
      endheader

- the older SIMM style (``EMG_gait.mot``), whose lines are ``key value``
  (``datacolumns 25``, ``range 0.001 4.61``) beside ``nRows=`` and
  ``nColumns=``.

The first header line is the table's name unless it is itself a ``key=value``
line. ``key=value`` and ``key value`` lines go into :attr:`Table.metadata`
(values kept as text; free-text lines are joined under ``description``);
``inDegrees`` becomes :attr:`Table.in_degrees`, except that an old-version
``.mot`` (no ``version=`` >= 1: a SIMM motion) is in degrees whatever its
header says, as OpenSim's ``Storage`` reads it (with a warning where it says
``inDegrees=no``); when absent, ``False``. Cells are separated by tabs or any
whitespace. Every row must have one number per label, no cell may be NaN
and time must strictly increase; otherwise :class:`DataFileError` names the
file and the line.

:func:`write_sto` writes the format of the reference files in
``reference_opensim/``: header ``name``, ``version=1``, ``nRows``,
``nColumns`` (time included), ``inDegrees``, ``endheader``, then a
tab-separated ``time`` row of labels and the rows, time as ``%.8f`` and
values as ``%.10g``. The file is written to a temporary file in the same
folder and moved into place with :func:`os.replace`, so a reader never sees
half a file.
"""

from __future__ import annotations

import math
import os
import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mrsolve.models.exceptions import DataFileError
from mrsolve.models.files import not_a_file, write_atomic

__all__ = [
    "Table",
    "read_table",
    "write_sto",
    "write_sto_files",
    "sto_file_texts",
    "sto_text",
    "format_sto",
]

_ENDHEADER = "endheader"
# Header keys of the older SIMM-style motion files, written "key value".
_SIMM_KEYS = frozenset({"name", "datacolumns", "datarows", "range"})


@dataclass(frozen=True, eq=False)
class Table:
    """A time series read from (or to be written to) a storage file.

    Attributes:
        times: Sample times, strictly increasing, shape ``(n,)`` [s].
        labels: Column labels without the time column, length ``m``.
        data: Values, shape ``(n, m)``; units as in the file (rotational
            coordinates in [deg] when :attr:`in_degrees`, else [rad]; [m],
            [N], [N m] for the rest).
        in_degrees: The file's ``inDegrees`` flag.
        name: The header's first line (OpenSim's storage name).
        metadata: Other header entries, values as text.
        source: The file the table was read from ("" if built in memory);
            used to name the file in errors.

    The arrays are stored read-only so that a table cannot change under a
    caller that keeps it; tables compare by identity.
    """

    times: np.ndarray
    labels: tuple[str, ...]
    data: np.ndarray
    in_degrees: bool = False
    name: str = ""
    metadata: dict[str, str] = field(default_factory=dict)
    source: str = ""

    def __post_init__(self) -> None:
        times = np.array(self.times, dtype=float).reshape(-1)
        labels = tuple(str(lab) for lab in self.labels)
        data = np.array(self.data, dtype=float)
        if data.ndim == 1 and len(labels) == 1:
            data = data.reshape(-1, 1)
        if data.shape != (times.size, len(labels)):
            raise ValueError(
                f"Table data has shape {data.shape}; expected ({times.size}, {len(labels)}) "
                "for that many times and labels"
            )
        times.setflags(write=False)
        data.setflags(write=False)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "labels", labels)
        object.__setattr__(self, "data", data)
        object.__setattr__(self, "metadata", dict(self.metadata))

    @property
    def n_rows(self) -> int:
        """Number of samples."""
        return int(self.times.size)

    def index(self, label: str) -> int:
        """Column index of ``label``; :class:`DataFileError` if it is absent
        or appears more than once."""
        hits = [i for i, lab in enumerate(self.labels) if lab == label]
        if len(hits) == 1:
            return hits[0]
        where = self.source or f"table '{self.name}'"
        if not hits:
            raise DataFileError(
                where, f"no column '{label}'; the columns are: {', '.join(self.labels)}"
            )
        raise DataFileError(
            where, f"column '{label}' appears {len(hits)} times; labels must be unique to select it"
        )

    def column(self, label: str) -> np.ndarray:
        """The values of one column, shape ``(n,)``."""
        return self.data[:, self.index(label)]

    def select(self, labels: Sequence[str]) -> Table:
        """A table with only ``labels``, in that order."""
        idx = [self.index(lab) for lab in labels]
        return Table(
            self.times,
            tuple(labels),
            self.data[:, idx],
            self.in_degrees,
            self.name,
            self.metadata,
            self.source,
        )

    def window(self, t0: float, t1: float, tol: float = 1e-9) -> Table:
        """The rows with ``t0 - tol <= time <= t1 + tol`` [s].

        ``tol`` [s] absorbs the rounding of times printed with 8 decimals.
        """
        if t1 < t0:
            raise ValueError(f"window end {t1} s is before its start {t0} s")
        keep = (self.times >= t0 - tol) & (self.times <= t1 + tol)
        if not keep.any():
            where = self.source or f"table '{self.name}'"
            raise DataFileError(
                where,
                f"no samples between {t0} s and {t1} s; the data cover "
                f"{self.times[0]} s to {self.times[-1]} s",
            )
        return Table(
            self.times[keep],
            self.labels,
            self.data[keep],
            self.in_degrees,
            self.name,
            self.metadata,
            self.source,
        )


def _parse_header(header: list[str]) -> tuple[str, dict[str, str]]:
    name = ""
    metadata: dict[str, str] = {}
    free_text: list[str] = []
    for k, raw in enumerate(header):
        line = raw.strip()
        if not line:
            continue
        if "=" in line:
            key, value = line.split("=", 1)
            metadata[key.strip()] = value.strip()
        elif k == 0:
            name = line
        else:
            parts = line.split(None, 1)
            if len(parts) == 2 and parts[0].lower() in _SIMM_KEYS:
                metadata[parts[0]] = parts[1].strip()
            else:
                free_text.append(line)
    if free_text:
        metadata["description"] = "\n".join(free_text)
    return name, metadata


def _parse_bool(path: Path, key: str, value: str, line_no: int) -> bool:
    v = value.strip().lower()
    if v in ("yes", "true", "1"):
        return True
    if v in ("no", "false", "0"):
        return False
    raise DataFileError(str(path), f"line {line_no}: {key}={value!r}; expected yes or no")


def _to_float(token: str) -> float:
    # Python's float() also accepts "1_000"; a storage file never contains that.
    if "_" in token:
        raise ValueError(token)
    return float(token)


def read_table(path: str | os.PathLike[str]) -> Table:
    """Read an OpenSim ``.mot`` or ``.sto`` file (either header style).

    Args:
        path: The file.

    Returns:
        The :class:`Table`; times [s], values in the file's units.

    Raises:
        DataFileError: The file is missing or unreadable, has no
            ``endheader`` line or no labels, a cell is not a number or is
            NaN or infinite, a row has the wrong number of cells, time does not strictly
            increase, or ``nRows`` / ``nColumns`` disagree with the content.
    """
    p = Path(path)
    if problem := not_a_file(p, "an OpenSim .mot or .sto file"):
        raise DataFileError(str(p), problem)
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise DataFileError(str(p), f"cannot be read: {exc.strerror}") from exc
    lines = text.splitlines()

    end = next((i for i, ln in enumerate(lines) if ln.strip().lower() == _ENDHEADER), None)
    if end is None:
        raise DataFileError(
            str(p),
            "no 'endheader' line; an OpenSim .mot/.sto file starts with a header "
            "(name, version=1, nRows=, nColumns=, inDegrees=) closed by a line 'endheader', "
            "then a line of column labels",
        )
    name, metadata = _parse_header(lines[:end])
    in_degrees = _default_in_degrees(p, metadata)
    if "inDegrees" in metadata:
        line_no = next(
            i + 1 for i, ln in enumerate(lines[:end]) if ln.strip().startswith("inDegrees")
        )
        stated = _parse_bool(p, "inDegrees", metadata.pop("inDegrees"), line_no)
    else:  # what the description says, if anything
        stated = False if "Angles are in radians." in metadata.get("description", "") else None
    if in_degrees and stated is False:
        warnings.warn(
            f"{p}: an old-version .mot (no version=1 line) that says its angles are radians "
            "is read in degrees, as OpenSim's Storage reads every such file; add version=1 "
            "to its header if they are radians",
            stacklevel=2,
        )
    in_degrees = in_degrees or bool(stated)

    label_idx = next((i for i in range(end + 1, len(lines)) if lines[i].strip()), None)
    if label_idx is None:
        raise DataFileError(
            str(p), f"no column labels after 'endheader' (line {end + 1}); expected 'time\\t...'"
        )
    label_line = lines[label_idx].strip()
    sep = "\t" if "\t" in label_line else None
    labels = [tok.strip() for tok in label_line.split(sep) if tok.strip()]
    if len(labels) < 1 or labels[0].lower() != "time":
        raise DataFileError(
            str(p),
            f"line {label_idx + 1}: the first column label is {labels[0]!r}; expected 'time'"
            if labels
            else f"line {label_idx + 1}: empty label line",
        )
    n_cols = len(labels)

    rows: list[list[float]] = []
    row_lines: list[int] = []
    for i in range(label_idx + 1, len(lines)):
        tokens = lines[i].split()
        if not tokens:
            continue
        line_no = i + 1
        if len(tokens) != n_cols:
            raise DataFileError(
                str(p),
                f"line {line_no}: {len(tokens)} cells; expected {n_cols} (time and "
                f"{n_cols - 1} columns, as in the label line {label_idx + 1})",
            )
        try:
            values = [_to_float(tok) for tok in tokens]
        except ValueError:
            bad = next(k for k, tok in enumerate(tokens) if not _is_number(tok))
            raise DataFileError(
                str(p),
                f"line {line_no}, column '{labels[bad]}': {tokens[bad]!r} is not a number",
            ) from None
        for k, v in enumerate(values):
            if not math.isfinite(v):
                what = "NaN" if math.isnan(v) else f"{tokens[k]!r} (not finite)"
                raise DataFileError(
                    str(p),
                    f"line {line_no}, column '{labels[k]}': {what}; every cell must hold a "
                    "finite number (fill or cut gaps before using the file)",
                )
        if rows and not values[0] > rows[-1][0]:
            raise DataFileError(
                str(p),
                f"line {line_no}: time {tokens[0]} does not increase "
                f"(previous row, line {row_lines[-1]}, has {rows[-1][0]!r}); "
                "times must be strictly increasing",
            )
        rows.append(values)
        row_lines.append(line_no)

    if not rows:
        raise DataFileError(str(p), f"no data rows after the label line {label_idx + 1}")
    _check_count(p, metadata, "nRows", len(rows), "data rows")
    _check_count(p, metadata, "nColumns", n_cols, "columns (time included)")

    arr = np.asarray(rows, dtype=float)
    return Table(
        times=arr[:, 0],
        labels=tuple(labels[1:]),
        data=arr[:, 1:],
        in_degrees=in_degrees,
        name=name,
        metadata=metadata,
        source=str(p),
    )


def _default_in_degrees(p: Path, metadata: dict[str, str]) -> bool:
    """Whether OpenSim's Storage reads the file in degrees before its
    ``inDegrees`` line: an old-version (no ``version=`` >= 1) ``.mot`` is a
    SIMM motion, in degrees whatever its header says (``Storage::Storage``);
    an old ``.sto`` that says "Angles are in degrees." too; anything else
    is in radians unless ``inDegrees`` says otherwise."""
    try:
        version = int(metadata.get("version", "0"))
    except ValueError:
        version = 0
    if version >= 1:
        return False
    if p.suffix.lower() == ".mot":
        return True
    return "Angles are in degrees." in metadata.get("description", "").splitlines()


def _is_number(token: str) -> bool:
    try:
        _to_float(token)
    except ValueError:
        return False
    return True


def _check_count(p: Path, metadata: dict[str, str], key: str, actual: int, what: str) -> None:
    if key not in metadata:
        return
    try:
        declared = int(metadata[key])
    except ValueError:
        raise DataFileError(str(p), f"header {key}={metadata[key]!r} is not an integer") from None
    if declared != actual:
        raise DataFileError(
            str(p),
            f"header says {key}={declared} but the file has {actual} {what} "
            "(truncated or edited file?)",
        )


def _parts(table_or_parts: Any) -> tuple[np.ndarray, tuple[str, ...], np.ndarray, str, bool]:
    if isinstance(table_or_parts, Table):
        t = table_or_parts
        return t.times, t.labels, t.data, t.name, t.in_degrees
    try:
        times, labels, data = table_or_parts
    except (TypeError, ValueError):
        raise TypeError("write_sto expects a Table or a (times, labels, data) tuple") from None
    tab = Table(times, tuple(labels), data)
    return tab.times, tab.labels, tab.data, "", False


def format_sto(
    table_or_parts: Table | tuple[Any, Sequence[str], Any],
    *,
    name: str | None = None,
    in_degrees: bool | None = None,
    time_format: str = ".8f",
    value_format: str = ".10g",
    description: str = "",
) -> str:
    """The text :func:`write_sto` writes (see there for the arguments)."""
    times, labels, data, t_name, t_deg = _parts(table_or_parts)
    name = t_name if name is None else name
    in_degrees = t_deg if in_degrees is None else in_degrees
    if not name:
        name = "storage"
    for lab in labels:
        if not lab or any(c in lab for c in "\t\n\r"):
            raise ValueError(f"column label {lab!r} is empty or holds a tab or newline")
    out = [
        f"{name}\nversion=1\nnRows={len(times)}\nnColumns={len(labels) + 1}\n"
        f"inDegrees={'yes' if in_degrees else 'no'}\n{description}{_ENDHEADER}\n",
        "time\t" + "\t".join(labels) + "\n",
    ]
    row_format = _row_format(time_format, value_format, len(labels))
    if row_format is not None:
        out += [row_format % tuple(row) for row in np.column_stack([times, data]).tolist()]
        return "".join(out)
    for t, row in zip(times.tolist(), data.tolist(), strict=True):
        out.append(
            format(t, time_format) + "\t" + "\t".join(format(v, value_format) for v in row) + "\n"
        )
    return "".join(out)


# A format spec that printf-style formatting reads as format() does (width,
# precision, a float type): e.g. "16.8f", ".10g".
_PRINTF_SPEC = re.compile(r"\d*(\.\d+)?[eEfFgG]")


def _row_format(time_format: str, value_format: str, n: int) -> str | None:
    """One row's printf-style format (time and `n` values), when both specs
    mean the same to printf as to format(); else None."""
    if not (_PRINTF_SPEC.fullmatch(time_format) and _PRINTF_SPEC.fullmatch(value_format)):
        return None
    return "%" + time_format + ("\t%" + value_format) * n + "\n"


def sto_text(
    path: str | os.PathLike[str],
    table_or_parts: Table | tuple[Any, Sequence[str], Any],
    *,
    name: str | None = None,
    in_degrees: bool | None = None,
    time_format: str = ".8f",
    value_format: str = ".10g",
    description: str = "",
) -> str:
    """The text of a storage file (as :func:`format_sto`), refusing data
    :func:`read_table` would refuse: NaN or infinite cells, times that do
    not strictly increase (DataFileError naming `path`, the file it is for)."""
    times, _, data, _, _ = _parts(table_or_parts)
    cells = np.column_stack([times, data])
    if not np.isfinite(cells).all():
        r, c = np.argwhere(~np.isfinite(cells))[0]
        what = "NaN" if np.isnan(cells[r, c]) else f"{cells[r, c]}"
        raise DataFileError(
            str(path), f"refusing to write {what} (row {r}, column {c}); results must be finite"
        )
    if times.size > 1 and not np.all(np.diff(times) > 0):
        raise DataFileError(str(path), "refusing to write: times do not strictly increase")
    return format_sto(
        table_or_parts,
        name=name,
        in_degrees=in_degrees,
        time_format=time_format,
        value_format=value_format,
        description=description,
    )


def write_sto(
    path: str | os.PathLike[str],
    table_or_parts: Table | tuple[Any, Sequence[str], Any],
    *,
    name: str | None = None,
    in_degrees: bool | None = None,
    time_format: str = ".8f",
    value_format: str = ".10g",
    description: str = "",
) -> Path:
    """Write a storage file in OpenSim's ``.sto`` format, atomically.

    Args:
        path: Destination file; its folder must exist.
        table_or_parts: A :class:`Table`, or ``(times (n,) [s], labels (m),
            data (n, m))``.
        name: Header name (default: the table's name, else ``"storage"``).
        in_degrees: ``inDegrees`` flag (default: the table's, else ``no``).
        time_format: :func:`format` spec of the time column (``.8f`` as in
            the reference files).
        value_format: :func:`format` spec of the values (``.10g``).
        description: Text written as it is between the ``inDegrees`` line
            and ``endheader`` (OpenSim's storage description; lines end
            with newlines).

    Returns:
        The path written.

    Raises:
        DataFileError: The folder does not exist or cannot be written, or
            the data hold NaN or infinite values (a file that
            :func:`read_table` would refuse).
    """
    p = Path(path)
    text = sto_text(
        p,
        table_or_parts,
        name=name,
        in_degrees=in_degrees,
        time_format=time_format,
        value_format=value_format,
        description=description,
    )
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        raise DataFileError(str(p), f"folder {folder} does not exist; create it first")
    try:
        write_atomic(p, text)
    except OSError as exc:
        raise DataFileError(str(p), f"could not be written: {exc.strerror or exc}") from exc
    return p


def sto_file_texts(
    folder: str | os.PathLike[str],
    tables: Mapping[str, Table | tuple[Table, Mapping[str, Any]]],
) -> dict[str, str]:
    """The texts (file name -> text) of the storage files `tables` names
    (as for :func:`write_sto_files`), every one checked by :func:`sto_text`
    (DataFileError naming the file in `folder` it is for)."""
    texts = {}
    for name, item in tables.items():
        table, options = item if isinstance(item, tuple) else (item, {})
        texts[name] = sto_text(Path(folder) / name, table, **options)
    return texts


def write_sto_files(
    folder: str | os.PathLike[str],
    tables: Mapping[str, Table | tuple[Table, Mapping[str, Any]]],
) -> list[Path]:
    """Write several storage files into `folder` (created if needed), each
    atomically: file name -> a :class:`Table`, or ``(table, options)`` with
    :func:`write_sto`'s keyword options. Every file is rendered and checked
    before the first is written, so data that cannot be written leave no
    partial set of results. Returns the paths written.

    Raises:
        DataFileError: A table :func:`write_sto` would refuse (nothing is
            written then), or the folder cannot be created or written.
    """
    out = Path(folder)
    texts = sto_file_texts(out, tables)
    try:
        out.mkdir(parents=True, exist_ok=True)
        return [write_atomic(out / name, text) for name, text in texts.items()]
    except OSError as e:
        raise DataFileError(str(out), f"cannot write the results ({e.strerror or e})") from e
