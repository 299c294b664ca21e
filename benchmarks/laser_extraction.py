"""Speed and agreement of the laser adapter's trees extractor on the Victoria Park scans (361 beams).

    python benchmarks/laser_extraction.py [--every 1] [--json FILE]

Times the `trees` extractor on every `--every`-th scan with configs/victoria_park_raw.yaml's settings and prints the
median and 90th percentile per scan, the trees per scan within the sensor's range, and the agreement with the
pre-extracted detections (rfsslam_ascii/measurements.dat) in that range: the share of them with an extracted tree
within 0.5 m, and the share of the extracted trees with none of them within 0.5 m.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
from slamcore_laser.adapter import LaserSensorOptions
from slamcore_laser.trees import TreesOptions, extract

from slamcore.config import load_config
from slamcore.sources import Scan
from slamcore.sources.victoria_park import load_scans

VP = Path(os.environ.get("SLAMCORE_DATA", "../shared/datasets")) / "victoria-park"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--every", type=int, default=1)
    ap.add_argument("--json")
    args = ap.parse_args()
    cfg = load_config("configs/victoria_park_raw.yaml")
    sensor = LaserSensorOptions.model_validate(cfg.sensor.model_dump())
    o = TreesOptions.model_validate(sensor.extractor)
    scans = load_scans(VP / "acfr_ascii/LASER.txt.gz")[::args.every]
    ref = np.loadtxt(VP / "rfsslam_ascii/measurements.dat")
    times, found, hits, total, unmatched = [], 0, 0, 0, 0
    for row in scans:
        scan = Scan(row[0], np.where(row[1:] >= 80, np.inf, row[1:]), 0.0, np.pi)
        t0 = time.perf_counter()
        trees = extract(scan, o)
        times.append(time.perf_counter() - t0)
        trees = trees[trees[:, 0] <= sensor.max_range_m]
        found += len(trees)
        m = ref[np.isclose(ref[:, 0], row[0]) & (ref[:, 1] <= sensor.max_range_m)]
        theirs = np.column_stack([m[:, 1] * np.cos(m[:, 2]), m[:, 1] * np.sin(m[:, 2])])
        mine = np.column_stack([trees[:, 0] * np.cos(trees[:, 1]), trees[:, 0] * np.sin(trees[:, 1])])
        total += len(theirs)
        if len(theirs) and len(mine):
            d = np.linalg.norm(theirs[:, None] - mine[None], axis=2)
            hits += int((d.min(1) <= 0.5).sum())
            unmatched += int((d.min(0) > 0.5).sum())
        else:
            unmatched += len(mine)
    row = {"scans": len(scans), "ms_median": 1e3 * float(np.median(times)),
           "ms_p90": 1e3 * float(np.percentile(times, 90)), "trees_per_scan": found / len(scans),
           "reference_per_scan": total / len(scans), "reference_within_0.5m": hits / max(total, 1),
           "extracted_without_reference": unmatched / max(found, 1), "settings": o.model_dump(),
           "max_range_m": sensor.max_range_m, "machine": platform.processor() or platform.machine(),
           "date": time.strftime("%Y-%m-%d")}
    print(f"{'scans':>6} {'ms/scan med':>11} {'p90':>6} {'trees/scan':>10} {'ref/scan':>8} {'ref within 0.5 m':>16} "
          f"{'extracted without ref':>21}")
    print(f"{row['scans']:>6} {row['ms_median']:>11.3f} {row['ms_p90']:>6.3f} {row['trees_per_scan']:>10.2f} "
          f"{row['reference_per_scan']:>8.2f} {100 * row['reference_within_0.5m']:>15.1f}% "
          f"{100 * row['extracted_without_reference']:>20.1f}%")
    if args.json:
        Path(args.json).write_text(json.dumps(row, indent=1) + "\n")


if __name__ == "__main__":
    main()
