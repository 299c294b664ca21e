"""Whole runs of a backend in lockstep with the reference (`slamcore.conformance.lockstep_run`), one line a seed:
steps, observations, the share of ancestors that differ, the largest relative error of each field, failures.

    python benchmarks/lockstep_runs.py opengl --option mode=fragment --seeds 1,6,9 --steps 1000 [--set KEY=VALUE]
"""

from __future__ import annotations

import argparse

from slamcore.config import load_config
from slamcore.conformance import lockstep_run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("backend")
    ap.add_argument("--config", default="configs/sim.yaml")
    ap.add_argument("--seeds", default="1")
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--option", action="append", default=[], help="KEY=VALUE of the backend's options")
    ap.add_argument("--set", action="append", default=[], help="KEY=VALUE of the config")
    args = ap.parse_args()
    options = dict(o.split("=", 1) for o in args.option)
    for seed in args.seeds.split(","):
        cfg = load_config(args.config, [f"seed={seed}", *args.set])
        r = lockstep_run(cfg, args.backend, args.steps, options=options)
        worst = " ".join(f"{k} {v:.1e}" for k, v in r.worst.items())
        print(f"seed {seed}: {r.steps} steps, {r.observations} observations, ancestors differing {r.flipped:.1e}, "
              f"{len(r.failures)} failures; worst: {worst}" + (f"; first: {r.failures[0]}" if r.failures else ""))


if __name__ == "__main__":
    main()
