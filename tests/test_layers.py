"""The package layers: models < kinematics < muscles < ocp < viz. A module
imports only from its own layer and the ones below; viz's drawing modules
(all but its commands and the program assembling every layer's commands)
take result objects and import nothing of ocp. Read from the sources'
import statements (imports inside ``if TYPE_CHECKING:`` do not run and are
left out)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("models", "kinematics", "muscles", "ocp", "viz")
#: viz modules that read result folders (through ocp.output) or assemble
#: every layer's commands.
VIZ_APPLICATION = {"commands.py", "cli.py"}


def _imports(path: Path, package: str) -> set[str]:
    """Layers (package names) that `path` imports at run time."""
    tree = ast.parse(path.read_text())
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip |= {id(n) for n in ast.walk(node)}
    found = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.ImportFrom):
            if node.level:
                found.add(package)
            elif node.module and node.module.startswith("mrsolve."):
                found.add(node.module.split(".")[1])
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("mrsolve."):
                    found.add(alias.name.split(".")[1])
    return found


MODULES = [(layer, p) for layer in LAYERS for p in sorted((ROOT / layer).rglob("*.py"))]


@pytest.mark.parametrize(("layer", "path"), MODULES, ids=lambda v: str(v)[len(str(ROOT)) + 1 :])
def test_imports_only_lower_layers(layer: str, path: Path) -> None:
    imported = _imports(path, layer)
    assert imported <= set(LAYERS), imported
    above = [other for other in imported if LAYERS.index(other) > LAYERS.index(layer)]
    assert not above, f"{path.relative_to(ROOT)} imports higher layers {above}"
    if layer == "viz" and path.name not in VIZ_APPLICATION:
        assert "ocp" not in imported, f"{path.relative_to(ROOT)} imports ocp"


def test_every_layer_registers_its_commands() -> None:
    from mrsolve.viz.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    owners = {
        name: parser.get_default("run").__module__.split(".")[1]
        for name, parser in sub.choices.items()
    }
    expected = {
        "convert": "models",
        "geometry": "kinematics",
        "id": "kinematics",
        "fk": "kinematics",
        "static": "ocp",
        "verify": "ocp",
        "view": "viz",
        "plot": "viz",
    }
    for name, layer in expected.items():
        assert owners[name] == layer, (name, owners[name])
    # solve and run are ocp's, wrapped by viz's --view option.
    for name in ("solve", "run"):
        assert "--view" in sub.choices[name].format_help()
