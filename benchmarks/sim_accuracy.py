"""Accuracy on the built-in simulator: ATE of FastSLAM 2.0 against dead reckoning over several seeds.

    python benchmarks/sim_accuracy.py --seeds 1,2,3,4,5 [--json FILE] [--set key=value ...]

Prints one row per configuration (known ids, unknown ids with maximum-likelihood association) with the
median and range over seeds; docs/accuracy.md quotes its output.
"""

from __future__ import annotations

import argparse
import datetime
import json
import platform

import numpy as np

from slamcore.config import load_config
from slamcore.run import run

VARIANTS = {
    "known ids": [],
    "unknown ids (ML)": ["source.hide_ids=true", "filter.association.method=ml"],
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="configs/sim.yaml")
    ap.add_argument("--seeds", default="1,2,3,4,5")
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--json")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    records = []
    print(f"{args.config}, seeds {args.seeds}, {datetime.date.today()}, {platform.node()}")
    print(f"{'variant':<20}{'particles':>10}{'ATE median [m]':>16}{'ATE range [m]':>18}{'DR median [m]':>15}"
          f"{'ATE/DR':>8}")
    for name, extra in VARIANTS.items():
        ate, dr = [], []
        for seed in seeds:
            cfg = load_config(args.config, [*extra, *args.set, f"seed={seed}", "output.sinks.plot=false"])
            s = run(cfg, progress=False).summary.dump()
            ate.append(s["ate_rmse_m"])
            dr.append(s["dead_reckoning_ate_rmse_m"])
            records.append({"variant": name, "seed": seed, "particles": s["particles"], "steps": s["steps"],
                            "ate_rmse_m": s["ate_rmse_m"], "dead_reckoning_ate_rmse_m": s["dead_reckoning_ate_rmse_m"]})
        ratio = np.median(np.array(ate) / np.array(dr))
        print(f"{name:<20}{cfg.filter.particles:>10}{np.median(ate):>16.3f}{f'{min(ate):.3f}-{max(ate):.3f}':>18}"
              f"{np.median(dr):>15.3f}{ratio:>8.3f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(records, f, indent=1)


if __name__ == "__main__":
    main()
