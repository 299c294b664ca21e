"""trajectory.png: estimate, ground truth, dead reckoning, map with 2-sigma ellipses, true landmarks."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import EllipseCollection  # noqa: E402

from slamcore.blocks import BLOCK_NAMES  # noqa: E402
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


BENCH_BLOCKS = BLOCK_NAMES


def plot_bench(path: str | Path, records: list[dict], baseline: str, clock_hz: float = float("nan")) -> None:
    """The paper's Figures 2-5 from `slamcore bench` records: total time a step against particle count per backend
    (Fig. 2), each block's time (Fig. 3), each backend's speedup over `baseline` at the counts both ran (Fig. 4) and
    cycles per particle per step, CPP = f t_step / M with f the CPU clock of the records (Fig. 5), on log axes."""
    backends = list(dict.fromkeys(r["backend"] for r in records))
    # a step's time: the blocks' total when each was finished on its own, the wall time under backends.sync: step
    total = "wall" if any(r.get("sync") == "step" for r in records) else "total"

    def series(backend: str, block: str) -> tuple[np.ndarray, np.ndarray]:
        rows = sorted((r["particles"], r["median_ms"] / r["steps"]) for r in records
                      if r["backend"] == backend and r["block"] == block)
        return np.array([m for m, _ in rows]), np.array([t for _, t in rows])

    fig = plt.figure(figsize=(15, 9), dpi=100)
    grid = fig.add_gridspec(2, 6)
    ax = fig.add_subplot(grid[0, :2])
    for b in backends:
        ax.loglog(*series(b, total), "o-", label=b)
    ax.set(xlabel="particles", ylabel="ms a step", title="Total time a step (Fig. 2)")
    ax.legend()
    ax = fig.add_subplot(grid[0, 2:4])
    base_m, base_t = series(baseline, total)
    for b in backends:
        if b == baseline:
            continue
        m, t = series(b, total)
        common = np.intersect1d(m, base_m)
        ax.semilogx(common, [base_t[base_m == c][0] / t[m == c][0] for c in common], "o-", label=b)
    ax.axhline(1.0, color="grey", lw=0.8)
    ax.set(xlabel="particles", ylabel=f"speedup over {baseline}", title="Speedup (Fig. 4)")
    ax.legend()
    ax = fig.add_subplot(grid[0, 4:])
    for b in backends:
        m, t = series(b, total)
        hz = next((r.get("clock_hz") for r in records if r["backend"] == b and r.get("clock_hz")), None)
        hz = hz or clock_hz
        ax.loglog(m, hz * t * 1e-3 / m, "o-", label=b)
    ax.set(xlabel="particles", ylabel="cycles per particle per step", title="CPP (Fig. 5)")
    ax.legend()
    for i, block in enumerate(BENCH_BLOCKS):
        ax = fig.add_subplot(grid[1, i])
        for b in backends:
            ax.loglog(*series(b, block), "o-", label=b)
        ax.set(xlabel="particles", title=block)
        if i == 0:
            ax.set_ylabel("ms a step (Fig. 3)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
