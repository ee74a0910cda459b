"""The HTML export, rendered by a real browser.

A small solve (the simple model, 30 intervals) is exported with ``mrsolve
view DIR --html``; headless Chromium (Debian package ``chromium``; software
WebGL) screenshots it at two animation times given in the URL fragment
(``#t=...``): at the frame where a muscle is most active (gastroc_r, about
0.9) and at a frame where no muscle exceeds 0.4. The screenshots must show

- the skeleton: pixels that differ from the background in the region in
  front of the camera, spanning most of the image height (the camera frames
  the subject);
- the colormap's high end (viridis above about 0.8, yellow-green to yellow,
  :func:`mrsolve.viz.colormap.is_high_end`) at the active frame only.

Controls: a blank page and the viewer with no scene (background only) give
neither, so a page that fails to draw fails the test.

The wrap surfaces (rajagopal2016, made-up activations): its page differs
from the same scene without them, bluer where they are; with ``wraps=off``
in the fragment (which clicks the overlay's checkbox) it is that page. Chromium's network
log must show no request from the page (a probe page that fetches a URL
shows that such requests are seen).

Chromium missing: a skip on a developer's machine, a failure in CI (``CI``
set), since ``.ci/run`` installs it.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from mrsolve.kinematics.storage import read_table
from mrsolve.viz.cli import main
from mrsolve.viz.colormap import is_high_end
from mrsolve.viz.html import network_references, static_html
from mrsolve.viz.scene import WRAP_NODE, Scene
from shared_data import needs_data
from viz_data import fake_result, scene_of, small_solve

pytestmark = needs_data

WIDTH, HEIGHT = 1200, 900
# Where the subject is: right of the legend overlay (bottom left, < 400 px).
REGION = (slice(40, HEIGHT - 20), slice(420, WIDTH - 220))


def _chromium() -> str:
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        msg = "chromium not found; install it with: apt-get install -y chromium (.ci/run does)"
        if os.environ.get("CI"):
            pytest.fail(msg)
        pytest.skip(msg)
    return path


def screenshot(page: Path, out: Path, fragment: str = "", netlog: Path | None = None):
    """RGB array of `page` rendered by headless Chromium at WIDTH x HEIGHT."""
    from PIL import Image

    profile = out.with_suffix(".profile")
    args = [
        _chromium(),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--enable-unsafe-swiftshader",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={profile}",
        f"--screenshot={out}",
        f"--window-size={WIDTH},{HEIGHT}",
        "--virtual-time-budget=4000",
    ]
    if netlog is not None:
        args.append(f"--log-net-log={netlog}")
    url = page.resolve().as_uri() + (f"#{fragment}" if fragment else "")
    proc = subprocess.run([*args, url], capture_output=True, text=True, timeout=120)
    shutil.rmtree(profile, ignore_errors=True)
    assert out.is_file(), f"chromium wrote no screenshot (exit {proc.returncode}): {proc.stderr}"
    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape == (HEIGHT, WIDTH, 3)
    return img


def foreground(img: np.ndarray) -> np.ndarray:
    """Pixels that differ from the background. The viewer's background is a
    vertical gradient, so each row's background is the row's median."""
    median = np.median(img, axis=1, keepdims=True)
    return np.abs(img.astype(int) - median).max(axis=-1) > 40


def page_requests(netlog: Path) -> list[str]:
    """URLs the page asked for, from Chromium's network log (the browser's
    own service requests have no origin; a file:// page's are ``null``)."""
    log = json.loads(netlog.read_text())
    start = log["constants"]["logEventTypes"]["URL_REQUEST_START_JOB"]
    return [
        e["params"]["url"]
        for e in log["events"]
        if e["type"] == start
        and "url" in e.get("params", {})
        and e["params"].get("initiator") != "not an origin"
    ]


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    folder = small_solve(tmp_path_factory)
    page = tmp_path_factory.mktemp("viz_html") / "scene.html"
    assert main(["view", str(folder), "--html", str(page)]) == 0
    act = read_table(folder / "activations.sto")
    peak = act.data.max(axis=1)
    hi = int(np.argmax(peak))
    lo = int(np.argmin(np.where(np.abs(act.times - act.times[hi]) > 0.3, peak, np.inf)))
    return {
        "folder": folder,
        "page": page,
        "t_high": float(act.times[hi] - act.times[0]),
        "peak_high": float(peak[hi]),
        "t_low": float(act.times[lo] - act.times[0]),
        "peak_low": float(peak[lo]),
    }


@pytest.fixture(scope="module")
def shots(exported, tmp_path_factory):
    d = tmp_path_factory.mktemp("viz_shots")
    netlog = d / "net.json"
    high = screenshot(exported["page"], d / "high.png", f"t={exported['t_high']:.4f}", netlog)
    low = screenshot(exported["page"], d / "low.png", f"t={exported['t_low']:.4f}")
    return {"high": high, "low": low, "netlog": netlog, "dir": d}


def test_page_is_self_contained(exported):
    page = exported["page"].read_text()
    assert network_references(page) == []
    assert "<script src" not in page and "<link" not in page
    assert 1e6 < len(page) < 20e6


