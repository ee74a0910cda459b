"""A trial's line of the batch summary (:class:`TrialRow`, the columns of
``summary.csv``) and its one-line error text."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from mrsolve.models.exceptions import MrsolveError

#: Columns of ``summary.csv`` (and keys of ``summary.json``'s rows).
COLUMNS = (
    "trial",
    "status",
    "objective",
    "iterations",
    "max_reserve",
    "build_seconds",
    "solve_seconds",
    "wall_seconds",
    "cpu_seconds",
    "ipopt_status",
    "error",
    "reused",
    "motion_cached",
    "worker",
    "warnings",
)


@dataclass(frozen=True)
class TrialRow:
    """A trial's line of the batch summary.

    Attributes:
        trial: Its name.
        status: ``ok`` (converged) or ``failed``.
        objective: Optimal cost [s] (None without a solve).
        iterations: IPOPT iterations.
        max_reserve: Largest |reserve| [N m].
        build_seconds, solve_seconds: Building the NLP, and IPOPT [s].
        wall_seconds: The whole trial on its worker: motion, problem,
            solve, files [s].
        cpu_seconds: CPU time of its worker process meanwhile [s] (well
            below `wall_seconds`: the worker waited for a core).
        ipopt_status: IPOPT's return status.
        error: Why it failed, in one line ("" when ok).
        reused: Its results are those of an earlier run, found complete.
        motion_cached: Its worker had its model and motion loaded already.
        worker: ``host:pid`` of the process that solved it.
        warnings: The warnings of its solve (e.g. bounds relaxed).
    """

    trial: str
    status: str
    objective: float | None = None
    iterations: int | None = None
    max_reserve: float | None = None
    build_seconds: float | None = None
    solve_seconds: float | None = None
    wall_seconds: float | None = None
    cpu_seconds: float | None = None
    ipopt_status: str = ""
    error: str = ""
    reused: bool = False
    motion_cached: bool | None = None
    worker: str = ""
    warnings: tuple[str, ...] = ()

    def to_json(self) -> dict:
        d = asdict(self)
        d["warnings"] = list(self.warnings)
        return d

    def csv_cells(self) -> list[str]:
        def cell(v) -> str:
            if v is None:
                return ""
            if isinstance(v, bool):
                return "yes" if v else "no"
            if isinstance(v, tuple):
                return str(len(v))
            return repr(v) if isinstance(v, float) else str(v)

        return [cell(getattr(self, c)) for c in COLUMNS]


def _one_line(text: str, limit: int = 600) -> str:
    line = " ".join(str(text).split())
    return line if len(line) <= limit else line[: limit - 3] + "..."


def _error_text(e: BaseException) -> str:
    return _one_line(str(e) if isinstance(e, MrsolveError) else f"{type(e).__name__}: {e}")
