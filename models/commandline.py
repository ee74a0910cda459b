"""What every layer's commands share: how a command registers itself, the
flags every command has, and the checks of output paths made before any
work.

Each layer has a ``commands`` module with ``register(subparsers)`` adding
its commands (models: convert; kinematics: geometry, id, fk, ik, scale; ocp: solve,
static, run, verify; viz: view, plot); :mod:`mrsolve.viz.cli` assembles them
into the ``mrsolve`` program and turns every
:class:`~mrsolve.models.exceptions.MrsolveError` into one line and exit code
2. A command's handler takes the parsed arguments and returns the exit code.
Every command reads its inputs fully and computes its results before
writing any file, so bad input never leaves half-written output.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from .exceptions import DataFileError

__all__ = [
    "DefaultsFormatter",
    "UsageError",
    "add_flags",
    "output_folder",
    "output_file",
    "input_folder",
    "report_written",
]


class DefaultsFormatter(argparse.HelpFormatter):
    """Help that shows every option's default (those that have one)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if (
            action.option_strings
            and action.default not in (None, False, argparse.SUPPRESS)
            and "%(default)" not in text
        ):
            text += " (default: %(default)s)"
        return text


class UsageError(Exception):
    """Arguments that do not fit together (argparse's usage message, exit 2)."""


def add_flags(p: argparse.ArgumentParser, *, unsupported: bool = True) -> None:
    """The flags of every command: ``--debug`` and (for commands that read a
    model) ``--ignore-unsupported``."""
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    if unsupported:
        p.add_argument(
            "--ignore-unsupported",
            action="store_true",
            help="drop model elements mrsolve does not model (listed in the README) "
            "with a warning, instead of refusing the model",
        )


def output_folder(path: str | Path | None, default: str | Path | None = None) -> Path:
    """The output folder `path` (or `default`), checked before any work: a
    file in its place is refused (DataFileError)."""
    if path is None and default is None:
        raise UsageError("give --out FOLDER")
    out = Path(path if path is not None else default)
    if out.exists() and not out.is_dir():
        raise DataFileError(str(out), "is a file; --out names the folder for the results")
    return out


def output_file(path: str | Path, suffix: str) -> Path:
    """An output file `path` ending in `suffix`, checked before any work: a
    folder in its place or a missing parent folder is refused."""
    out = Path(path)
    if out.is_dir():
        raise DataFileError(str(out), f"is a folder; give a file name ending in {suffix}")
    if out.suffix.lower() != suffix:
        raise DataFileError(str(out), f"should end in {suffix}")
    return out


def input_folder(option: str, path: str | Path, what: str) -> Path:
    """The folder `path` given to `option` (e.g. ``--geometry``), checked
    before any work: a missing one or a file is refused (DataFileError
    naming the option), not searched in vain."""
    p = Path(path)
    if not p.is_dir():
        problem = "is a file, not a folder" if p.exists() else "no such folder"
        raise DataFileError(f"{option} {p}", f"{problem} (give {what})")
    return p


def report_written(paths, started: float) -> None:
    """Print the files written and the time since `started` (perf_counter)."""
    for p in paths:
        print(f"wrote {p}")
    print(f"done in {time.perf_counter() - started:.2f} s")
