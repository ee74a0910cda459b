"""The independent parts of a muscle redundancy problem.

Muscles are coupled only through the moment balance (eq. 11) of the
coordinates they span, and the cost (eq. 8) is a sum over muscles and
reserves. The problem therefore falls apart into independent blocks: the
connected components of the graph joining each muscle to the coordinates it
spans (for a whole-body model: the two legs and the trunk). The NLP of the
whole problem is the direct sum of the blocks' NLPs, so solving the blocks
one after the other gives the same optimum and the same multipliers, with
smaller KKT systems and without one block's step-size limits slowing the
others (gait2392, 92 muscles, 13 coordinates, 50 intervals: blocks of 43, 43
and 6 muscles; figures in the commit and ``benchmarks/scaling.md``).

This module finds the blocks, makes the problem of one block, and maps NLP
vectors between a block and the whole problem.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .formulations import Formulation, moment_arm_pattern
from .problem import MuscleRedundancyProblem, ProblemData

__all__ = ["Block", "blocks", "subproblem", "variable_index", "constraint_index"]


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
    # Graph on muscles 0..M-1 and coordinates M..M+K-1.
    rows, cols = np.nonzero(spans)
    graph = coo_matrix((np.ones(rows.size), (rows, m + cols)), shape=(m + k, m + k))
    _, label = connected_components(graph, directed=False)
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
        np.union1d(first_m, np.flatnonzero(~spanning)),
        np.union1d(first_k, np.flatnonzero(~spanned)),
    )
    return tuple(Block(mu.astype(int), co.astype(int)) for mu, co in parts)


def subproblem(problem: MuscleRedundancyProblem, block: Block) -> MuscleRedundancyProblem:
    """The problem of one block: its muscles balancing its coordinates, with
    the whole problem's data, window, weights and bounds."""
    mi, ci = block.muscles, block.coordinates
    d = problem.data
    data = ProblemData(
        d.times, d.length[:, mi], d.velocity[:, mi], d.moment_arm[:, mi][:, :, ci], d.torque[:, ci]
    )
    return problem.with_(
        muscles=problem.muscles.subset(mi),
        coordinates=tuple(problem.coordinates[int(j)] for j in ci),
        data=data,
    )


def _rows(problem: MuscleRedundancyProblem, form: Formulation, block: Block):
    """Rows of the whole problem's per-instant states, controls and path
    constraints that belong to `block`, in the block problem's order."""
    m, k = problem.n_muscles, problem.n_coordinates
    mi, ci = block.muscles, block.coordinates
    x = np.r_[mi, m + mi]
    u = np.r_[mi, m + mi, 2 * m + ci] if form.implicit else np.r_[mi, m + ci]
    path = np.r_[ci, k + mi] if form.implicit else ci.copy()
    return x, u, path


def _grid(rows: np.ndarray, points: int, stride: int, offset: int = 0) -> np.ndarray:
    """Indices of `rows` of a (stride, points) matrix stored column by column."""
    return offset + (np.arange(points)[:, None] * stride + rows[None, :]).ravel()


def variable_index(t, block: Block) -> np.ndarray:
    """Positions in the whole NLP vector of transcribed problem `t` of the
    block's NLP vector, in the block's order."""
    x, u, _ = _rows(t.problem, t.form, block)
    nx, ns = t.x_shape
    nu, nc = t.u_shape
    return np.r_[_grid(x, ns, nx), _grid(u, nc, nu, nx * ns)]


def constraint_index(t, block: Block) -> np.ndarray:
    """Positions in the whole constraint vector of `t` (defects, path
    constraints, initial slopes) of the block's constraints, in the block's
    order."""
    x, _, path = _rows(t.problem, t.form, block)
    nx = t.x_shape[0]
    n_path = t.nlp["g"].numel() - t.n_defects - t.n_initial
    per_point = t.problem.n_coordinates + (t.problem.n_muscles if t.form.implicit else 0)
    initial = np.searchsorted(t.held, x[np.isin(x, t.held)])
    return np.r_[
        _grid(x, t.n_defects // nx, nx),
        _grid(path, n_path // per_point, per_point, t.n_defects),
        t.n_defects + n_path + initial,
    ]
