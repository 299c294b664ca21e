"""FB1 in float64 (see slamcore.blocks.predict)."""

from __future__ import annotations

import numpy as np

from slamcore import rng
from slamcore.backend import FilterSpec
from slamcore.blocks import StepInputs
from slamcore.models.motion import compose, pose_jacobians
from slamcore.state import ParticleSet


def run(spec: FilterSpec, st: ParticleSet, inp: StepInputs) -> dict:
    u = np.asarray(inp.controls, dtype=np.float64).reshape(-1, 3)
    M, n = st.M, u.shape[0]
    pose = st["pose"].copy()
    mean = pose.copy()
    R = np.zeros((M, 3, 3))
    if n:
        motion = spec.motion
        particles = np.tile(np.arange(M, dtype=np.uint32), n)
        draws = np.repeat(np.arange(n, dtype=np.uint32), M)
        noise = rng.normals(spec.seed, inp.step, "FB1", particles, draws)[:, :2].reshape(n, M, 2)
        std = motion.control_std(u)  # (n, 2)
        ds0, dth0 = motion.displacement(u)  # (n,)
        J = motion.displacement_jacobian(u)  # (n, 2, 2)
        for r in range(n):
            noisy = np.empty((M, 3))
            noisy[:, :2] = u[r, :2] + std[r] * noise[r]
            noisy[:, 2] = u[r, 2]
            ds, dth = motion.displacement(noisy)
            pose = compose(pose, ds, dth)
            G, W = pose_jacobians(mean, ds0[r], dth0[r])
            V = W @ J[r]  # (M, 3, 2)
            R = G @ R @ np.swapaxes(G, -1, -2) + (V * std[r] ** 2) @ np.swapaxes(V, -1, -2)
            mean = compose(mean, ds0[r], dth0[r])
    st["pose"] = pose
    st["pose_pred"] = mean
    st["pose_cov"] = R
    return {}
