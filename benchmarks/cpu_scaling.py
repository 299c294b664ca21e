"""How much two (or n) processes gain on this machine, whatever the backend: a reference block (FB3, the heaviest,
by default) on M particles in one process, against M / n particles in each of n processes at once.

    python benchmarks/cpu_scaling.py [--block FB3] [--particles 4096] [--processes 2] [--json FILE]

The ratio is the ceiling on cpu_mp's speedup over numpy here: cpu_mp runs exactly these kernels on shards, plus
its messages. Prints the median time of 20 calls in each setting.
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from slamcore.backend import FilterSpec
from slamcore.blocks import StepInputs
from slamcore.conformance import make_cases
from slamcore.reference import kernel
from slamcore.state import ParticleSet


def timed(M: int, block: str = "FB3", repeats: int = 20) -> float:
    """Median seconds of `block` on M particles: the conformance suite's random case, tiled to M particles."""
    case = make_cases(0)[0]
    src = case.after_assoc
    reps = -(-M // src.M)
    arrays = {n: np.concatenate([a] * reps)[:M] for n, a in src.arrays.items()}
    spec = FilterSpec(**{**case.spec.__dict__, "particles": M})
    inputs: StepInputs = case.inputs
    times = []
    for _ in range(repeats):
        st = ParticleSet.view({n: a.copy() for n, a in arrays.items()}, {**src.dims, "M": M})
        t0 = time.perf_counter()
        kernel(spec, block)(spec, st, inputs)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--block", default="FB3", help="FB1, association, FB2, FB3 or FB4")
    ap.add_argument("--particles", type=int, default=4096)
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--json")
    args = ap.parse_args()
    M, n, block = args.particles, args.processes, args.block
    with ProcessPoolExecutor(1) as ex:
        one = ex.submit(timed, M, block).result()
    with ProcessPoolExecutor(n) as ex:
        shards = list(ex.map(timed, [M // n] * n, [block] * n))
    par = max(shards)
    print(f"{block} on {M} particles in 1 process: {1e3 * one:.2f} ms; on {M // n} in each of {n} at once: "
          f"{1e3 * par:.2f} ms (slowest); speedup ceiling {one / par:.2f}x")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"block": block, "particles": M, "processes": n, "one_ms": 1e3 * one,
                       "shards_ms": [1e3 * s for s in shards], "ceiling": one / par}, f, indent=1)


if __name__ == "__main__":
    main()
