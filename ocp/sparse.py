"""Sparse CasADi matrices from (row, column, value) triplets, built from
their compressed columns with NumPy (``casadi.DM`` of a dense or SciPy
matrix goes through Python lists entry by entry)."""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["sparse_dm", "unique_pattern"]


def unique_pattern(rows: np.ndarray, cols: np.ndarray, nrow: int):
    """Column-major unique (row, col) pattern and each pair's nonzero index."""
    keys = np.asarray(cols).astype(np.int64) * nrow + np.asarray(rows).astype(np.int64)
    uniq, index = np.unique(keys, return_inverse=True)
    return (uniq % nrow).astype(np.int64), (uniq // nrow).astype(np.int64), index


def sparse_dm(rows, cols, values, shape: tuple[int, int]) -> ca.DM:
    """The sparse DM of `shape` with `values` at (`rows`, `cols`)
    (duplicates summed)."""
    nrow, ncol = shape
    r, c, index = unique_pattern(rows, cols, nrow)
    data = np.bincount(index, weights=np.asarray(values, dtype=float), minlength=r.size)
    colind = np.concatenate([[0], np.cumsum(np.bincount(c, minlength=ncol))])
    return ca.DM(ca.Sparsity(nrow, ncol, colind.tolist(), r.tolist()), data)