def test_frames_chosen(exported):
    assert exported["peak_high"] > 0.85  # gastroc_r in late stance
    assert exported["peak_low"] < 0.4


def test_skeleton_drawn_and_framed(shots):
    fg = foreground(shots["high"])
    region = fg[REGION]
    assert region.mean() > 0.02, f"only {region.mean():.2%} of the region differs from background"
    rows = np.flatnonzero(region.sum(axis=1) > 3)
    cols = np.flatnonzero(region.sum(axis=0) > 3)
    # The subject spans most of the height and sits in the middle.
    assert rows[-1] - rows[0] > 0.5 * HEIGHT
    center = REGION[1].start + 0.5 * (cols[0] + cols[-1])
    assert 0.3 * WIDTH < center < 0.7 * WIDTH


def test_high_activation_shows_the_colormap_high_end(shots):
    high = is_high_end(shots["high"][REGION]).sum()
    low = is_high_end(shots["low"][REGION]).sum()
    assert high > 40, f"{high} high-end pixels at the most active frame"
    assert low < 5, f"{low} high-end pixels where no muscle exceeds 0.4"


def test_blank_pages_fail_the_checks(exported, tmp_path):
    """Controls: a blank page, and the viewer with its background but no scene."""
    blank = tmp_path / "blank.html"
    blank.write_text("<!DOCTYPE html><html><body style='background:#2b2e35'></body></html>")
    scene_cmds = [c for c in _scene_commands(exported) if c["type"] == "set_property"]
    empty = tmp_path / "empty.html"
    empty.write_text(static_html(_empty_scene(scene_cmds), overlay=False))
    for page in (blank, empty):
        img = screenshot(page, tmp_path / f"{page.stem}.png")
        assert foreground(img)[REGION].mean() < 0.001
        assert is_high_end(img[REGION]).sum() == 0


def test_page_makes_no_requests(shots, tmp_path):
    assert page_requests(shots["netlog"]) == []
    # The log does show a page's requests.
    probe = tmp_path / "probe.html"
    probe.write_text(
        "<!DOCTYPE html><html><body><script>"
        'fetch("http://127.0.0.1:9/probe").catch(function () {});'
        "</script></body></html>"
    )
    netlog = tmp_path / "probe.json"
    screenshot(probe, tmp_path / "probe.png", netlog=netlog)
    assert page_requests(netlog) == ["http://127.0.0.1:9/probe"]


def _scene_commands(exported) -> list[dict]:
    return scene_of(exported["folder"]).commands


def _empty_scene(commands: list[dict]) -> Scene:
    return Scene(commands, np.array([0.0, 1.0]), (0.0, 1.0), "empty", {})


# ---- wrap surfaces ------------------------------------------------------------------

# Pixels of two renderings that differ by more than this [0-255] differ
# (anti-aliasing and dithering stay below it).
PIXEL_DIFF = 12
# At most this fraction of the region may differ between two renderings of
# the same scene (WebGL rasterization is not bit-exact across page loads).
SAME_FRACTION = 0.0005


def _without_wraps(scene: Scene) -> Scene:
    """The scene with no wrap surfaces (their objects and clips left out)."""
    commands = []
    for c in scene.commands:
        if c.get("path", "").startswith(WRAP_NODE):
            continue
        if c["type"] == "set_animation":
            clips = [a for a in c["animations"] if not a["path"].startswith(WRAP_NODE)]
            c = {**c, "animations": clips}
        commands.append(c)
    return Scene(commands, scene.times, scene.window, scene.title, scene.stats)


@pytest.fixture(scope="module")
def wrap_shots(tmp_path_factory):
    d = tmp_path_factory.mktemp("viz_wraps")
    folder = fake_result(d / "r", "rajagopal2016", ("gasmed_r", "vasint_r", "soleus_r"))
    page = d / "scene.html"
    assert main(["view", str(folder), "--html", str(page)]) == 0
    bare = d / "bare.html"
    bare.write_text(static_html(_without_wraps(scene_of(folder))))
    at = "t=0.3"
    return {
        "shown": screenshot(page, d / "shown.png", at),
        "hidden": screenshot(page, d / "hidden.png", f"{at}&wraps=off"),
        "none": screenshot(bare, d / "none.png", at),
    }


def _differ(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(a.astype(int) - b.astype(int)).max(axis=-1)[REGION] > PIXEL_DIFF


def test_wrap_surfaces_drawn(wrap_shots):
    shown, none = wrap_shots["shown"], wrap_shots["none"]
    differ = _differ(shown, none)
    assert differ.mean() > 0.005, f"the surfaces change {differ.mean():.3%} of the region"
    # Translucent steel blue over bones, muscles and background: bluer.
    blue = lambda img: img[REGION][differ][:, 2].astype(int) - img[REGION][differ][:, 0]  # noqa: E731
    assert (blue(shown) - blue(none)).mean() > 10


def test_wrap_surfaces_hidden_by_the_checkbox(wrap_shots):
    differ = _differ(wrap_shots["hidden"], wrap_shots["none"])
    assert differ.mean() <= SAME_FRACTION, f"{differ.sum()} pixels differ"
