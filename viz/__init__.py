"""mrsolve.viz: see a solve's result.

- :mod:`~mrsolve.viz.colormap`: the activation colormap (viridis) and colors;
- :mod:`~mrsolve.viz.scene_inputs`: what the scene shows, recomputed from a
  result (model, motion, poses, muscle paths, forces);
- :mod:`~mrsolve.viz.meshcat_commands`: Meshcat's commands as plain data;
- :mod:`~mrsolve.viz.scene`: the animated scene (bones, muscles, ground
  reaction forces);
- :mod:`~mrsolve.viz.live`: the scene in a live Meshcat viewer;
- :mod:`~mrsolve.viz.html`: the scene as one self-contained HTML page;
- :mod:`~mrsolve.viz.legend`: the legend image of the live viewer;
- :mod:`~mrsolve.viz.plots`: matplotlib figures (optional extra ``plot``);
- :mod:`~mrsolve.viz.commands`: ``mrsolve view``, ``plot``;
- :mod:`~mrsolve.viz.cli`: the ``mrsolve`` program (every layer's commands).

The drawing modules take result objects (:class:`mrsolve.ocp.output.Result`)
and import nothing of ocp; only the commands read result folders.
"""
