"""What the checks found: one :class:`Check` per check and solution, and
the :class:`Report` of a whole verification (written as ``verification.json``
and ``verification.md`` by :func:`mrsolve.ocp.output.add_files`)."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Check", "Report", "Progress", "quiet", "rms"]

Progress = Callable[[str], None]


def quiet(_: str) -> None:
    """A progress callback that shows nothing."""


def rms(a: np.ndarray, b: np.ndarray) -> float:
    """Root mean square of a - b."""
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


@dataclass
class Check:
    """The outcome of one check on one solution.

    Attributes:
        name: ``costate``, ``limit`` or ``mesh``.
        title: Heading.
        formulation: Formulation number of the checked solution.
        passed: Whether the criterion holds.
        criterion: The criterion and its thresholds, in words.
        columns, rows: A table of the figures.
        figures: The figures by name (JSON-ready).
        notes: Remarks (what was compared, solver outcomes).
        seconds: Wall time [s].
        error: Why the check could not be carried out (its problem cannot
            be posed, e.g. the limit parameters make it infeasible), or
            None when it was. A check not carried out has not passed: the
            property it checks was not shown.
    """

    name: str
    title: str
    formulation: int
    passed: bool
    criterion: str
    columns: list[str]
    rows: list[list]
    figures: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    seconds: float = 0.0
    error: str | None = None

    @classmethod
    def not_carried_out(
        cls, name: str, title: str, formulation: int, error: str, seconds: float = 0.0
    ) -> Check:
        """A check whose problem could not be posed or solved at all
        (`error`, one line): failed, with the reason."""
        return cls(
            name=name,
            title=title,
            formulation=formulation,
            passed=False,
            criterion="the check is carried out",
            columns=["could not be carried out"],
            rows=[[error]],
            seconds=seconds,
            error=error,
        )

    @property
    def outcome(self) -> str:
        """``pass``, ``FAIL``, or ``FAIL (not carried out)``."""
        if self.passed:
            return "pass"
        return "FAIL" if self.error is None else "FAIL (not carried out)"

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "title": self.title,
            "formulation": self.formulation,
            "passed": self.passed,
            "criterion": self.criterion,
            "columns": self.columns,
            "rows": self.rows,
            "figures": self.figures,
            "notes": self.notes,
            "seconds": round(self.seconds, 3),
            "error": self.error,
        }

    def to_markdown(self) -> str:
        def cell(v) -> str:
            if v is None:
                return "-"
            if isinstance(v, bool):
                return "yes" if v else "**NO**"
            if isinstance(v, float):
                return f"{v:.4g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.3e}"
            return str(v)

        lines = [
            f"## {self.title} (formulation {self.formulation}): {self.outcome.upper()}",
            "",
            f"Criterion: {self.criterion}",
            "",
            "| " + " | ".join(self.columns) + " |",
            "|" + "---|" * len(self.columns),
        ]
        lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in self.rows]
        if self.notes:
            lines += [""] + [f"- {n}" for n in self.notes]
        lines += ["", f"({self.seconds:.1f} s)", ""]
        return "\n".join(lines)


@dataclass
class Report:
    """All checks run on a problem.

    Attributes:
        checks: The checks, in the order run.
        setup: What was checked (problem, solver settings, solutions).
        seconds: Total wall time [s].
    """

    checks: list[Check]
    setup: dict
    seconds: float = 0.0

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    def to_json(self) -> dict:
        return {
            "passed": self.passed,
            "seconds": round(self.seconds, 2),
            "setup": self.setup,
            "checks": [c.to_json() for c in self.checks],
        }

    def to_markdown(self) -> str:
        s = self.setup
        lines = [
            "# Verification",
            "",
            f"**{'PASS' if self.passed else 'FAIL'}**: "
            f"{sum(c.passed for c in self.checks)} of {len(self.checks)} checks passed "
            f"in {self.seconds:.1f} s.",
            "",
            f"Problem: {len(s.get('muscles', []))} muscles, coordinates "
            f"{', '.join(s.get('coordinates', []))}; reported window {s.get('t0')} s to "
            f"{s.get('t1')} s (solved {s.get('solved_t0'):.4f} s to {s.get('solved_t1'):.4f} s); "
            f"activation bounds {s.get('activation_bounds')}; {s.get('transcription')} "
            f"{s.get('intervals')} intervals, guess {s.get('guess')}.",
            "",
            "| formulation | IPOPT | iterations | objective |",
            "|---|---|---|---|",
        ]
        for f in s.get("solutions", []):
            lines.append(
                f"| {f['formulation']} | {f['status']} | {f['iterations']} | {f['objective']:.6g} |"
            )
        lines.append("")
        lines += [c.to_markdown() for c in self.checks]
        return "\n".join(lines)

    def files(self) -> dict[str, str]:
        """``verification.json`` and ``verification.md``, by name."""
        return {
            "verification.json": json.dumps(self.to_json(), indent=1) + "\n",
            "verification.md": self.to_markdown(),
        }
