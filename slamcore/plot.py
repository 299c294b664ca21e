"""trajectory.png: estimate, ground truth, dead reckoning, map with 2-sigma ellipses, true landmarks."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import EllipseCollection  # noqa: E402

from slamcore.metrics import sigma_ellipses  # noqa: E402


def plot_run(path: str | Path, estimate: np.ndarray, truth: np.ndarray | None, dead_reckoning: np.ndarray | None,
             lm_mean: np.ndarray, lm_cov: np.ndarray, true_landmarks: np.ndarray | None, title: str = "") -> None:
    fig, ax = plt.subplots(figsize=(8, 7), dpi=110)
    if true_landmarks is not None and len(true_landmarks):
        ax.plot(true_landmarks[:, 0], true_landmarks[:, 1], "k+", ms=8, label="true landmarks")
    if len(lm_mean):
        w, h, yaw = sigma_ellipses(lm_cov)
        ax.add_collection(EllipseCollection(w, h, np.degrees(yaw), units="xy", offsets=lm_mean[:, :2],
                                            offset_transform=ax.transData, facecolors="none",
                                            edgecolors="tab:orange", linewidths=0.8))
        ax.plot(lm_mean[:, 0], lm_mean[:, 1], ".", color="tab:orange", ms=4, label="map (2-sigma, best particle)")
    if dead_reckoning is not None:
        ax.plot(dead_reckoning[:, 0], dead_reckoning[:, 1], color="tab:red", lw=0.8, alpha=0.7, label="dead reckoning")
    if truth is not None:
        ax.plot(truth[:, 0], truth[:, 1], "k--", lw=1.0, label="ground truth")
    ax.plot(estimate[:, 0], estimate[:, 1], color="tab:blue", lw=1.2, label="FastSLAM 2.0 estimate")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
