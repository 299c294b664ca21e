"""The occupancy grids of ACES and Intel over seeds, measured against the datasets' corrected logs.

    python benchmarks/grid_accuracy.py [--seeds 1-10] [--jobs 2] [--out runs/grid-sweep] [--json FILE]
        [--figure docs/figures/grid-aces-reference.png] [--measure-only]

Runs `slamcore sweep configs/aces.yaml configs/intel.yaml --seeds S --set output.sinks.grid.enabled=true` (the
sweep leaves the grid out otherwise; a finished job is not run again), then measures every run's grid (map.pgm,
map.yaml) and the best particle's path that drew it (best_path.tum) against the reference: the dataset's corrected
log (SLAMCORE_DATA/laser-logs/NAME-corrected.log.gz: the scans a grid-based SLAM kept, 440 of ACES's 7374 and 910 of
Intel's 13631, with the poses it corrected them to), ray-cast with the same code (`slamcore.sinks.grid`):

- `frac_all`: the fraction of the run's returns on cells its grid holds occupied (map.yaml's comment);
- `frac_ref_scans`: the same for the reference's scans drawn from our path (aligned), beside the reference's own
  fraction of those scans drawn from its poses (`reference_frac`): same scans, same code, only the poses differ;
- `ate_ref_m`: the RMSE of our path's positions against the reference's poses at its scans, after the best SE(2)
  alignment (which also puts our grid in the reference's frame);
- `ref_near_ours_Dm`, `ours_near_ref_Dm`: the fraction of the reference grid's occupied cells within D (NEAR_M) of
  one of our grid's occupied cells (after that alignment), and the converse;
- ACES only: the relations metric (Kuemmerle et al. 2009, radish-raw/aces.relations) of the path, translational
  mean over all relations and over those >= 5 s apart.
Prints a table per dataset (median, quartiles, worst over the seeds, and the same measures of the map the log's
dead reckoning draws) and saves every row as JSON; `--figure` draws
the reference grid beside seed 1's ACES grid, in the reference's frame.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from slamcore.metrics import align_se2, apply_se2, invert_se2, pose_at, read_relations, read_tum, relations_errors
from slamcore.sinks.grid import Grid, endpoint_fraction, occupancy_grid
from slamcore.sources.base import Scan
from slamcore.sources.carmen import read_log

DATA = Path(os.environ.get("SLAMCORE_DATA", "../shared/datasets"))
DATASETS = {"aces": "aces", "intel": "intel"}  # config stem -> the logs' name
NEAR_M = (0.1, 0.5)  # two cells, ten: a wall drawn within this of the reference's is "the same wall"
MAX_RANGE = 50.0  # the CARMEN source's default `max_range`: ranges at or beyond it are no return
SHORT_S = 5.0  # relations under this apart are local; the rest are loop closures


def scans_of(path: Path) -> tuple[np.ndarray, np.ndarray, list[Scan]]:
    """A CARMEN log's front-laser poses (N, 3), times (N,) and scans, as the carmen source reads them."""
    poses, t, ranges = read_log(path, "front")
    half = np.pi / 2
    return poses, t, [Scan(float(tk), np.where(r >= MAX_RANGE, np.inf, r), -half, half) for tk, r in
                      zip(t, ranges, strict=True)]


def logger_to_stamp(raw: Path) -> tuple[np.ndarray, np.ndarray]:
    """The raw log's FLASER (logger_timestamp, timestamp) pairs, sorted by logger time: the corrected logs carry
    the logger's clock, the runs (read from the raw log) the robot's."""
    import bz2

    pairs = []
    with bz2.open(raw, "rt") as f:
        for line in f:
            if line.startswith("FLASER"):
                p = line.split()
                n = int(p[1])
                pairs.append((float(p[2 + n + 8]), float(p[2 + n + 6])))
    a = np.array(sorted(pairs))
    return a[:, 0], a[:, 1]


class Reference:
    """A dataset's corrected log: its scans, poses, their times on the runs' clock, and its grid."""

    def __init__(self, name: str):
        self.poses, t_logger, self.scans = scans_of(DATA / "laser-logs" / f"{name}-corrected.log.gz")
        logger, stamp = logger_to_stamp(DATA / "radish-raw" / f"{name}.clf.bz2")
        j = np.clip(np.searchsorted(logger, t_logger), 1, len(logger) - 1)
        j = np.where(np.abs(logger[j - 1] - t_logger) < np.abs(logger[j] - t_logger), j - 1, j)
        gap = np.abs(logger[j] - t_logger).max()
        if gap > 0.01:  # the corrected logs print times with 6 significant digits: up to 5 ms off after 100 s
            sys.exit(f"{name}: a corrected scan {gap:.3f} s from every raw scan; the logs do not match")
        self.t = stamp[j]  # the robot's clock, as the runs' best_path.tum
        self.grid = occupancy_grid(self.scans, self.poses)
        self.frac = endpoint_fraction(self.grid, self.scans, self.poses, 15.0)


