"""Gather and scatter of per-particle map slots through a flat (M * L, ...) view: `np.take` on one flat index is
several times faster than two-array fancy indexing of (M, L, ...) fields."""

from __future__ import annotations

import numpy as np


def _flat(a: np.ndarray) -> np.ndarray:
    return a.reshape(a.shape[0] * a.shape[1], -1)


def gather(a: np.ndarray, rows: np.ndarray, slots: np.ndarray) -> np.ndarray:
    """a[rows, slots] for a field a of shape (M, L, ...); rows and slots broadcast together."""
    index = np.asarray(rows) * a.shape[1] + slots
    return np.take(_flat(a), index.ravel(), axis=0).reshape(index.shape + a.shape[2:])


def scatter(a: np.ndarray, rows: np.ndarray, slots: np.ndarray, values: np.ndarray) -> None:
    """a[rows, slots] = values, in place."""
    index = np.asarray(rows) * a.shape[1] + slots
    _flat(a)[index.ravel()] = np.asarray(values).reshape(index.size, int(np.prod(a.shape[2:], dtype=np.int64)))
