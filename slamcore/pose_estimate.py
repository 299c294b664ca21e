"""The filter's answer a step: the weighted mean of the particles' dominant mode, with its covariance
(docs/architecture.md, "The estimate, the mean pose and the best path").

The weighted mean of all particles jumps when they split into hypotheses (a 50/50 split 12 m apart puts it 6 m
from both); the dominant mode's mean follows the heavier hypothesis and equals the weighted mean when the cloud is
one mode narrower than the radius.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from slamcore.models.motion import wrap_angle

if TYPE_CHECKING:
    from slamcore.config import FilterConfig
    from slamcore.scheduler import Scheduler

MEAN_SHIFT_STEPS = 3


@dataclass(frozen=True)
class PoseEstimate:
    """A pose (x, y, theta), its covariance (3 x 3, or None where not computed) and the share of the weight it
    stands for."""

    pose: np.ndarray
    cov: np.ndarray | None
    share: float


def normalised_weights(log_weight: np.ndarray) -> np.ndarray:
    w = np.exp(np.asarray(log_weight, float) - np.max(log_weight))
    return w / w.sum()


def weighted_pose(pose: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The weighted mean (circular for the heading) and covariance (heading differences wrapped) of poses whose
    weights `w` sum to one."""
    th = np.arctan2(w @ np.sin(pose[:, 2]), w @ np.cos(pose[:, 2]))
    mean = np.array([w @ pose[:, 0], w @ pose[:, 1], th])
    d = pose - mean
    d[:, 2] = wrap_angle(d[:, 2])
    cov = (d * w[:, None]).T @ d
    return mean, 0.5 * (cov + cov.T)


def dominant_mode(pose: np.ndarray, log_weight: np.ndarray, radius: float) -> PoseEstimate:
    """The dominant mode of weighted poses: from the highest-weight particle, MEAN_SHIFT_STEPS mean-shift steps
    over the particles whose position lies within `radius` of the centre; their weighted mean and covariance."""
    pose = np.asarray(pose, float)
    w = normalised_weights(log_weight)
    centre = pose[int(np.argmax(w)), :2]
    inside = np.ones(len(w), bool)
    for _ in range(MEAN_SHIFT_STEPS):
        inside = np.sum((pose[:, :2] - centre) ** 2, 1) <= radius * radius
        if not inside.any():  # only when the centre moved off every particle (cannot with a mode this narrow)
            inside = w == w.max()
        centre = w[inside] @ pose[inside, :2] / w[inside].sum()
    share = float(w[inside].sum())
    mean, cov = weighted_pose(pose[inside], w[inside] / share)
    return PoseEstimate(mean, cov, share)


def estimate(scheduler: Scheduler, cfg: FilterConfig) -> PoseEstimate:
    """The step's estimate as `filter.estimate` says: `mode` (the dominant mode, one readback of pose and
    log_weight) or `mean` (the weighted mean of all particles, reduced on the device where the backend can)."""
    if cfg.estimate == "mean":
        return PoseEstimate(scheduler.mean_pose(), None, 1.0)
    f = scheduler.fetch("pose", "log_weight")
    return dominant_mode(f["pose"], f["log_weight"], cfg.estimate_radius_m)


__all__ = ["PoseEstimate", "dominant_mode", "estimate", "weighted_pose"]
