"""FB3 in float64 (see slamcore.blocks.estimate)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from slamcore.backend import FilterSpec
from slamcore.blocks import StepInputs
from slamcore.models.motion import wrap_angle
from slamcore.reference.associate import used_slots
from slamcore.reference.innovation import innovation_terms
from slamcore.reference.linalg import LOG_2PI_SQ, inv_sym2, loglik2, quad2
from slamcore.reference.slots import scatter
from slamcore.state import FREE, GATED, NEW, ParticleSet

CACHE_BLOCK = 16384  # elements per temporary in the (particle, slot) visibility test


def visible_slots(meas, pose: np.ndarray, lm_mean: np.ndarray) -> np.ndarray:
    """Which map slots each particle expects to see, computed on blocks of particles whose temporaries fit
    in the CPU cache (2.5x faster than on the whole (M, L) set at 4096 x 64)."""
    M, L = lm_mean.shape[:2]
    out = np.empty((M, L), bool)
    step = max(1, CACHE_BLOCK // max(L, 1))
    for a in range(0, M, step):
        p, lm = pose[a : a + step], lm_mean[a : a + step]
        out[a : a + step] = meas.visible(p[:, 0:1], p[:, 1:2], p[:, 2:3], lm[..., 0], lm[..., 1])
    return out


def run(spec: FilterSpec, st: ParticleSet, inp: StepInputs) -> dict:
    K = inp.K
    meas = spec.measurement
    q0, q1 = np.diag(meas.Q)
    assoc = st["assoc"]
    lm_mean, lm_cov = st["lm_mean"], st["lm_cov"]
    hit = np.zeros(st["lm_id"].shape, bool)  # updated by a matched observation: existence + 1
    seen = np.zeros_like(hit)  # observed but gated out: existence unchanged
    gated = assoc <= GATED
    if K and ((assoc >= 0) | gated).any():
        # dense over (particle, observation): poses broadcast along K, landmarks gathered by slot
        valid = assoc >= 0
        slot = np.where(valid, assoc, np.where(gated, GATED - assoc, 0))
        z = np.asarray(inp.z, dtype=np.float64)
        # a match is weighed by FB2 (joint) or here at the predicted pose, L = H_s R H_s^T + H_m Sigma_j H_m^T + Q
        # (per_observation); an outlier the gate rejected weighs what an observation on the gate would
        n0, n1, Lw, mu, C = innovation_terms(spec, st, z, slot)
        weighed = gated if spec.weights == "joint" else valid | gated
        if weighed.any():
            ll = loglik2(n0, n1, Lw)
            if gated.any():
                _, det = inv_sym2(Lw)
                ll = np.where(gated, -0.5 * spec.gate_chi2 - 0.5 * (LOG_2PI_SQ + np.log(det)), ll)
            st["log_weight"] = st["log_weight"] + np.where(weighed, ll, 0.0).sum(1)
        lx, ly = mu[..., 0], mu[..., 1]
        P = (C[..., 0, 0], C[..., 0, 1], C[..., 1, 1])
        # EKF update at the sampled pose, Joseph form
        ps = st["pose"]
        zr, zb, Hm, _ = meas.terms(ps[:, 0:1], ps[:, 1:2], ps[:, 2:3], lx, ly)
        m00, m01, m10, m11 = Hm
        p, q, r = P
        t00, t01 = p * m00 + q * m01, p * m10 + q * m11  # P H_m^T
        t10, t11 = q * m00 + r * m01, q * m10 + r * m11
        S = quad2(Hm, P)
        (i00, i01, i11), _ = inv_sym2((S[0] + q0, S[1], S[2] + q1))
        g00, g01 = t00 * i00 + t01 * i01, t00 * i01 + t01 * i11
        g10, g11 = t10 * i00 + t11 * i01, t10 * i01 + t11 * i11
        n0, n1 = z[:, 0] - zr, wrap_angle(z[:, 1] - zb)
        A = (1.0 - (g00 * m00 + g01 * m10), -(g00 * m01 + g01 * m11),
             -(g10 * m00 + g11 * m10), 1.0 - (g10 * m01 + g11 * m11))
        c00, c01, c11 = quad2(A, P)
        new_mean = np.stack([lx + g00 * n0 + g01 * n1, ly + g10 * n0 + g11 * n1], -1)
        new_cov = np.stack([c00 + g00 * g00 * q0 + g01 * g01 * q1, c01 + g00 * g10 * q0 + g01 * g11 * q1,
                            c11 + g10 * g10 * q0 + g11 * g11 * q1], -1)
        m_idx, k_idx = np.nonzero(valid)
        s_idx = slot[m_idx, k_idx]
        scatter(lm_mean, m_idx, s_idx, new_mean[m_idx, k_idx])
        scatter(lm_cov, m_idx, s_idx, new_cov[m_idx, k_idx][:, [0, 1, 1, 2]])
        hit[m_idx, s_idx] = True
        g_m, g_k = np.nonzero(gated)
        seen[g_m, slot[g_m, g_k]] = True
    return penalize_new_and_count_existence(spec, st, inp, hit, seen,
                                            lambda n: visible_slots(meas, st["pose"], lm_mean[:, :n]))


def penalize_new_and_count_existence(spec: FilterSpec, st: ParticleSet, inp: StepInputs, hit: np.ndarray,
                                     seen: np.ndarray, visible: Callable[[int], np.ndarray]) -> dict:
    """FB3's end on either reference path: log p0 per new landmark under maximum likelihood, then existence
    counting over the first n used slots (`visible(n)`: which of them each particle expects to see): +1 when hit,
    -existence_miss when visible and neither hit nor gated out; below zero the slot is freed."""
    if inp.K and spec.association == "ml":
        st["log_weight"] = st["log_weight"] + (st["assoc"] == NEW).sum(1) * np.log(spec.new_landmark_p)
    n = used_slots(st["lm_id"])
    occupied = st["lm_id"][:, :n] != FREE
    seen_here = visible(n) & occupied
    hit, seen = hit[:, :n], seen[:, :n]
    exist = st["lm_exist"][:, :n]
    exist += hit
    exist -= spec.existence_miss * (seen_here & ~hit & ~seen)
    gone = occupied & (exist < 0)
    removed = int(np.count_nonzero(gone))
    if removed:
        st["lm_id"][:, :n][gone] = FREE
        exist[gone] = 0
        st["lm_count"] = (occupied & ~gone).sum(1)
    return {"removed": removed}
