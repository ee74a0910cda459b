"""One self-contained HTML file that plays a scene with no server and no
network.

The page is the one Meshcat's ``static_html()`` writes (its viewer,
``main.min.js`` with three.js bundled, inlined; the scene commands embedded
as base64 msgpack), with two changes: the commands are decoded and run
synchronously in order (Meshcat's page runs each through ``fetch`` of a
``data:`` URL, whose promises settle in no guaranteed order, and an
animation must come after the objects it moves), and an overlay shows the
legend, the time, a play/pause button and, when the scene has wrap
surfaces, a checkbox that shows or hides them (the node
:data:`mrsolve.viz.scene.WRAP_NODE`; Meshcat's own controls, top right,
toggle every node too). Nothing is loaded from anywhere:
:func:`network_references` lists any URL the page would fetch (none).

The URL fragment controls the start: ``#t=0.58`` pauses the animation at
0.58 s of animation time (seconds after the first frame), ``#paused`` starts
it paused at 0, ``wraps=off`` (``#t=0.58&wraps=off``) unticks the wrap
surfaces' checkbox (hides them).
"""

from __future__ import annotations

import base64
import html
import importlib.util
import json
import re
from pathlib import Path

import umsgpack
from mrsolve.models.exceptions import MrsolveError
from mrsolve.models.files import write_atomic

from .colormap import GREY, GRF_COLOR, WRAP_COLOR, WRAP_OPACITY, css_gradient, hex_color
from .scene import NEWTONS_PER_METRE, RADIUS_SOLVED, WRAP_NODE, Scene

__all__ = ["static_html", "write_html", "network_references", "viewer_script"]


def viewer_script() -> str:
    """Meshcat's bundled viewer (three.js included), read from the installed
    package without importing it (its import starts ZeroMQ machinery)."""
    spec = importlib.util.find_spec("meshcat")
    if spec is None or not spec.submodule_search_locations:
        raise MrsolveError("the meshcat package is not installed: pip install meshcat")
    folder = Path(next(iter(spec.submodule_search_locations)))
    return (folder / "viewer" / "dist" / "main.min.js").read_text(encoding="utf-8")


_STYLE = """
body { margin: 0; background: #2b2e35; }
#meshcat-pane { width: 100vw; height: 100vh; overflow: hidden; }
#mrsolve-overlay {
  position: absolute; left: 12px; bottom: 12px; padding: 10px 12px;
  background: rgba(255, 255, 255, 0.88); color: #111; border-radius: 6px;
  font: 13px/1.35 system-ui, -apple-system, "Segoe UI", Helvetica, Arial, sans-serif;
  max-width: 360px; box-shadow: 0 1px 4px rgba(0, 0, 0, 0.4);
}
#mrsolve-overlay .title { font-weight: 600; margin-bottom: 6px; }
#mrsolve-overlay .bar { height: 12px; width: 240px; border: 1px solid #555; }
#mrsolve-overlay .ticks { width: 242px; display: flex; justify-content: space-between;
  font-size: 11px; }
#mrsolve-overlay .swatch { display: inline-block; width: 22px; height: 8px;
  vertical-align: middle; margin-right: 6px; border: 1px solid #555; }
#mrsolve-overlay button { font: inherit; padding: 1px 10px; margin-right: 8px; }
#mrsolve-overlay input { vertical-align: middle; margin: 0 6px 0 0; }
#mrsolve-time { font-variant-numeric: tabular-nums; }
"""

_SCRIPT = """
(function () {
  var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  window.viewer = viewer;
  function bytes(s) {
    var b = atob(s), n = b.length, a = new Uint8Array(n);
    for (var i = 0; i < n; i++) a[i] = b.charCodeAt(i);
    return a;
  }
  var commands = document.getElementById("mrsolve-commands").textContent.trim().split("\\n");
  for (var i = 0; i < commands.length; i++) {
    if (commands[i]) viewer.handle_command_bytearray(bytes(commands[i]));
  }
  var info = JSON.parse(document.getElementById("mrsolve-info").textContent);
  var anim = viewer.animator;
  var button = document.getElementById("mrsolve-play");
  var label = document.getElementById("mrsolve-time");
  function show() {
    if (!label) return;
    var t = info.start + anim.time;
    var pct = 100 * (t - info.t0) / (info.t1 - info.t0);
    label.textContent = "t = " + t.toFixed(3) + " s, " + pct.toFixed(0) + " % of the cycle";
    button.textContent = anim.playing ? "pause" : "play";
  }
  if (button) button.onclick = function () {
    if (anim.playing) { anim.pause(); } else { anim.play(); }
    show();
  };
  var hash = window.location.hash.replace(/^#/, "");
  var wraps = document.getElementById("mrsolve-wraps");
  function showWraps(visible) {
    viewer.handle_command({
      type: "set_property", path: info.wrap_node, property: "visible", value: visible
    });
  }
  if (wraps) wraps.onchange = function () { showWraps(wraps.checked); };
  if (/(?:^|&)wraps=off(?:&|$)/.test(hash)) {
    if (!wraps) showWraps(false);
    else if (wraps.checked) wraps.click();
  }
  var m = /(?:^|&)t=([0-9.eE+-]+)/.exec(hash);
  if (m || /(?:^|&)paused(?:&|$)/.test(hash)) {
    anim.pause();
    var at = m ? parseFloat(m[1]) : 0;
    anim.seek(at);
    anim.display_progress(at);
  }
  show();
  (function tick() { show(); requestAnimationFrame(tick); })();
})();
"""


