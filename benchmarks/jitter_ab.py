"""FB2's Cholesky jitter (slamcore.reference.linalg.chol3) on and off, UTIAS robot 1, side by side.

    python benchmarks/jitter_ab.py --seeds 1-16 [--robot 1] [--jobs 2]

Runs configs/utias.yaml with the jitter of the reference (1e-6 of the trace) and with none (the factor before the
jitter was added), for every seed, and prints the ATE of each and their medians over seeds 1-6 and the rest; and the
median trace of the pose covariances FB2 factors (what the jitter is a fraction of).
"""

from __future__ import annotations

import argparse
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

DATA = os.environ.get("SLAMCORE_DATA", "../shared/datasets")


def one(job: tuple[float, int, int]) -> tuple[float, float]:
    jitter, robot, seed = job
    from slamcore.config import load_config
    from slamcore.reference import linalg, proposal
    from slamcore.run import run

    traces: list[float] = []

    def chol3(S, **kw):
        traces.append(float(np.median(S[0] + S[3] + S[5])))
        return linalg.chol3(S, jitter=jitter)

    proposal.chol3 = chol3
    cfg = load_config("configs/utias.yaml", [f"source.path={DATA}/utias-mrclam/MRCLAM_Dataset6",
                                             f"source.robot={robot}", f"seed={seed}", "output.sinks.plot=false"])
    return run(cfg, progress=False).summary.ate_rmse_m, float(np.median(traces))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1-16")
    ap.add_argument("--robot", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    a, b = (int(x) for x in args.seeds.split("-"))
    seeds = list(range(a, b + 1))
    jobs = [(j, args.robot, s) for j in (1e-6, 0.0) for s in seeds]
    with ProcessPoolExecutor(args.jobs) as ex:
        out = dict(zip(jobs, ex.map(one, jobs), strict=True))
    print(f"{'seed':>5}{'jitter 1e-6 ATE [m]':>22}{'no jitter ATE [m]':>20}")
    for s in seeds:
        print(f"{s:>5}{out[(1e-6, args.robot, s)][0]:>22.3f}{out[(0.0, args.robot, s)][0]:>20.3f}")
    for name, part in (("seeds 1-6", [s for s in seeds if s <= 6]), ("the rest", [s for s in seeds if s > 6])):
        if part:
            med = [np.median([out[(j, args.robot, s)][0] for s in part]) for j in (1e-6, 0.0)]
            print(f"median over {name}: {med[0]:.3f} m with the jitter, {med[1]:.3f} m without")
    tr = np.median([v[1] for v in out.values()])
    print(f"median trace of the pose covariance at FB2: {tr:.3g} (jitter 1e-6 of it: {1e-6 * tr:.2g})")


if __name__ == "__main__":
    main()
