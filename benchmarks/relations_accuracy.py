"""The relations metric (Kuemmerle et al. 2009) on ACES from the raw CARMEN log, several seeds.

    python benchmarks/relations_accuracy.py --seeds 1,2,3 [--config configs/aces.yaml] [--jobs 1] [--json FILE]

Runs the config (with output.best_path) for every seed with the datasets under SLAMCORE_DATA (default
../shared/datasets), and prints the mean and standard deviation of the translational and rotational relation
errors over radish-raw/aces.relations for the weighted-mean estimate (trajectory.tum), the best particle's path
(best_path.tum) and dead reckoning, split into relations under 5 s apart and the rest (loop closures).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from slamcore.config import load_config
from slamcore.metrics import read_relations, read_tum, relations_errors
from slamcore.run import run

DATA = Path(os.environ.get("SLAMCORE_DATA", "../shared/datasets"))
SHORT_S = 5.0


def one(job: tuple[str, int]) -> list[dict]:
    config, seed = job
    rel = read_relations(DATA / "radish-raw" / "aces.relations")
    with tempfile.TemporaryDirectory() as out:
        cfg = load_config(config, [f"source.path={DATA}/radish-raw/aces.clf.bz2", f"seed={seed}",
                                   "output.sinks.plot=false", "output.sinks.mcap=false", "output.best_path=true"])
        s = run(cfg, out, progress=False).summary.dump()
        rows = []
        for name in ("trajectory", "best_path", "dead_reckoning"):
            t, poses = read_tum(Path(out) / f"{name}.tum")
            trans, rot = relations_errors(t, poses, rel)
            inside = rel[(rel[:, 0] >= t[0]) & (rel[:, 1] <= t[-1])]
            short = inside[:, 1] - inside[:, 0] < SHORT_S
            rows.append({"seed": seed, "trajectory": name, "relations": len(trans),
                         "trans_mean_m": float(trans.mean()), "trans_std_m": float(trans.std()),
                         "rot_mean_deg": float(np.rad2deg(rot).mean()), "rot_std_deg": float(np.rad2deg(rot).std()),
                         "short_trans_mean_m": float(trans[short].mean()),
                         "long_trans_mean_m": float(trans[~short].mean()), "wall_s": s["wall_s"]})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--config", default="configs/aces.yaml")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--json")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    with ProcessPoolExecutor(args.jobs) as ex:
        rows = [r for rs in ex.map(one, [(args.config, s) for s in seeds]) for r in rs]
    print(f"{'seed':>4} {'trajectory':<15}{'trans mean':>11}{'std':>8}{'rot mean':>10}{'std':>8}"
          f"{'< 5 s':>8}{'>= 5 s':>9}")
    for r in rows:
        print(f"{r['seed']:>4} {r['trajectory']:<15}{r['trans_mean_m']:>11.4f}{r['trans_std_m']:>8.4f}"
              f"{r['rot_mean_deg']:>10.3f}{r['rot_std_deg']:>8.3f}{r['short_trans_mean_m']:>8.4f}"
              f"{r['long_trans_mean_m']:>9.3f}")
    for name in ("trajectory", "best_path", "dead_reckoning"):
        v = [r["trans_mean_m"] for r in rows if r["trajectory"] == name]
        print(f"median over seeds, {name}: translational mean {np.median(v):.4f} m")
    rel = read_relations(DATA / "radish-raw" / "aces.relations")
    span = rel[:, 1] - rel[:, 0]
    print(f"relations: {rows[0]['relations']}; {int((span < SHORT_S).sum())} under {SHORT_S:g} s apart, the longest "
          f"{span.max():.0f} s")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"config": args.config, "rows": rows, "date": time.strftime("%Y-%m-%d")}, f, indent=1)


if __name__ == "__main__":
    main()
