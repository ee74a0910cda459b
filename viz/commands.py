"""The viz layer's commands: ``mrsolve view`` and ``plot``, and the
``--view`` option of ``solve`` and ``run``.

Result folders are read through :mod:`mrsolve.ocp.output`, their owner (viz
sits above ocp); the drawing modules receive the results.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path

from mrsolve.models.commandline import (
    UsageError,
    add_flags,
    output_file,
    output_folder,
    report_written,
)
from mrsolve.models.exceptions import DataFileError

__all__ = ["register", "add_view_option"]


def show_folder(folder: Path, wait: bool, open_browser: bool = False, **options) -> int:
    """Build the scene of a solve's output folder, send it to a new local
    Meshcat server, print its URL and (with `wait`) serve until Ctrl-C."""
    from mrsolve.ocp.output import read_result

    from .live import show, stop
    from .scene import build_scene
    from .scene_inputs import scene_inputs

    started = time.perf_counter()
    result = read_result(folder)
    _say_if_failed(result)
    frames = options.pop("frames", None)
    scene = build_scene(scene_inputs(result, frames), legend=True, **options)
    vis = show(scene, open_browser=open_browser)
    st = scene.stats
    print(
        f"scene of {folder}: {st['frames']} frames, {st['muscles']} muscles "
        f"({st['solved_muscles']} solved), built in {time.perf_counter() - started:.2f} s"
    )
    if not wait:
        print(f"built (--no-wait: the viewer at {vis.url()} closes now; --html FILE keeps a page)")
    else:
        print(f"open {vis.url()}")
        print("serving until Ctrl-C")
        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            print("stopped")
    stop(vis)
    return 0


def _say_if_failed(result) -> None:
    if not result.converged:
        print(f"note: {result.folder} holds a solve that did not converge ({result.status})")


def _view(a: argparse.Namespace) -> int:
    options = {"frames": a.frames, "thickness": not a.no_thickness}
    if a.html is None:
        return show_folder(Path(a.folder), not a.no_wait, a.open, **options)
    from mrsolve.ocp.output import read_result

    from .html import write_html
    from .scene import build_scene
    from .scene_inputs import scene_inputs

    started = time.perf_counter()
    page = output_file(_given("--html", a.html, "a file name ending in .html"), ".html")
    result = read_result(a.folder)
    _say_if_failed(result)
    scene = build_scene(scene_inputs(result, a.frames), thickness=not a.no_thickness)
    try:
        path = write_html(scene, page)
    except OSError as e:
        raise DataFileError(str(page), f"cannot write the page ({e.strerror or e})") from e
    st = scene.stats
    print(
        f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB: {st['frames']} frames, "
        f"{st['muscles']} muscles, {st['meshes']} meshes) in {time.perf_counter() - started:.2f} s"
    )
    return 0


def _plot(a: argparse.Namespace) -> int:
    from mrsolve.ocp.output import read_result, static_result

    from .plots import check_formats, plot_results, require_matplotlib

    started = time.perf_counter()
    require_matplotlib()
    formats = check_formats(a.format.split(","), "--format")
    folders = [*a.folders, *a.compare]
    given = None if a.out is None else _given("--out", a.out, "a folder for the figures")
    out = output_folder(given, Path(folders[0]) / "plots")
    results = [read_result(f) for f in folders]
    for r in results:
        _say_if_failed(r)
    static = None
    if a.static:
        static = read_result(a.static)
        if not static.is_static:
            from mrsolve.models.exceptions import DataFileError

            raise DataFileError(
                str(a.static),
                "--static: holds a dynamic solve, not a static optimization (mrsolve static "
                "writes one); give it as a folder to plot instead",
            )
    elif not a.no_static:
        dynamic = [r for r in results if not r.is_static]
        if dynamic:
            static = static_result(dynamic[0])
    report_written(plot_results(results, out, static=static, formats=formats), started)
    return 0


def _given(option: str, path: str, expected: str) -> str:
    """`path` as given to `option`, refused when empty (it would name the
    current folder)."""
    if not path.strip():
        raise UsageError(f"{option}: empty path; give {expected}")
    return path


def add_view_option(p: argparse.ArgumentParser) -> None:
    """Add ``--view`` (show the result when solved) to a solve command."""
    p.add_argument(
        "--view", action="store_true", help="show the result in a Meshcat viewer when solved"
    )
    p.add_argument("--no-wait", action="store_true", help="with --view: do not serve until Ctrl-C")
    solve: Callable[[argparse.Namespace], int] = p.get_default("run")

    def solve_then_view(a: argparse.Namespace) -> int:
        code = solve(a)
        if a.view and getattr(a, "result_folder", None) is not None:
            show_folder(a.result_folder, wait=not a.no_wait)
        return code

    p.set_defaults(run=solve_then_view)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "view",
        help="show a solve's result: skeleton, muscles colored by activation, forces",
        description="Show a solve's output folder (model and motion from its summary.json) "
        "in a Meshcat viewer, or write it as one self-contained HTML file.",
    )
    p.add_argument("folder", help="a solve's output folder")
    p.add_argument("--html", metavar="FILE.html", help="write a self-contained HTML page instead")
    p.add_argument(
        "--no-wait", action="store_true", help="build the scene and exit (no serving; see --html)"
    )
    p.add_argument("--open", action="store_true", help="open the viewer in a web browser")
    p.add_argument(
        "--frames", type=int, help="resample the window at N frames (default: the solve's times)"
    )
    p.add_argument(
        "--no-thickness", action="store_true", help="one tube radius (not by tendon force)"
    )
    add_flags(p, unsupported=False)
    p.set_defaults(run=_view)

    p = sub.add_parser(
        "plot",
        help="figures of solutions: excitations, static vs dynamic activations, forces, reserves",
    )
    p.add_argument("folders", nargs="+", help="solve output folders (overlaid)")
    p.add_argument(
        "--compare", action="append", default=[], metavar="DIR", help="another solution to overlay"
    )
    p.add_argument("--out", help="folder for the figures (default: FIRST_DIR/plots)")
    p.add_argument(
        "--static", metavar="DIR", help="static optimization output folder (default: computed)"
    )
    p.add_argument("--no-static", action="store_true", help="no static optimization curves")
    p.add_argument("--format", default="png,pdf", help="comma-separated file types (png,pdf)")
    add_flags(p, unsupported=False)
    p.set_defaults(run=_plot)
