"""The order in which a batch submits its trials: the largest problems
first."""

from __future__ import annotations

import warnings
from collections.abc import Sequence

from mrsolve.models.exceptions import MrsolveError
from mrsolve.models.model import Model
from mrsolve.models.osim import read_osim

from .trials import Trial


def spanning_muscles(model: Model, coordinates: Sequence[str]) -> int:
    """How many muscles of `model` cross the joint of one of `coordinates`
    (path points both on the joint's child side and elsewhere): before any
    geometry, about the muscles a problem will have."""
    children: dict[str, list[str]] = {}
    for j in model.joints:
        children.setdefault(j.parent, []).append(j.child)
    joints = {j.name: j for j in model.joints}
    sides = []
    for c in coordinates:
        below, stack = set(), [joints[model.coordinate(c).joint].child]
        while stack:
            body = stack.pop()
            below.add(body)
            stack += children.get(body, [])
        sides.append(below)
    return sum(
        any(0 < sum(p.body in side for p in m.path) < len(m.path) for side in sides)
        for m in model.muscles
    )


def _largest_first(todo: list[Trial]) -> list[Trial]:
    """`todo`, the largest problems first (muscles x collocation points), so
    that no long trial starts last while the other workers sit idle (ties keep
    the batch's order). A model that cannot be read counts as small: its
    worker reports why at once."""
    models: dict[tuple[str, bool], Model | None] = {}

    def size(t: Trial) -> int:
        key = (t.spec.model, t.spec.ignore_unsupported)
        if key not in models:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    models[key] = read_osim(t.spec.model, ignore_unsupported=key[1])
                except MrsolveError:
                    models[key] = None
        model = models[key]
        s = t.settings
        points = s.intervals * (s.degree if s.transcription == "lgr" else 1)
        if t.spec.muscles is not None:
            return len(t.spec.muscles) * points
        try:
            return 0 if model is None else spanning_muscles(model, t.spec.coordinates) * points
        except KeyError:  # a coordinate the model lacks
            return 0

    return sorted(todo, key=size, reverse=True)
