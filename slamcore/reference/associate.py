"""Data association in float64 (see slamcore.blocks.associate)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from slamcore.backend import FilterSpec
from slamcore.blocks import StepInputs
from slamcore.models import RangeBearing
from slamcore.models.motion import wrap_angle
from slamcore.reference import joint
from slamcore.reference.innovation import innovation_terms, predicted
from slamcore.reference.linalg import inv_sym2, loglik2
from slamcore.state import FREE, GATED, IGNORED, NEW, ParticleSet


def used_slots(lm_id: np.ndarray) -> int:
    """1 + the highest slot any particle occupies: FB4 fills the lowest free slots, so maps are packed at the
    front and the slots beyond this need no work."""
    occupied = np.nonzero((lm_id != FREE).any(axis=0))[0]
    return int(occupied[-1]) + 1 if occupied.size else 0


def known(lm_id: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Slot of each id in each particle's map (NEW where absent); repeated or negative ids are IGNORED."""
    M, K = lm_id.shape[0], ids.size
    assoc = np.full((M, K), NEW, np.int32)
    _, first = np.unique(ids, return_index=True)
    use = np.zeros(K, bool)
    use[first] = True
    use &= ids >= 0
    for k in range(K):
        if not use[k]:
            assoc[:, k] = IGNORED
            continue
        eq = lm_id == ids[k]
        slot = eq.argmax(1)
        assoc[:, k] = np.where(eq[np.arange(M), slot], slot, NEW)
    return assoc


def descriptor_ok(spec: FilterSpec, st: ParticleSet, inp: StepInputs, n: int, k: int) -> np.ndarray | bool:
    """Which of the first n slots observation k may match under the descriptor gate (M, n), or True."""
    if spec.descriptor_gate is None or inp.desc is None or st["lm_desc"].shape[-1] == 0:
        return True
    return np.abs(st["lm_desc"][:, :n, 0] - float(inp.desc[k])) <= spec.descriptor_gate


def gate(spec: FilterSpec, st: ParticleSet, inp: StepInputs, assoc: np.ndarray) -> None:
    """Mark matched observations whose squared Mahalanobis distance exceeds gate_chi2 as GATED - slot."""
    matched = assoc >= 0
    if not matched.any():
        return
    slot = np.where(matched, assoc, 0)
    n0, n1, L, _, _ = innovation_terms(spec, st, np.asarray(inp.z, dtype=np.float64), slot)
    (i00, i01, i11), _ = inv_sym2(L)
    maha = n0 * n0 * i00 + 2.0 * n0 * n1 * i01 + n1 * n1 * i11
    out = matched & (maha > spec.gate_chi2)
    assoc[out] = GATED - slot[out]


def associate_with(spec: FilterSpec, st: ParticleSet, inp: StepInputs, gate_fn: Callable[[np.ndarray], None],
                   likelihoods: Callable[[int], Callable[[int], np.ndarray]],
                   joint_fn: Callable[[np.ndarray, np.ndarray], None] | None = None) -> dict:
    """The association block on either reference path: known ids (outliers marked by `gate_fn(assoc)`), or
    per-particle maximum likelihood, where `likelihoods(n)` returns, for observation k, the log-likelihoods (M, n)
    of the first n slots; under filter.association.joint, `joint_fn(ll, assoc)` re-decides the ambiguous ones."""
    M, K = st.M, inp.K
    if K == 0:
        return {}
    if spec.association == "known":
        assoc = known(st["lm_id"], np.asarray(inp.ids, dtype=np.int64))
        if spec.gate_chi2 is not None:
            gate_fn(assoc)
        st["assoc"] = assoc
        return {}
    n = used_slots(st["lm_id"])
    if n == 0:
        st["assoc"] = np.full((M, K), NEW, np.int32)
        return {}
    loglik_k = likelihoods(n)
    available = st["lm_id"][:, :n] != FREE
    log_p0 = np.log(spec.new_landmark_p)
    if spec.association_order == "sequential" and not spec.association_joint:
        st["assoc"] = sequential(loglik_k, lambda k: available & descriptor_ok(spec, st, inp, n, k), M, K, n,
                                 log_p0)
        return {}
    ll = np.stack([np.where(available & descriptor_ok(spec, st, inp, n, k), loglik_k(k), -np.inf)
                   for k in range(K)], 1)
    if spec.association_order == "sequential":
        assoc = sequential(lambda k: ll[:, k], lambda k: True, M, K, n, log_p0)
    else:
        assoc = best_first(ll, log_p0)
    if spec.association_joint:
        joint_fn(ll, assoc)
    st["assoc"] = assoc
    return {}


def sequential(loglik_k: Callable[[int], np.ndarray], allowed: Callable[[int], np.ndarray | bool], M: int, K: int,
               n: int, log_p0: float) -> np.ndarray:
    """Observations in turn: each takes its most likely slot among the allowed ones not taken by an earlier one,
    if that log-likelihood is at least log p0, else NEW."""
    free = np.ones((M, n), bool)
    assoc = np.empty((M, K), np.int32)
    rows = np.arange(M)
    for k in range(K):
        ll = np.where(free & allowed(k), loglik_k(k), -np.inf)
        best = ll.argmax(1)
        ok = ll[rows, best] >= log_p0
        assoc[:, k] = np.where(ok, best, NEW)
        free[rows[ok], best[ok]] = False
    return assoc


def best_first(ll: np.ndarray, log_p0: float) -> np.ndarray:
    """Greedy one-to-one assignment, best first: the most likely (observation, slot) pair of ll (M, K, n) at or
    above log p0 is assigned and both leave the game; repeated until none is left. The rest are NEW."""
    M, K, n = ll.shape
    ll = ll.copy()
    assoc = np.full((M, K), NEW, np.int32)
    rows = np.arange(M)
    for _ in range(min(K, n)):
        k, j = np.divmod(ll.reshape(M, K * n).argmax(1), n)
        ok = ll[rows, k, j] >= log_p0
        if not ok.any():
            break
        r, k, j = rows[ok], k[ok], j[ok]
        assoc[r, k] = j
        ll[r, k, :] = -np.inf
        ll[r, :, j] = -np.inf
    return assoc


def refusal(block: str, spec: FilterSpec) -> str | None:
    """Why the reference cannot run `block` for `spec`: joint compatibility exists on the 2-D range-bearing path
    only (the numpy and cpu_mp backends' `refuses`)."""
    if block == "association" and spec.association_joint and not isinstance(spec.measurement, RangeBearing):
        return (f"filter.association.joint is implemented for the range-bearing model only, not "
                f"{type(spec.measurement).__name__}; set joint: false")
    return None


def run(spec: FilterSpec, st: ParticleSet, inp: StepInputs) -> dict:
    z = np.asarray(inp.z, dtype=np.float64)

    def likelihoods(n: int) -> Callable[[int], np.ndarray]:
        zr, zb, S, _, _ = predicted(spec, st, np.broadcast_to(np.arange(n), (st.M, n)))  # every used slot
        return lambda k: loglik2(z[k, 0] - zr, wrap_angle(z[k, 1] - zb), S)

    return associate_with(spec, st, inp, lambda assoc: gate(spec, st, inp, assoc), likelihoods,
                          lambda ll, assoc: joint.decide(spec, st, z, ll, assoc))
