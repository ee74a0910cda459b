"""The independent parts of a muscle redundancy problem.

Muscles are coupled only through the moment balance (eq. 11) of the
coordinates they span, and the cost (eq. 8) is a sum over muscles and
reserves. The problem therefore falls apart into independent blocks: the
connected components of the graph joining each muscle to the coordinates it
spans (for a whole-body model: the two legs and the trunk). The NLP of the
whole problem is the direct sum of the blocks' NLPs, so solving the blocks
one after the other gives the same optimum and the same multipliers, with
smaller KKT systems and without one block's step-size limits slowing the
others (figures in ``benchmarks/history.md`` and ``benchmarks/scaling.md``).

This module finds the blocks and makes the problem of one block; the
positions of a block's variables and constraints in the whole NLP are the
layout's (:meth:`mrsolve.ocp.layout.Layout.variable_index`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .formulations import moment_arm_pattern
from .problem import MuscleRedundancyProblem

__all__ = ["Block", "blocks", "subproblem"]


@dataclass(frozen=True, eq=False)
class Block:
    """Muscles and coordinates of one independent part, as indices into the
    whole problem's muscles and coordinates (ascending)."""

    muscles: np.ndarray
    coordinates: np.ndarray


def blocks(problem: MuscleRedundancyProblem) -> tuple[Block, ...]:
    """The connected components of the muscle-coordinate graph (a muscle
    joins the coordinates whose moment arm is structurally nonzero, as in
    :func:`mrsolve.ocp.formulations.point_function`), ordered by their first
    coordinate. Coordinates no muscle spans and muscles that span none of the
    coordinates join the first block (their variables are decoupled from
    everything; any block can carry them)."""
    spans = moment_arm_pattern(problem)  # (M, K)
    m, k = spans.shape
    label = _components(m + k, zip(*np.nonzero(spans), strict=True), offset=m)
    spanning = spans.any(axis=1)
    spanned = spans.any(axis=0)
    parts = []
    for c in dict.fromkeys(label[m:][spanned]):  # components in coordinate order
        muscles = np.flatnonzero((label[:m] == c) & spanning)
        parts.append((muscles, np.flatnonzero((label[m:] == c) & spanned)))
    if not parts:
        return (Block(np.arange(m), np.arange(k)),)
    first_m, first_k = parts[0]
    parts[0] = (
        _union(first_m, np.flatnonzero(~spanning)),
        _union(first_k, np.flatnonzero(~spanned)),
    )
    return tuple(Block(mu.astype(int), co.astype(int)) for mu, co in parts)


def _union(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Sorted union of two index arrays (np.union1d would load numpy.ma
    into every start)."""
    return np.array(sorted({*a.tolist(), *b.tolist()}), dtype=int)


def _components(n: int, edges, offset: int) -> np.ndarray:
    """Component label of each of `n` nodes (muscles 0..M-1, coordinates
    M..M+K-1) joined by the (muscle, coordinate - `offset`) `edges`: the
    smallest node of its component (union-find)."""
    root = list(range(n))

    def find(i: int) -> int:
        while root[i] != i:
            root[i] = root[root[i]]
            i = root[i]
        return i

    for a, b in edges:
        ra, rb = find(int(a)), find(int(b) + offset)
        root[max(ra, rb)] = min(ra, rb)
    return np.array([find(i) for i in range(n)])


def subproblem(problem: MuscleRedundancyProblem, block: Block) -> MuscleRedundancyProblem:
    """The problem of one block: its muscles balancing its coordinates, with
    the whole problem's data, window, weights and bounds."""
    return problem.subset(block.muscles, block.coordinates)
