"""Accuracy on real data: UTIAS MRCLAM Dataset 6 robots 1-5 and Victoria Park, several seeds, side by side.

    python benchmarks/real_accuracy.py --seeds 1,2,3 [--json FILE] [--jobs 2]

Runs configs/utias.yaml (each robot) and configs/victoria_park.yaml (the whole run) with the datasets under
SLAMCORE_DATA (default ../shared/datasets) and prints per run and per robot the medians that docs/accuracy.md
quotes: ATE RMSE, ATE RMSE after SE(2) alignment (UTIAS), dead-reckoning ATE RMSE, map RMSE (UTIAS), the
largest one-step jump, wall time.
"""

from __future__ import annotations

import argparse
import json
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from slamcore.config import load_config
from slamcore.run import run

DATA = os.environ.get("SLAMCORE_DATA", "../shared/datasets")


def one(job: tuple[str, int, int]) -> dict:
    dataset, robot, seed = job
    if dataset == "utias":
        over = [f"source.path={DATA}/utias-mrclam/MRCLAM_Dataset6", f"source.robot={robot}"]
        config = "configs/utias.yaml"
    else:
        over = [f"source.path={DATA}/victoria-park"]
        config = "configs/victoria_park.yaml"
    cfg = load_config(config, [*over, f"seed={seed}", "output.sinks.plot=false"])
    s = run(cfg, progress=False).summary.dump()
    return {"dataset": dataset, "robot": robot, "seed": seed, "particles": s["particles"], "steps": s["steps"],
            **{k: s.get(k) for k in ("ate_rmse_m", "ate_se2_aligned_rmse_m", "dead_reckoning_ate_rmse_m",
                                     "map_rmse_m", "map_landmarks",
                                     "max_jump_m", "wall_s")}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    jobs = [("utias", r, s) for r in range(1, 6) for s in seeds] + [("victoria_park", 0, s) for s in seeds]
    with ProcessPoolExecutor(args.jobs) as ex:
        rows = list(ex.map(one, jobs))
    print(f"{'run':<16}{'seeds':>6}{'ATE med':>9}{'ATE max':>9}{'aligned':>9}{'DR med':>9}{'map med':>9}"
          f"{'jump max':>10}{'wall':>7}")
    for key in [("utias", r) for r in range(1, 6)] + [("victoria_park", 0)]:
        rs = [x for x in rows if (x["dataset"], x["robot"]) == key]
        name = f"UTIAS robot {key[1]}" if key[0] == "utias" else "Victoria Park"

        def med(k, rs=rs):
            v = [x[k] for x in rs if x[k] is not None]
            return float(np.median(v)) if v else float("nan")

        print(f"{name:<16}{len(rs):>6}{med('ate_rmse_m'):>9.3f}{max(x['ate_rmse_m'] for x in rs):>9.3f}"
              f"{med('ate_se2_aligned_rmse_m'):>9.3f}"
              f"{med('dead_reckoning_ate_rmse_m'):>9.3f}{med('map_rmse_m'):>9.3f}"
              f"{max((x['max_jump_m'] or 0) for x in rs):>10.2f}{med('wall_s'):>7.1f}")
    ut = [np.median([x["ate_rmse_m"] for x in rows if x["dataset"] == "utias" and x["robot"] == r])
          for r in range(1, 6)]
    print(f"UTIAS mean over robots of the per-robot median ATE: {np.mean(ut):.3f} m")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
