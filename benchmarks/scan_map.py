"""Draw a run's laser scans on its estimated trajectory: the check of a map by eye (straight, single walls).

    python benchmarks/scan_map.py RUN_DIR [--every 2] [--max-range 20] [--path best_path.tum] [-o RUN_DIR/scan_map.png]

Reads RUN_DIR/run.mcap (its /laser/scan messages) and a trajectory of the run (`--path`: trajectory.tum, the
estimate at every step, or best_path.tum, the best particle's path of a run with output.best_path), puts each scan
at that trajectory's pose at its time (`slamcore.metrics.scan_points`), and writes a PNG of the points, with
the dead-reckoning map beside it for comparison.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from slamcore.metrics import pose_at, read_tum, scan_points  # noqa: E402
from slamcore.record.reader import read_log  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("--every", type=int, default=2, help="draw every N-th scan")
    ap.add_argument("--max-range", type=float, default=20.0)
    ap.add_argument("--path", default="trajectory.tum", help="the run's trajectory to draw the scans on")
    ap.add_argument("-o", "--output")
    args = ap.parse_args()
    run = Path(args.run)
    scans = [scan for step in read_log(run / "run.mcap").steps() for scan in step.raw.get("laser", ())][::args.every]
    fig, axes = plt.subplots(1, 2, figsize=(16, 8), dpi=110)
    for ax, name in zip(axes, (args.path, "dead_reckoning.tum"), strict=True):
        t, poses = read_tum(run / name)
        inside = [s for s in scans if t[0] <= s.t <= t[-1]]
        at = pose_at(t, poses, np.array([s.t for s in inside]))
        pts = [scan_points(p, s.ranges, s.angle_min, s.angle_max, s.mount, args.max_range)
               for p, s in zip(at, inside, strict=True)]
        p = np.vstack(pts) if pts else np.zeros((0, 2))
        ax.plot(p[:, 0], p[:, 1], ",", color="k", alpha=0.3)
        ax.plot(poses[:, 0], poses[:, 1], color="tab:blue", lw=0.6)
        ax.set_aspect("equal")
        ax.set_title(f"{name}: {len(pts)} scans")
    out = Path(args.output) if args.output else run / "scan_map.png"
    fig.tight_layout()
    fig.savefig(out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
