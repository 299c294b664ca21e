"""configs/utias.yaml on all five UTIAS robots and some seeds, with extra `--set`-style overrides: a tuning aid.

    python benchmarks/utias_sweep.py measurement.sigma_bearing_deg=5 [more key=value ...] [--seeds 1,2,3]

Prints per robot the median over seeds of the ATE RMSE, the worst seed's ATE and the median map RMSE, and the
means over the robots of the medians (ATE, map, and ATE after SE(2) alignment).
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
                                             f"source.robot={robot}", f"seed={seed}", "output.sinks.plot=false",
                                             *overrides])
    r = run(cfg, progress=False)
    s = r.summary.dump()
    return robot, s["ate_rmse_m"], s.get("map_rmse_m", float("nan")), s["ate_se2_aligned_rmse_m"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("overrides", nargs="*")
    ap.add_argument("--seeds", default="1", help="comma-separated seeds")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    jobs = [(r, s, args.overrides) for r in range(1, 6) for s in seeds]
    with ProcessPoolExecutor(2) as ex:
        res = list(ex.map(one, jobs))
    ate = {r: [x[1] for x in res if x[0] == r] for r in range(1, 6)}
    lm = {r: [x[2] for x in res if x[0] == r] for r in range(1, 6)}
    aligned = {r: [x[3] for x in res if x[0] == r] for r in range(1, 6)}
    print(" ".join(f"r{r}: {np.median(ate[r]):.3f}/{max(ate[r]):.2f}/{np.median(lm[r]):.2f}" for r in ate),
          f"| mean ATE {np.mean([np.median(a) for a in ate.values()]):.3f}"
          f" map {np.mean([np.median(m) for m in lm.values()]):.3f}"
          f" aligned {np.mean([np.median(m) for m in aligned.values()]):.3f}", args.overrides)


if __name__ == "__main__":
    main()