def _overlay(scene: Scene) -> str:
    s = scene.stats
    ticks = "".join(f"<span>{v}</span>" for v in ("0", "0.25", "0.5", "0.75", "1"))
    return f"""
<div id="mrsolve-overlay">
  <div class="title">{html.escape(scene.title)}</div>
  <div>muscle activation (viridis)</div>
  <div class="bar" style="background: {css_gradient()}"></div>
  <div class="ticks">{ticks}</div>
  <div><span class="swatch" style="background: {hex_color(GREY)}"></span>not in the solution
    ({s.get("muscles", 0) - s.get("solved_muscles", 0)} of {s.get("muscles", 0)} muscles)</div>
  <div><span class="swatch" style="background: {hex_color(GRF_COLOR)}"></span>ground reaction
    force, 1 m per {NEWTONS_PER_METRE:g} N</div>
  <div>tube radius {1000 * RADIUS_SOLVED:g} mm &times; (1 + F<sub>T</sub>/F<sub>M0</sub>)</div>
  {_wrap_toggle(s.get("wrap_surfaces", 0))}
  <div style="margin-top: 6px"><button id="mrsolve-play">pause</button>
    <span id="mrsolve-time"></span></div>
</div>"""


def _wrap_toggle(count: int) -> str:
    if not count:
        return ""
    return (
        '<div><label><input type="checkbox" id="mrsolve-wraps" checked><span class="swatch" '
        f'style="background: {hex_color(WRAP_COLOR)}"></span>wrap surfaces ({count}, '
        f"opacity {WRAP_OPACITY:g})</label></div>"
    )


def static_html(scene: Scene, *, overlay: bool = True) -> str:
    """The page (see the module documentation)."""
    encoded = "\n".join(base64.b64encode(umsgpack.packb(c)).decode("ascii") for c in scene.commands)
    t0, t1 = scene.window
    info = {
        "start": float(scene.times[0]),
        "t0": t0,
        "t1": t1 if t1 > t0 else t0 + 1.0,
        "duration": scene.duration,
        "wrap_node": WRAP_NODE,
    }
    body = _overlay(scene) if overlay else ""
    return f"""<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{html.escape(scene.title)}</title>
<style>{_STYLE}</style>
</head>
<body>
<div id="meshcat-pane"></div>
{body}
<script>
{viewer_script()}
</script>
<script type="application/json" id="mrsolve-info">{json.dumps(info)}</script>
<script type="text/plain" id="mrsolve-commands">
{encoded}
</script>
<script>{_SCRIPT}</script>
</body>
</html>
"""


def write_html(scene: Scene, path: str | Path, *, overlay: bool = True) -> Path:
    """Write the page atomically; returns its path."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    text = static_html(scene, overlay=overlay)
    return write_atomic(out, text)


# Any URL with a network scheme; XML namespace names are identifiers that
# are never fetched (three.js creates elements in the XHTML namespace).
_URL = re.compile(r"""\b(?:https?|wss?|ftp)://[^\s"'<>)\\]+""", re.IGNORECASE)
# The viewer's websocket back to the server that served it (a template
# string, used only by Viewer.connect(), which this page never calls).
_NOT_LOADED = ("http://www.w3.org/", "ws://${location.host}")


def network_references(page: str) -> list[str]:
    """Every network URL in the page (``http(s)``, ``ws(s)``, ``ftp``),
    except XML namespace names (``http://www.w3.org/1999/xhtml``) and the
    live viewer's websocket template ``ws://${location.host}`` (only
    ``Viewer.connect()`` opens it, and the page does not call it): empty
    for a page that loads nothing from elsewhere."""
    urls = {m.group(0) for m in _URL.finditer(page)}
    return sorted(u for u in urls if not u.startswith(_NOT_LOADED))
