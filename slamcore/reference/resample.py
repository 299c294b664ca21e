"""FB5 in float64 (see slamcore.blocks.resample)."""

from __future__ import annotations

import numpy as np

from slamcore import rng
from slamcore.backend import FilterSpec
from slamcore.blocks import StepInputs
from slamcore.state import PERSISTENT, ParticleSet


def normalize(log_weight: np.ndarray) -> np.ndarray:
    """Log weights shifted so that their log-sum-exp is 0."""
    top = log_weight.max()
    return log_weight - (top + np.log(np.exp(log_weight - top).sum()))


def effective_sample_size(w: np.ndarray) -> float:
    """N_eff = 1 / sum w_i^2 of normalised weights (paper eq. 6)."""
    return float(1.0 / np.sum(w * w))


def ancestors(scheme: str, w: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Ancestor indices of M particles with normalised weights `w`, using the uniforms `u` (M,)."""
    M = w.size
    cdf = np.cumsum(w)
    cdf[-1] = 1.0
    if scheme == "systematic":
        pos = (np.arange(M) + u[0]) / M
    elif scheme == "stratified":
        pos = (np.arange(M) + u) / M
    elif scheme == "multinomial":
        pos = u
    elif scheme == "residual":
        copies = np.floor(M * w).astype(np.int64)
        rest = M - int(copies.sum())
        fixed = np.repeat(np.arange(M), copies)
        if rest == 0:
            return fixed
        resid = M * w - copies
        rcdf = np.cumsum(resid / resid.sum())
        rcdf[-1] = 1.0
        drawn = np.searchsorted(rcdf, u[:rest], side="right")
        return np.concatenate([fixed, np.minimum(drawn, M - 1)])
    else:
        raise ValueError(f"unknown resampling scheme {scheme!r}")
    return np.minimum(np.searchsorted(cdf, pos, side="right"), M - 1)


def run(spec: FilterSpec, st: ParticleSet, inp: StepInputs) -> dict:
    M = st.M
    lw = normalize(st["log_weight"])
    w = np.exp(lw)
    neff = effective_sample_size(w)
    if neff >= spec.resampling_threshold * M:
        st["log_weight"] = lw
        st["ancestor"] = np.arange(M, dtype=np.int32)
        return {"neff": neff, "resampled": False}
    if spec.resampling == "systematic":
        u = rng.uniforms(spec.seed, inp.step, "FB5", np.zeros(1, np.uint32))[:, 0]
    else:
        u = rng.uniforms(spec.seed, inp.step, "FB5", np.arange(M, dtype=np.uint32))[:, 0]
    anc = ancestors(spec.resampling, w, u)
    for name in PERSISTENT:
        st[name] = st[name][anc]
    st["log_weight"] = np.full(M, -np.log(M))
    st["ancestor"] = anc.astype(np.int32)
    return {"neff": neff, "resampled": True}
