"""The occupancy grid's threads (`slamcore.sinks.grid.GRID_THREADS`) side by side: Victoria Park's first `--steps`
scans drawn from its dead-reckoning path with 1 thread and with the default, alternated, CPU and wall seconds.

    python benchmarks/grid_threads.py [--steps 3000] [--repeats 3] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from slamcore.config import load_config
from slamcore.models.motion import integrate
from slamcore.session import Session
from slamcore.sinks import grid
from slamcore.sources.base import LASER


def scans_and_poses(steps: int) -> tuple[list, np.ndarray]:
    """The log's first `steps` steps' scans and their sensor poses along the integrated odometry."""
    cfg = load_config("configs/victoria_park.yaml", ["filter.particles=16", f"steps={steps}"])
    session = Session(cfg)
    scans, times, path, pose = [], [], [], np.zeros(3)
    try:
        for _, step in session.steps():
            pose = integrate(pose, *cfg.motion.displacement(step.controls))
            times.append(step.t)
            path.append(pose)
            scans += step.raw.get(LASER) or []
    finally:
        session.close()
    return scans, grid.sensor_poses(scans, np.array(times), np.array(path))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json")
    a = ap.parse_args()
    scans, poses = scans_and_poses(a.steps)
    default, rec = grid.GRID_THREADS, {"scans": len(scans), "cores": os.cpu_count(), "runs": []}
    for _ in range(a.repeats):
        for threads in (1, default):
            grid.GRID_THREADS = threads
            t, c = time.perf_counter(), time.process_time()
            g = grid.occupancy_grid(scans, poses)
            rec["runs"].append({"threads": threads, "wall_s": time.perf_counter() - t, "cpu_s": time.process_time() - c,
                                "cells": int(g.log_odds.size)})
    print(f"occupancy grid of {len(scans)} scans, {os.cpu_count()} cores (median of {a.repeats}):")
    for threads in (1, default):
        runs = [r for r in rec["runs"] if r["threads"] == threads]
        print(f"  {threads} thread(s): wall {np.median([r['wall_s'] for r in runs]):.2f} s, "
              f"cpu {np.median([r['cpu_s'] for r in runs]):.2f} s")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rec, f, indent=1)


if __name__ == "__main__":
    main()
