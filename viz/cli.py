"""The ``mrsolve`` program: the commands of every layer in one parser.

Each layer registers its own commands (``<layer>/commands.py``); this module,
at the top of the layers because it imports them all, puts them together,
lets viz add ``--view`` to the solve commands, and turns every
:class:`~mrsolve.models.exceptions.MrsolveError` into one line and exit code
2 (``--debug`` shows the traceback instead). Usage errors are one line too,
``mrsolve <command>: error: ...``, exit code 2 (``--help`` shows the usage).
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


class _Parser(argparse.ArgumentParser):
    """A parser whose usage errors are one line, ``<prog>: error: ...``, and
    exit code 2: the usage block argparse prints before them hides the
    message (``--help`` still shows it). The command parsers are of this
    class too (``add_subparsers`` makes them of the parser's class)."""

    def error(self, message: str):
        one_line = " ".join(line.strip() for line in message.splitlines())
        self.exit(2, f"{self.prog}: error: {one_line}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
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
    a, extra = parser.parse_known_args(argv)
    # argparse reports arguments that no parser took from the top level;
    # they follow the command's name, so its parser reports them.
    command = _command_parser(parser, a.command)
    if extra:
        command.error(f"unrecognized arguments: {' '.join(extra)}")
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
            command.error(str(e))
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return 130


def _command_parser(parser: argparse.ArgumentParser, name: str) -> argparse.ArgumentParser:
    """The parser of the command `name`."""
    (sub,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[name]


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
