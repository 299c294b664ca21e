"""Data association in float64 (see slamcore.blocks.associate)."""

from __future__ import annotations

import numpy as np

from slamcore.backend import FilterSpec
from slamcore.blocks import StepInputs
from slamcore.errors import RunError
from slamcore.models.motion import wrap_angle
from slamcore.reference.linalg import mahalanobis_loglik, quad
from slamcore.state import FREE, IGNORED, NEW, ParticleSet


def run(spec: FilterSpec, st: ParticleSet, inp: StepInputs) -> dict:
    M, K = st.M, inp.K
    if K == 0:
        return {}
    if spec.association == "known":
        if inp.ids is None:
            raise RunError("observations carry no landmark ids; set filter.association.method: ml")
        ids = np.asarray(inp.ids, dtype=np.int64)
        eq = st["lm_id"][:, None, :] == ids[None, :, None]  # (M, K, L)
        assoc = np.where(eq.any(-1), eq.argmax(-1), NEW).astype(np.int32)
        _, first = np.unique(ids, return_index=True)
        dup = np.ones(K, bool)
        dup[first] = False
        assoc[:, dup | (ids < 0)] = IGNORED
        st["assoc"] = assoc
        return {}
    z_hat, Hs, Hm = spec.measurement.jacobians(st["pose_pred"][:, None, :], st["lm_mean"])  # (M, L, ...)
    S = quad(Hs, st["pose_cov"][:, None]) + quad(Hm, st["lm_cov"]) + spec.measurement.Q
    occupied = st["lm_id"] != FREE
    log_p0 = np.log(spec.new_landmark_p)
    claimed = np.zeros_like(occupied)
    assoc = np.empty((M, K), np.int32)
    rows = np.arange(M)
    z = np.asarray(inp.z, dtype=np.float64)
    for k in range(K):
        nu = z[k] - z_hat
        nu[..., 1] = wrap_angle(nu[..., 1])
        ll = np.where(occupied & ~claimed, mahalanobis_loglik(nu, S), -np.inf)
        best = ll.argmax(1)
        ok = ll[rows, best] >= log_p0
        assoc[:, k] = np.where(ok, best, NEW)
        claimed[rows[ok], best[ok]] = True
    st["assoc"] = assoc
    return {}
