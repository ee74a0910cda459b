"""Speed of building the Meshcat scene and the self-contained HTML page of a
solve: gait2392 (92 muscles, all drawn; 20 bone meshes; two ground
reaction forces) or rajagopal2016 (``--example rajagopal2016``: 80 muscles,
42 of them over wrap cylinders, drawn along their arcs; 40 wrap surfaces;
80 meshes).

A script, not a test. Given a solve's output folder (default: it solves
``mrsolve run --example NAME --intervals 30`` into a temporary folder
first, a few seconds, not timed), it times, at the solve's own times and at
``--frames`` (default 121) evenly spaced frames over the same window:

(a) inputs: reading the model and motion, the cached conversion, the poses
    (coordinate splines, forward kinematics), the muscle path points and
    the ground reaction forces (:func:`mrsolve.viz.scene_inputs.scene_inputs`);
(b) the scene's commands (:func:`mrsolve.viz.scene.build_scene`);
(c) the HTML page (:func:`mrsolve.viz.html.static_html`: msgpack, base64,
    the viewer inlined) and writing it;

each the best (minimum) wall-clock time of ``--repeats`` runs [s] (a warm
run first, so the cached conversion exists and files are in the page
cache), and prints the page size [MB].

Usage::

    python benchmarks/viz_speed.py [DIR] [--example gait2392] [--frames 121] [--repeats 3]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mrsolve.ocp.output import read_result
from mrsolve.viz.html import network_references, static_html, write_html
from mrsolve.viz.scene import build_scene
from mrsolve.viz.scene_inputs import scene_inputs


def _best(f, repeats: int):
    best, out = float("inf"), None
    for _ in range(repeats):
        t = time.perf_counter()
        out = f()
        best = min(best, time.perf_counter() - t)
    return best, out


def _measure(folder: Path, frames: int | None, repeats: int, out: Path) -> None:
    result = read_result(folder)
    build_scene(scene_inputs(result, frames))  # warm
    t_in, inputs = _best(lambda: scene_inputs(result, frames), repeats)
    t_scene, scene = _best(lambda: build_scene(inputs), repeats)
    t_html, page = _best(lambda: static_html(scene), repeats)
    t_write, path = _best(lambda: write_html(scene, out), repeats)
    st = scene.stats
    what = "the solve's times" if frames is None else f"{frames} frames"
    print(f"{what}: {st['frames']} frames, {st['muscles']} muscles drawn", end=" ")
    print(f"({st['solved_muscles']} solved), {st['segments']} tube segments,", end=" ")
    print(f"{st['meshes']} meshes, {st['wrap_surfaces']} wrap surfaces,", end=" ")
    print(f"{st['force_arrows']} force arrows")
    parts = ", ".join(f"{k} {v:.3f} s" for k, v in inputs.seconds.items())
    print(f"  (a) inputs       {t_in:7.3f} s   ({parts})")
    print(f"  (b) scene        {t_scene:7.3f} s   ({len(scene.commands)} commands)")
    print(f"  (c) HTML page    {t_html:7.3f} s   write {t_write:.3f} s")
    print(f"  total            {t_in + t_scene + t_html:7.3f} s")
    size = path.stat().st_size
    print(f"  page {size / 1e6:.2f} MB, network URLs in it: {network_references(page) or 'none'}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", nargs="?", help="a solve's output folder")
    ap.add_argument(
        "--example", default="gait2392", help="the example to solve when no folder is given"
    )
    ap.add_argument("--frames", type=int, default=121, help="resampled frame count")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(a.folder) if a.folder else Path(tmp) / "solve"
        if not a.folder:
            print(f"solving {a.example} (30 intervals) first ...", flush=True)
            subprocess.run(
                [sys.executable, "-m", "mrsolve.viz.cli", "run", "--example", a.example]
                + ["--quiet", "--intervals", "30", "--out", str(folder)],
                check=True,
                stdout=subprocess.DEVNULL,
            )
        out = Path(tmp) / "scene.html"
        _measure(folder, None, a.repeats, out)
        _measure(folder, a.frames, a.repeats, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