def read_map(run: Path) -> Grid:
    """A run's map.pgm + map.yaml as a Grid whose log-odds are +-5 (occupied / free) or 0 (unknown)."""
    import yaml

    meta = yaml.safe_load((run / "map.yaml").read_text())
    data = (run / "map.pgm").read_bytes()
    head = [line for line in data.split(b"\n", 5)[:5] if not line.startswith(b"#")][:3]
    w, h = (int(v) for v in head[1].split())
    img = np.frombuffer(data[len(data) - w * h:], np.uint8).reshape(h, w)[::-1]
    lo = np.where(img == 0, 5.0, np.where(img == 254, -5.0, 0.0))
    return Grid(lo, (meta["origin"][0], meta["origin"][1]), meta["resolution"])


def occupied_centres(grid: Grid) -> np.ndarray:
    j, i = np.nonzero(grid.occupied())
    return np.asarray(grid.origin) + (np.column_stack([i, j]) + 0.5) * grid.resolution


def near_fraction(points: np.ndarray, grid: Grid, radius: float) -> float:
    """The fraction of `points` (N, 2) within `radius` of an occupied cell of `grid` (a disc of cells)."""
    occ = grid.occupied()
    r = int(np.ceil(radius / grid.resolution))
    near = np.zeros_like(occ)
    rows, cols = occ.shape
    for dj in range(-r, r + 1):
        for di in range(-r, r + 1):
            if (di * di + dj * dj) * grid.resolution ** 2 > radius ** 2 + 1e-12:
                continue
            near[max(dj, 0):rows + min(dj, 0), max(di, 0):cols + min(di, 0)] |= \
                occ[max(-dj, 0):rows + min(-dj, 0), max(-di, 0):cols + min(-di, 0)]
    c = grid.cell(points)
    inside = (c[:, 0] >= 0) & (c[:, 0] < cols) & (c[:, 1] >= 0) & (c[:, 1] < rows)
    hit = np.zeros(len(points), bool)
    hit[inside] = near[c[inside, 1], c[inside, 0]]
    return float(hit.mean()) if len(points) else float("nan")


def raw_grid(name: str, t: np.ndarray, path: np.ndarray) -> tuple[Grid, float]:
    """The grid of the raw log's scans drawn from `path` (as the grid sink draws it) and its endpoint fraction."""
    from slamcore.sinks.grid import sensor_poses

    _, _, scans = scans_of(DATA / "radish-raw" / f"{name}.clf.bz2")
    poses = sensor_poses(scans, t, path)
    grid = occupancy_grid(scans, poses)
    return grid, endpoint_fraction(grid, scans, poses, 15.0)


def measure(run: Path, ref: Reference, relations: np.ndarray | None, trajectory: str = "best_path",
            name: str | None = None) -> dict:
    """The measures of one run's grid and the path that drew it (`trajectory`.tum); with `name`, the grid is
    ray-cast here from that path (the raw log `name`), else read from the run's map.pgm."""
    t, path = read_tum(run / f"{trajectory}.tum")
    ours_at_ref = pose_at(t, path, ref.t)
    T = align_se2(ours_at_ref, ref.poses)  # our frame -> the reference's
    aligned = apply_se2(T, ours_at_ref)
    err = np.hypot(*(aligned[:, :2] - ref.poses[:, :2]).T)
    ours_on_ref_scans = occupancy_grid(ref.scans, aligned)
    if name is None:
        grid = read_map(run)
        frac = float(re.search(r"returns on occupied cells: ([0-9.]+)", (run / "map.yaml").read_text()).group(1))
    else:
        grid, frac = raw_grid(name, t, path)
    ref_in_ours = apply_se2(invert_se2(T), np.column_stack([occupied_centres(ref.grid), np.zeros(
        len(occupied_centres(ref.grid)))]))[:, :2]
    ours_in_ref = apply_se2(T, np.column_stack([occupied_centres(grid), np.zeros(len(occupied_centres(grid)))]))
    row = {"frac_all": frac,
           "frac_ref_scans": endpoint_fraction(ours_on_ref_scans, ref.scans, aligned, 15.0),
           "reference_frac": ref.frac, "ate_ref_m": float(np.sqrt(np.mean(err ** 2))),
           **{f"ref_near_ours_{m:g}m": near_fraction(ref_in_ours, grid, m) for m in NEAR_M},
           **{f"ours_near_ref_{m:g}m": near_fraction(ours_in_ref[:, :2], ref.grid, m) for m in NEAR_M},
           "alignment": T.tolist()}
    if relations is not None:
        trans, _ = relations_errors(t, path, relations)
        inside = relations[(relations[:, 0] >= t[0]) & (relations[:, 1] <= t[-1])]
        row["relations_trans_mean_m"] = float(trans.mean())
        row["relations_long_trans_mean_m"] = float(trans[inside[:, 1] - inside[:, 0] >= SHORT_S].mean())
    return row


