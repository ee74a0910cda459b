"""A solve's output folder, read back: ``summary.json`` and the ``.sto``
tables that :meth:`mrsolve.ocp.solution.Solution.write` (or the ``static``
command) wrote.

Only ``summary.json`` and ``activations.sto`` are required; the other tables
are read when present (a static optimization folder has no excitations,
normalized tendon forces or fiber lengths).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mrsolve.kinematics.storage import Table, read_table
from mrsolve.models.exceptions import DataFileError

__all__ = ["Result", "read_result"]

_TABLES = (
    "excitations",
    "activations",
    "tendon_forces",
    "normalized_tendon_forces",
    "fiber_lengths",
    "reserves",
)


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
        return self.summary.get("method") == "static optimization"

    @property
    def label(self) -> str:
        """A short name for legends: the formulation and transcription, or
        ``static optimization``, with the folder name."""
        s = self.summary
        if self.is_static:
            what = "static optimization"
        elif "formulation" in s:
            tr, n = s.get("transcription", "?"), s.get("intervals", "?")
            what = f"formulation {s['formulation']}, {tr} {n}"
        else:
            what = "solution"
        return f"{what} ({self.folder.name})"

    def source(self) -> dict:
        """The summary's ``source`` (model, motion, loads, id, cutoff_hz,
        curves); raises :class:`DataFileError` when it has none."""
        src = self.summary.get("source")
        if not isinstance(src, dict) or not src.get("model") or not src.get("motion"):
            raise DataFileError(
                str(self.folder / "summary.json"),
                "has no 'source' with the model and motion files; re-run the solve with "
                "this version of mrsolve",
            )
        return src

    def table(self, name: str) -> Table | None:
        return self.tables.get(name)


def read_result(folder: str | Path) -> Result:
    """Read a solve's output folder.

    Raises:
        DataFileError: The folder, its ``summary.json`` or its
            ``activations.sto`` is missing or unreadable.
    """
    out = Path(folder)
    if not out.is_dir():
        raise DataFileError(str(out), "no such folder (give a solve's output folder)")
    path = out / "summary.json"
    if not path.is_file():
        raise DataFileError(str(path), "not found: is this a solve's output folder?")
    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise DataFileError(str(path), f"cannot read it as JSON ({e})") from None
    if not isinstance(summary, dict):
        raise DataFileError(str(path), "is not a JSON object")
    if not (out / "activations.sto").is_file():
        raise DataFileError(
            str(out / "activations.sto"), "not found: is this a solve's output folder?"
        )
    tables = {}
    for name in _TABLES:
        p = out / f"{name}.sto"
        if p.is_file():
            tables[name] = read_table(p)
    return Result(out, summary, tables)
