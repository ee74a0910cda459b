"""The ``mrsolve`` program: the commands of every layer in one parser.

Each layer registers its own commands (``<layer>/commands.py``); this module,
at the top of the layers because it imports them all, puts them together,
lets viz add ``--view`` to the solve commands, and turns every
:class:`~mrsolve.models.exceptions.MrsolveError` into one line and exit code
2 (``--debug`` shows the traceback instead).
"""

from __future__ import annotations

import argparse
import sys
import warnings

from mrsolve.kinematics import commands as kinematics_commands
from mrsolve.models import commands as models_commands
from mrsolve.models.commandline import UsageError
from mrsolve.models.exceptions import MrsolveError
from mrsolve.ocp import commands as ocp_commands

from . import commands as viz_commands

__all__ = ["main", "build_parser"]

LAYERS = (models_commands, kinematics_commands, ocp_commands, viz_commands)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mrsolve",
        description="Muscle redundancy solver for OpenSim models, without OpenSim.",
    )
    parser.add_argument("--version", action=_Version, help="show the version and exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for layer in LAYERS:
        layer.register(sub)
    for name in ("solve", "run"):
        viz_commands.add_view_option(sub.choices[name])
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    a = parser.parse_args(argv)
    # Warnings go to stderr as one "warning: ..." line each, also when main()
    # runs inside a program (or test runner) that records warnings; the
    # caller's warning settings are restored afterwards.
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        warnings.showwarning = _show_warning
        try:
            return a.run(a)
        except MrsolveError as e:
            if a.debug:
                raise
            print(f"mrsolve {a.command}: error: {e}", file=sys.stderr)
            return 2
        except UsageError as e:
            parser.error(str(e))
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return 130


class _Version(argparse.Action):
    """``--version``: the installed version, read only when asked for
    (reading the package metadata would slow every start)."""

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        parser.exit(message=f"mrsolve {_version()}\n")


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("mrsolve")
    except PackageNotFoundError:
        return "(not installed)"


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"warning: {message}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
