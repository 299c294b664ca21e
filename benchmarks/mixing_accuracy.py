"""Whole simulator runs with one block swapped to another backend, against the all-numpy run on the same seed.

    python benchmarks/mixing_accuracy.py --backend opencl --seeds 1,2,3 [--particles N] [--json FILE]

`--backend` takes a bench column name too (`opengl-fragment`: backend opengl in mode fragment).

For every block: the block on `--backend` with the rest on numpy, and the converse; then every block on it. Prints
the ATE of each run, its ratio to the all-numpy run's, and the first step at which the estimate left the all-numpy
estimate by more than 1 mm (float32 against float64: a near-tie in FB5's cumulative weights, or in an association,
goes the other way, and from then on the runs are different draws of the same filter).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from slamcore.bench import variant
from slamcore.blocks import BLOCK_NAMES
from slamcore.config import load_config
from slamcore.plugins import get_registry
from slamcore.run import run


def one(seed: int, assignment: dict[str, str], particles: int | None = None, extra: tuple[str, ...] = ()):
    sets = [f"seed={seed}", "output.sinks.plot=false", "output.sinks.mcap=false", *extra]
    sets += [f"filter.particles={particles}"] if particles else []
    sets += [f"backends.{b}={name}" for b, name in assignment.items()]
    res = run(load_config("configs/sim.yaml", sets), progress=False)
    return res.summary.ate_rmse_m, res.estimate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backend", default="opencl")
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--particles", type=int, help="override configs/sim.yaml's 100")
    ap.add_argument("--json")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    b, mode = variant(args.backend, get_registry())
    extra = (f"backends.options.{b}.mode={mode}",) if mode else ()
    variants = {"all numpy": {}}
    for block in BLOCK_NAMES:
        variants[f"{block} on {b}"] = {block: b}
        variants[f"all but {block} on {b}"] = {x: b for x in BLOCK_NAMES if x != block}
    variants[f"all on {b}"] = {x: b for x in BLOCK_NAMES}
    rows = []
    for seed in seeds:
        ref_ate, ref_est = one(seed, {}, args.particles)
        for name, assignment in variants.items():
            ate, est = (ref_ate, ref_est) if not assignment else one(seed, assignment, args.particles, extra)
            d = np.hypot(*(est[:, :2] - ref_est[:, :2]).T)
            apart = np.nonzero(d > 1e-3)[0]
            rows.append({"seed": seed, "variant": name, "ate_rmse_m": ate, "ratio": ate / ref_ate,
                         "first_step_apart": int(apart[0]) if len(apart) else None})
    print(f"{'variant':<26}" + "".join(f"{'seed ' + str(s) + ' ATE / ratio / apart':>32}" for s in seeds))
    for name in variants:
        cells = [r for r in rows if r["variant"] == name]
        print(f"{name:<26}" + "".join(
            f"{r['ate_rmse_m']:>13.3f} {r['ratio']:>8.2f} {str(r['first_step_apart']):>9}" for r in cells))
    ratios = [r["ratio"] for r in rows if r["variant"] != "all numpy"]
    within = np.mean([abs(x - 1) <= 0.05 for x in ratios])
    print(f"ratios within 5% of the all-numpy ATE: {100 * within:.0f}% of {len(ratios)} runs; "
          f"median |ratio - 1| {np.median(np.abs(np.array(ratios) - 1)):.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"backend": args.backend, "rows": rows, "date": time.strftime("%Y-%m-%d")}, f, indent=1)


if __name__ == "__main__":
    main()
