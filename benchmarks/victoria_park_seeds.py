"""Victoria Park from the raw laser scans against the pre-extracted trees, seed by seed, side by side.

    python benchmarks/victoria_park_seeds.py --seeds 1,2,3,4,5,6,7,8,9,10 [--jobs 2] [--json FILE] [--set KEY=VALUE]

Runs configs/victoria_park_raw.yaml (trees extracted by slamcore's laser adapter) and configs/victoria_park.yaml
(the detections of rfsslam_ascii/measurements.dat) over the whole run for every seed, with the datasets under
SLAMCORE_DATA (default ../shared/datasets) and the `--set` overrides applied to both, and prints the ATE against
GPS per seed, the medians over the first three seeds (the issue's protocol) and over all of them, and the wall
time per run.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from slamcore.config import load_config
from slamcore.run import run

DATA = os.environ.get("SLAMCORE_DATA", "../shared/datasets")
CONFIGS = {"raw scans": "configs/victoria_park_raw.yaml", "pre-extracted": "configs/victoria_park.yaml"}


def one(job: tuple[str, int, tuple[str, ...]]) -> dict:
    name, seed, sets = job
    cfg = load_config(CONFIGS[name], [f"source.path={DATA}/victoria-park", f"seed={seed}", "output.sinks.plot=false",
                                      *sets])
    s = run(cfg, progress=False).summary.dump()
    return {"run": name, "seed": seed, **{k: s.get(k) for k in ("ate_rmse_m", "dead_reckoning_ate_rmse_m",
                                                                "max_jump_m", "steps", "wall_s")}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--json")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    with ProcessPoolExecutor(args.jobs) as ex:
        rows = list(ex.map(one, [(n, s, tuple(args.set)) for s in seeds for n in CONFIGS]))
    ate = {n: [next(r["ate_rmse_m"] for r in rows if r["run"] == n and r["seed"] == s) for s in seeds]
           for n in CONFIGS}
    print(f"{'seed':>5}" + "".join(f"{n + ' ATE [m]':>24}" for n in CONFIGS))
    for i, s in enumerate(seeds):
        print(f"{s:>5}" + "".join(f"{ate[n][i]:>24.3f}" for n in CONFIGS))
    print(f"{'median of the first 3':<22}" + "".join(f"{np.median(ate[n][:3]):>7.3f}" for n in CONFIGS))
    print(f"{f'median of all {len(seeds)}':<22}" + "".join(f"{np.median(ate[n]):>7.3f}" for n in CONFIGS))
    for n in CONFIGS:
        print(f"{n}: wall per run median {np.median([r['wall_s'] for r in rows if r['run'] == n]):.1f} s "
              f"({args.jobs} runs at a time)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "set": args.set, "date": time.strftime("%Y-%m-%d")}, f, indent=1)


if __name__ == "__main__":
    main()
