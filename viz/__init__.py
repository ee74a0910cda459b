"""mrsolve.viz: see a solve's result.

- :mod:`~mrsolve.viz.result`: a solve's output folder read back;
- :mod:`~mrsolve.viz.colormap`: the activation colormap (viridis) and colors;
- :mod:`~mrsolve.viz.scene`: the animated Meshcat scene (bones, muscles,
  ground reaction forces) as Meshcat commands;
- :mod:`~mrsolve.viz.live`: the scene in a live Meshcat viewer;
- :mod:`~mrsolve.viz.html`: the scene as one self-contained HTML page;
- :mod:`~mrsolve.viz.legend`: the legend image of the live viewer;
- :mod:`~mrsolve.viz.plots`: matplotlib figures (optional extra ``plot``).
"""
