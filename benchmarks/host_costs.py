"""Two host costs of a step that grew with the particle count (issue 31), each beside what it replaced, in one
process, alternated:

- the estimate's cluster labels (`slamcore.pose_estimate.clusters`): an image of the occupied cells labelled by
  OpenCV's connected components, against the cell graph (union-find) it replaced, which it still uses beyond
  CLUSTER_IMAGE cells;
- a step's fields (`ParticleSet.begin_step`): made when first asked for, against made every step (begin_step and
  then every step field asked for, which is what begin_step did before).

    python benchmarks/host_costs.py [--particles 4096,1048576] [--repeats 7] [--json FILE]

Prints a table of medians and saves the records.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from slamcore import pose_estimate
from slamcore.bench import print_table
from slamcore.state import STEP_FIELDS, ParticleSet


def timed(fn, repeats: int) -> float:
    secs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        secs.append(time.perf_counter() - t0)
    return statistics.median(secs)


def two_clouds(m: int) -> np.ndarray:
    """Positions of m particles in two clouds 15 m apart (1.5 m std): the estimate's split case."""
    xy = np.random.default_rng(1).normal(0.0, 1.5, (m, 2))
    xy[: m // 2, 0] += 15.0
    return xy


def measure(m: int, repeats: int) -> list[dict]:
    xy = two_clouds(m)
    cells = np.floor(xy / 1.0).astype(np.int64)
    image = timed(lambda: pose_estimate.clusters(xy, 1.0), repeats)
    graph = timed(lambda: pose_estimate._linked_cells(cells), max(1, repeats // 3))
    st = ParticleSet(m, 1)  # a step field's size does not depend on the map's capacity

    def eager() -> None:
        st.begin_step(10)
        for name in STEP_FIELDS:
            st.arrays[name]

    return [{"cost": "cluster labels", "particles": m, "now_s": image, "before_s": graph},
            {"cost": "step fields, 10 observations", "particles": m, "now_s": timed(lambda: st.begin_step(10), repeats),
             "before_s": timed(eager, repeats)}]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", default="4096,1048576")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--json")
    args = ap.parse_args()
    recs = [r for m in args.particles.split(",") for r in measure(int(m), args.repeats)]
    lines = ["Host costs of a step (median seconds of the repeats)",
             f"{'cost':30}{'particles':>10}{'now ms':>10}{'before ms':>11}{'before / now':>14}"]
    for r in recs:
        lines.append(f"{r['cost']:30}{r['particles']:>10}{1e3 * r['now_s']:>10.3f}{1e3 * r['before_s']:>11.3f}"
                     f"{r['before_s'] / max(r['now_s'], 1e-9):>14.0f}")
    print_table(lines, args.json, records=recs)


if __name__ == "__main__":
    main()
