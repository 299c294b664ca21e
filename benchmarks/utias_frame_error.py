"""Where the UTIAS error is: per robot, seed 1 of configs/utias.yaml, the map frame's rotation against what the
odometry got wrong before the first sighting, and the longest stretch without sightings.

    python benchmarks/utias_frame_error.py [--seed 1]

Prints per robot: when the first sighting comes, dead reckoning's heading error then, the rotation of the best SE(2)
alignment of the estimate onto Vicon, the ATE without and with that alignment, the longest gap between sightings and
how much dead reckoning's heading error changes over it.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from slamcore.config import load_config
from slamcore.metrics import align_se2, apply_se2
from slamcore.models.motion import wrap_angle
from slamcore.plugins import get_registry
from slamcore.run import run
from slamcore.session import open_source

DATA = os.environ.get("SLAMCORE_DATA", "../shared/datasets")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    print(f"{'robot':>5} {'first [s]':>9} {'DR head err [deg]':>17} {'rotation [deg]':>14} {'ATE':>6} {'aligned':>7} "
          f"{'longest gap [s]':>15} {'DR drift over it [deg]':>22}")
    for robot in range(1, 6):
        cfg = load_config("configs/utias.yaml", [f"source.path={DATA}/utias-mrclam/MRCLAM_Dataset6",
                                                 f"source.robot={robot}", f"seed={args.seed}",
                                                 "output.sinks.plot=false"])
        r = run(cfg, progress=False)
        t, est, gt, dr = r.times, r.estimate, r.truth, r.dead_reckoning
        sightings = open_source(cfg, get_registry()).meas[:, 0]
        sightings = sightings[(sightings >= t[0]) & (sightings <= t[-1])]
        head = np.rad2deg(wrap_angle(dr[:, 2] - gt[:, 2]))
        i0 = int(np.searchsorted(t, sightings[0]))
        T = align_se2(est, gt)
        aligned = float(np.sqrt(np.mean(np.sum((apply_se2(T, est)[:, :2] - gt[:, :2]) ** 2, 1))))
        gaps = np.diff(sightings)
        g = int(np.argmax(gaps))
        a, b = np.searchsorted(t, sightings[g]), np.searchsorted(t, sightings[g + 1])
        print(f"{robot:>5} {sightings[0] - t[0]:>9.1f} {head[i0]:>+17.1f} {np.rad2deg(T[2]):>+14.1f} "
              f"{r.summary.ate_rmse_m:>6.3f} {aligned:>7.3f} {gaps[g]:>15.1f} "
              f"{wrap_angle(np.deg2rad(head[b] - head[a])) * 180 / np.pi:>+22.1f}")


if __name__ == "__main__":
    main()
