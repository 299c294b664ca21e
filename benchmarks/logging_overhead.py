"""What logging to MCAP costs: the benchmark world run with and without run.mcap, side by side.

    python benchmarks/logging_overhead.py --particles 4096 --steps 100 --repeats 3 [--json FILE]

Every particle is logged at every step (output.sinks.mcap.particles_every=1), the map every 10 steps. Prints the median
wall time of each variant and the overhead in percent of the run without logging.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import numpy as np

from slamcore.bench import BENCH_OVERRIDES, machine_description
from slamcore.config import load_config
from slamcore.run import run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=4096)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--compression", default="lz4")
    ap.add_argument("--json")
    args = ap.parse_args()
    base = [*BENCH_OVERRIDES, f"filter.particles={args.particles}", f"source.steps={args.steps}",
            "output.sinks.mcap.particles_every=1", f"output.sinks.mcap.compression={args.compression}"]
    variants = {"no log": ["output.sinks.mcap=false"], "run.mcap, all particles every step": ["output.sinks.mcap=true"]}
    walls: dict[str, list[float]] = {v: [] for v in variants}
    size = 0
    for _ in range(args.repeats):
        for name, extra in variants.items():  # interleaved, so drift hits both alike
            with tempfile.TemporaryDirectory() as out:
                cfg = load_config(None, [*base, *extra])
                t0 = time.perf_counter()
                run(cfg, out, progress=False)
                walls[name].append(time.perf_counter() - t0)
                if name != "no log":
                    size = os.path.getsize(os.path.join(out, "run.mcap"))
    ref = float(np.median(walls["no log"]))
    print(f"{args.particles} particles, {args.steps} steps, median of {args.repeats}; {machine_description()}")
    for name, w in walls.items():
        med = float(np.median(w))
        print(f"{name:<40}{med:8.3f} s   {100 * (med - ref) / ref:+6.1f}%")
    print(f"run.mcap: {size / 1e6:.1f} MB ({args.compression})")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"particles": args.particles, "steps": args.steps, "walls_s": walls, "mcap_bytes": size}, f)


if __name__ == "__main__":
    main()
