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
MODE_SPREAD = 3.0  # the kernel's width in weighted median distances (3.5 sigma of a 2-D Gaussian)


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


def weighted_median(x: np.ndarray, w: np.ndarray) -> float:
    """The smallest x whose cumulative weight (w sums to one) reaches one half."""
    order = np.argsort(x, kind="stable")
    return float(x[order][np.searchsorted(np.cumsum(w[order]), 0.5)])


def dominant_mode(pose: np.ndarray, log_weight: np.ndarray, radius: float) -> PoseEstimate:
    """The dominant mode of weighted poses: from the weighted median position c_0, MEAN_SHIFT_STEPS mean-shift
    steps with the Gaussian kernel k_i = exp(-|p_i - c|^2 / (2 h^2)), h = max(radius, MODE_SPREAD x the weighted
    median distance to c_0); the mean and covariance under the weights w_i k_i. The kernel is smooth, so the
    estimate moves continuously with the particles (a hard window flickers as particles cross its edge)."""
    pose = np.asarray(pose, float)
    w = normalised_weights(log_weight)
    centre = np.array([weighted_median(pose[:, 0], w), weighted_median(pose[:, 1], w)])
    h = max(radius, MODE_SPREAD * weighted_median(np.hypot(*(pose[:, :2] - centre).T), w))
    for _ in range(MEAN_SHIFT_STEPS):
        d2 = np.sum((pose[:, :2] - centre) ** 2, 1)
        kw = w * np.exp(-0.5 * (d2 - d2.min()) / (h * h))  # less d2.min(): the nearest particle's factor is 1
        centre = kw @ pose[:, :2] / kw.sum()
    d2 = np.sum((pose[:, :2] - centre) ** 2, 1)
    kw = w * np.exp(-0.5 * d2 / (h * h))
    share = float(kw.sum())  # the weight the mode stands for: 1 for a single point, about 0.9 for one Gaussian
    if share < 1e-300:  # the centre far from every particle (cannot happen from the median): the plain mean
        kw, share = w, 1.0
    mean, cov = weighted_pose(pose, kw / kw.sum())
    return PoseEstimate(mean, cov, share)


def estimate(scheduler: Scheduler, cfg: FilterConfig) -> PoseEstimate:
    """The step's estimate as `filter.estimate` says: `mode` (the dominant mode, one readback of pose and
    log_weight) or `mean` (the weighted mean of all particles, reduced on the device where the backend can)."""
    if cfg.estimate == "mean":
        return PoseEstimate(scheduler.mean_pose(), None, 1.0)
    f = scheduler.fetch("pose", "log_weight")
    return dominant_mode(f["pose"], f["log_weight"], cfg.estimate_radius_m)


__all__ = ["PoseEstimate", "dominant_mode", "estimate", "weighted_pose"]
