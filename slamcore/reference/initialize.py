"""FB4 in float64 (see slamcore.blocks.initialize)."""

from __future__ import annotations

import numpy as np

from slamcore.backend import FilterSpec, checked_map_drops
from slamcore.blocks import StepInputs
from slamcore.state import FREE, ID_STRIDE, NEW, ParticleSet


def choose_slots(lm_id: np.ndarray, lm_exist: np.ndarray, rows: np.ndarray, rank: np.ndarray) -> np.ndarray:
    """The slot of the rank-th new landmark of each particle in `rows`: free slots by index first, then occupied
    slots by existence counter (the least-seen first), ties by index."""
    L = lm_id.shape[1]
    sub, where = np.unique(rows, return_inverse=True)
    occupied = lm_id[sub] != FREE
    key = np.where(occupied, (lm_exist[sub].astype(np.int64) + (1 << 31)) * L, -L) + np.arange(L)
    slots = np.empty(rows.size, np.int64)
    picked = np.arange(sub.size)
    for r in range(int(rank.max()) + 1):
        best = key.argmin(1)
        key[picked, best] = np.iinfo(np.int64).max
        this = rank == r
        slots[this] = best[where[this]]
    return slots


def run(spec: FilterSpec, st: ParticleSet, inp: StepInputs) -> dict:
    K = inp.K
    if K == 0:
        return {"map_drops": 0}
    new = st["assoc"] == NEW
    m_idx, k_idx = np.nonzero(new)
    if m_idx.size == 0:
        return {"map_drops": 0}
    L = st.L
    rank = (np.cumsum(new, axis=1) - 1)[m_idx, k_idx]
    free = L - (st["lm_id"] != FREE).sum(1)
    over = rank >= free[m_idx]
    drops = int(over.sum())
    checked_map_drops(spec, inp.step, drops, st.first + int(m_idx[over][0]) if drops else -1)
    keep = rank < L
    m_idx, k_idx, rank = m_idx[keep], k_idx[keep], rank[keep]
    slot = choose_slots(st["lm_id"], st["lm_exist"], m_idx, rank)
    z = np.asarray(inp.z, dtype=np.float64)[k_idx]
    mean, cov, anchor = spec.measurement.initialize(st["pose"][m_idx], z)
    st["lm_mean"][m_idx, slot] = mean
    st["lm_cov"][m_idx, slot] = cov
    st["lm_anchor"][m_idx, slot] = anchor
    if st["lm_desc"].shape[-1] and inp.desc is not None:
        st["lm_desc"][m_idx, slot, 0] = np.asarray(inp.desc, dtype=np.float64)[k_idx]
    if inp.ids is not None and spec.association == "known":
        ids = np.asarray(inp.ids, dtype=np.int64)[k_idx]
    else:
        ids = inp.step * ID_STRIDE + k_idx
    st["lm_id"][m_idx, slot] = ids
    st["lm_exist"][m_idx, slot] = spec.existence_initial
    st["lm_count"] = (st["lm_id"] != FREE).sum(1)
    return {"map_drops": drops}
