"""A scene in a live Meshcat viewer: Meshcat's server (started by
``meshcat.Visualizer``, a local web server and a ZeroMQ socket) receives the
scene's commands and serves the viewer to any browser that opens its URL."""

from __future__ import annotations

import contextlib
import io
import warnings

from .scene import Scene

__all__ = ["show", "stop"]


class _Lowered:
    """A command already lowered (Meshcat's send() asks for ``lower()``)."""

    __slots__ = ("command",)

    def __init__(self, command: dict) -> None:
        self.command = command

    def lower(self) -> dict:
        return self.command


def show(scene: Scene, *, zmq_url: str | None = None, open_browser: bool = False):
    """Send `scene` to a Meshcat server (a new local one unless `zmq_url`
    names a running one) and return the ``meshcat.Visualizer``; its
    ``url()`` is the page to open. The server lives as long as this process."""
    with warnings.catch_warnings():
        # pyzmq's note on Meshcat's use of its old event loop module.
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat

    with contextlib.redirect_stdout(io.StringIO()):  # Meshcat prints the URL itself
        vis = meshcat.Visualizer(zmq_url=zmq_url)
    for command in scene.commands:
        vis.window.send(_Lowered(command))
    if open_browser:
        vis.open()
    return vis


def stop(vis) -> None:
    """Close the connection and end the server `show` started (if it did)."""
    window = vis.window
    window.zmq_socket.close(linger=0)
    proc = getattr(window, "server_proc", None)
    if proc is not None and proc.poll() is None:
        proc.kill()
        proc.wait()
