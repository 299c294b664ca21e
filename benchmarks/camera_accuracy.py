"""Accuracy of the monocular camera runs: the rendered world (configs/sim_camera.yaml), the point world seen as
pixels (configs/sim_camera_points.yaml) and KITTI 06 frames 0-50 (configs/kitti.yaml), several seeds, side by side.

    python benchmarks/camera_accuracy.py --seeds 1,2,3 [--runs sim_camera,kitti06] [--backend numpy]
        [--json FILE] [--jobs 2]

Prints per run the ATE RMSE, dead reckoning's, their ratio, the ATE as a share of the distance travelled, the
share of matches on the landmark's own point (rendered world), and the share of the landmarks seen more than 10
times that lie within 0.2 m of their true point (rendered world).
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
RUNS = {"sim_camera": ("configs/sim_camera.yaml", []),
        "sim_camera_points": ("configs/sim_camera_points.yaml", []),
        "kitti06": ("configs/kitti.yaml", [f"source.path={DATA}/kitti-odometry-snippets/seq06_frames000-050"])}


def one(job: tuple[str, int, str]) -> dict:
    name, seed, backend = job
    config, over = RUNS[name]
    r = run(load_config(config, [*over, f"seed={seed}", "output.sinks.plot=false", f"backends.default={backend}"]),
            progress=False)
    s = r.summary.dump()
    travelled = float(np.sum(np.hypot(*np.diff(r.truth[:, :2], axis=0).T)))
    keys = ("ate_rmse_m", "dead_reckoning_ate_rmse_m", "matches", "matches_correct", "map_well_seen",
            "map_well_seen_within_0.2m", "wall_s")
    return {"run": name, "seed": seed, "backend": backend, "particles": s["particles"], "steps": s["steps"],
            "travelled_m": travelled, **{k: s.get(k) for k in keys}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--runs", default=",".join(RUNS), help="comma-separated: " + ", ".join(RUNS))
    ap.add_argument("--backend", default="numpy", help="backends.default of every run")
    ap.add_argument("--json")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    with ProcessPoolExecutor(args.jobs) as ex:
        rows = list(ex.map(one, [(n, s, args.backend) for n in args.runs.split(",") for s in seeds]))
    print(f"backend: {args.backend}")
    print(f"{'run':<18}{'seed':>5}{'ATE':>8}{'DR':>8}{'ATE/DR':>8}{'ATE/dist':>9}{'matches ok':>11}{'well seen':>10}"
          f"{'<=0.2 m':>8}{'wall':>7}")
    for x in rows:
        ok = "-" if x["matches_correct"] is None else f"{100 * x['matches_correct']:.1f}%"
        near = "-" if x["map_well_seen_within_0.2m"] is None else f"{100 * x['map_well_seen_within_0.2m']:.0f}%"
        ate, dr = x["ate_rmse_m"], x["dead_reckoning_ate_rmse_m"]
        print(f"{x['run']:<18}{x['seed']:>5}{ate:>8.3f}{dr:>8.3f}{ate / dr:>8.3f}{100 * ate / x['travelled_m']:>8.2f}%"
              f"{ok:>11}{x['map_well_seen'] or 0:>10}{near:>8}{x['wall_s']:>7.1f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
