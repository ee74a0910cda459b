"""A small solve shared by the viewer and plot tests: the paper's simple
model over its gait cycle, 30 mesh intervals (about 1 s), solved once per
test session."""

from __future__ import annotations

from pathlib import Path

from mrsolve.viz.cli import main

_CACHE: dict[str, Path] = {}


def small_solve(tmp_path_factory, formulation: int = 3) -> Path:
    """Output folder of ``mrsolve run --example gait10dof18musc --intervals 30``."""
    key = f"f{formulation}"
    if key not in _CACHE:
        out = tmp_path_factory.mktemp(f"viz_solve_{key}")
        args = ["run", "--example", "gait10dof18musc", "--quiet", "--intervals", "30"]
        args += ["--formulation", str(formulation), "--out", str(out)]
        assert main(args) == 0
        _CACHE[key] = out
    return _CACHE[key]


def scene_of(folder, *, frames: int | None = None, **options):
    """The scene of a solve's output folder, as ``mrsolve view`` builds it."""
    from mrsolve.ocp.output import read_result
    from mrsolve.viz.scene import build_scene
    from mrsolve.viz.scene_inputs import scene_inputs

    return build_scene(scene_inputs(read_result(folder), frames), **options)
