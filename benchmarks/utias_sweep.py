"""One seed of configs/utias.yaml on all five UTIAS robots with extra `--set`-style overrides: a tuning aid.

    python benchmarks/utias_sweep.py measurement.sigma_bearing_deg=5 [more key=value ...] [--seed N]

Prints per robot the ATE RMSE and the largest position error, and the mean ATE over the robots.
"""

from __future__ import annotations

import argparse
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from slamcore.config import load_config
from slamcore.run import run

DATA = os.environ.get("SLAMCORE_DATA", "../shared/datasets")


def one(job):
    robot, seed, overrides = job
    cfg = load_config("configs/utias.yaml", [f"source.path={DATA}/utias-mrclam/MRCLAM_Dataset6",
                                             f"source.robot={robot}", f"seed={seed}", "output.plot=false",
                                             *overrides])
    r = run(cfg, progress=False)
    err = np.hypot(*(r.estimate[:, :2] - r.truth[:, :2]).T)
    return robot, r.summary["ate_rmse_m"], float(err.max())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("overrides", nargs="*")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    with ProcessPoolExecutor(2) as ex:
        res = list(ex.map(one, [(r, args.seed, args.overrides) for r in range(1, 6)]))
    print(" ".join(f"r{r}: {a:.3f} (max {m:.2f})" for r, a, m in res),
          f"| mean {np.mean([a for _, a, _ in res]):.3f}", args.overrides)


if __name__ == "__main__":
    main()