def figure(path: Path, ref: Reference, run: Path, T: np.ndarray, seed: int) -> None:
    """The reference grid beside the run's, redrawn from its best path moved into the reference's frame."""
    import matplotlib.pyplot as plt

    from slamcore.plot import save_png
    from slamcore.sinks.grid import sensor_poses

    _, _, scans = scans_of(DATA / "radish-raw" / "aces.clf.bz2")
    t, best = read_tum(run / "best_path.tum")
    moved = apply_se2(T, best)
    ours = occupancy_grid(scans, sensor_poses(scans, t, moved))
    fig, axes = plt.subplots(1, 2, figsize=(14, 7.5), sharex=True, sharey=True)
    for ax, grid, trail, title in (
            (axes[0], ref.grid, ref.poses, f"reference: aces-corrected.log ({len(ref.scans)} scans, their corrected "
                                           "poses)"),
            (axes[1], ours, moved, f"slamcore, seed {seed}: best particle's path ({len(scans)} scans), SE(2)-aligned")):
        rows, cols = grid.log_odds.shape
        x0, y0 = grid.origin
        ax.imshow(grid.pixels(), cmap="gray", vmin=0, vmax=255, interpolation="nearest",
                  extent=(x0, x0 + cols * grid.resolution, y0, y0 + rows * grid.resolution))
        ax.plot(trail[:, 0], trail[:, 1], color="tab:blue", lw=0.5)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("x [m]")
    axes[0].set_ylabel("y [m]")
    fig.suptitle("ACES: occupancy grids drawn by slamcore.sinks.grid (0.05 m cells, same options)", fontsize=10)
    fig.tight_layout()
    try:
        save_png(fig, path, dpi=110)
    finally:
        plt.close(fig)


def summarise(rows: list[dict], key: str, worst_is_low: bool) -> str:
    v = np.array([r[key] for r in rows], float)
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    worst = v.min() if worst_is_low else v.max()
    return f"{med:.3f} [{q1:.3f}, {q3:.3f}] worst {worst:.3f}"


METRICS = [("frac_all", True), ("frac_ref_scans", True), ("reference_frac", True), ("ate_ref_m", False),
           *((f"ref_near_ours_{m:g}m", True) for m in NEAR_M), *((f"ours_near_ref_{m:g}m", True) for m in NEAR_M),
           ("relations_trans_mean_m", False), ("relations_long_trans_mean_m", False)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1-10")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default="runs/grid-sweep")
    ap.add_argument("--json")
    ap.add_argument("--figure")
    ap.add_argument("--measure-only", action="store_true", help="measure the runs already in --out")
    args = ap.parse_args()
    cmd = ["slamcore", "sweep", "configs/aces.yaml", "configs/intel.yaml", "--seeds", args.seeds,
           "--set", "output.sinks.grid.enabled=true", "--jobs", str(args.jobs), "--metric", "wall_s",
           "--out", args.out]
    if not args.measure_only:
        subprocess.run(cmd, check=True)
    result = {"command": " ".join(["python", *sys.argv]), "sweep": " ".join(cmd), "date": time.strftime("%Y-%m-%d"),
              "near_m": NEAR_M, "datasets": {}}
    for stem, name in DATASETS.items():
        ref = Reference(name)
        rel = read_relations(DATA / "radish-raw" / f"{name}.relations") if (
            DATA / "radish-raw" / f"{name}.relations").exists() else None
        rows = []
        for job in sorted(Path(args.out).glob(f"{stem}/seed-*/job.json"), key=lambda p: int(p.parent.name[5:])):
            run = job.parent
            rows.append({"seed": int(run.name[5:]), **measure(run, ref, rel)})
        # the baseline: the same measures of the map the log's odometry draws (dead reckoning, one per log)
        odometry = measure(Path(args.out) / stem / f"seed-{rows[0]['seed']}", ref, rel, "dead_reckoning", name)
        result["datasets"][stem] = {"reference": f"laser-logs/{name}-corrected.log.gz",
                                    "reference_scans": len(ref.scans), "rows": rows, "dead_reckoning": odometry}
        print(f"\n{stem}: {len(rows)} seeds (median [quartiles] worst | dead reckoning); reference: "
              f"{len(ref.scans)} scans")
        for key, low in METRICS:
            if rows and key in rows[0]:
                print(f"  {key:<28} {summarise(rows, key, low)} | {odometry[key]:.3f}")
        if args.figure and stem == "aces" and rows:
            first = rows[0]
            figure(Path(args.figure), ref, Path(args.out) / stem / f"seed-{first['seed']}",
                   np.array(first["alignment"]), first["seed"])
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
