"""Results shared by the viewer and plot tests: a small solve (the paper's
simple model over its gait cycle, 30 mesh intervals, about 1 s, solved once
per test session) and output folders with made-up activations, as a solve
would write them, for models too large to solve in a test."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from mrsolve.kinematics.storage import Table, write_sto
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


def fake_result(folder: Path, name: str, muscles: tuple[str, ...]) -> Path:
    """An output folder as a solve of example `name` would write it (30 rows
    over its window), activations and tendon forces of `muscles` made up."""
    from mrsolve.ocp.examples import example
    from mrsolve.ocp.output import SCHEMA, VERSION

    ex = example(name)
    folder.mkdir()
    t = np.linspace(ex.t0, ex.t1, 30)
    act = 0.5 + 0.5 * np.sin(np.outer(t, np.arange(1, len(muscles) + 1)))
    write_sto(folder / "activations.sto", Table(t, muscles, act, name="activations"))
    write_sto(folder / "tendon_forces.sto", Table(t, muscles, 300 * act, name="tendon_forces"))
    summary = {
        "schema": SCHEMA,
        "version": VERSION,
        "kind": "solve",
        "t0": ex.t0,
        "t1": ex.t1,
        "muscles": list(muscles),
        "coordinates": list(ex.coordinates),
        "problem": ex.spec().to_dict(),
    }
    (folder / "summary.json").write_text(json.dumps(summary))
    return folder
