"""Speed and agreement of the laser adapter's trees extractor on the Victoria Park scans (361 beams).

    python benchmarks/laser_extraction.py [--every 1] [--json FILE]

Times `sensors.laser.trees.extract` on every `--every`-th scan with configs/victoria_park_raw.yaml's settings and
prints the median and 90th percentile per scan, the trees per scan, and the share of the pre-extracted detections
(rfsslam_ascii/measurements.dat) within the extractor's range that have an extracted tree within 0.5 m.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from sensors.laser.adapter import LaserSensorOptions
from sensors.laser.trees import extract
from slamcore.config import load_config
from slamcore.sources.victoria_park import load_scans

VP = Path(os.environ.get("SLAMCORE_DATA", "../shared/datasets")) / "victoria-park"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--every", type=int, default=1)
    ap.add_argument("--json")
    args = ap.parse_args()
    cfg = load_config("configs/victoria_park_raw.yaml")
    o = LaserSensorOptions.model_validate(cfg.sensor.model_dump()).model_dump()
    kw = {k: o[k] for k in ("jump_m", "min_beams", "min_diameter_m", "max_diameter_m", "max_range_m")}
    scans = load_scans(VP / "acfr_ascii/LASER.txt.gz")[::args.every]
    ref = np.loadtxt(VP / "rfsslam_ascii/measurements.dat")
    times, found, hits, total = [], 0, 0, 0
    for row in scans:
        ranges = np.where(row[1:] >= 80, np.inf, row[1:])
        t0 = time.perf_counter()
        trees = extract(ranges, 0.0, np.pi, **kw)
        times.append(time.perf_counter() - t0)
        found += len(trees)
        m = ref[np.isclose(ref[:, 0], row[0]) & (ref[:, 1] <= kw["max_range_m"])]
        b = m[:, 2] - np.pi / 2
        theirs = np.column_stack([m[:, 1] * np.cos(b), m[:, 1] * np.sin(b)])
        mine = np.column_stack([trees[:, 0] * np.cos(trees[:, 1]), trees[:, 0] * np.sin(trees[:, 1])])
        total += len(theirs)
        if len(theirs) and len(mine):
            hits += int((np.linalg.norm(theirs[:, None] - mine[None], axis=2).min(1) <= 0.5).sum())
    row = {"scans": len(scans), "ms_median": 1e3 * float(np.median(times)),
           "ms_p90": 1e3 * float(np.percentile(times, 90)), "trees_per_scan": found / len(scans),
           "reference_per_scan": total / len(scans), "reference_within_0.5m": hits / max(total, 1),
           "settings": kw, "machine": platform.processor() or platform.machine(), "date": time.strftime("%Y-%m-%d")}
    print(f"{'scans':>6} {'ms/scan med':>11} {'p90':>6} {'trees/scan':>10} {'ref/scan':>8} {'ref within 0.5 m':>16}")
    print(f"{row['scans']:>6} {row['ms_median']:>11.3f} {row['ms_p90']:>6.3f} {row['trees_per_scan']:>10.2f} "
          f"{row['reference_per_scan']:>8.2f} {100 * row['reference_within_0.5m']:>15.1f}%")
    if args.json:
        Path(args.json).write_text(json.dumps(row, indent=1) + "\n")


if __name__ == "__main__":
    main()
