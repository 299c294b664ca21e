"""The estimators side by side on the same particles: each run is made once, and every step the weighted mean
of all particles, the dominant cluster's mean and the best particle's pose come from the same particle set (the
estimate does not feed back into the filter, so the runs are the same; only the answer differs).

    python benchmarks/estimate_ab.py configs/victoria_park.yaml --seeds 1-10 [--set key=value ...] [--jobs 2]

Prints per seed and estimator the aligned ATE and the largest jump (the estimate's one-step excess over dead
reckoning), and the medians and worst over seeds; `--json FILE` saves the rows.
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor

import numpy as np

ESTIMATORS = ("mean", "cluster", "best")


def one(job: tuple[str, int, list[str]]) -> dict:
    from slamcore import metrics
    from slamcore.config import load_config
    from slamcore.pose_estimate import dominant_cluster, weighted_mean_pose
    from slamcore.run import run_session
    from slamcore.session import Session
    from slamcore.sinks import Sink

    config, seed, overrides = job
    cfg = load_config(config, [*overrides, f"seed={seed}", "output.sinks.plot=false", "output.sinks.mcap=false"])
    tracks: dict[str, list[np.ndarray]] = {e: [] for e in ESTIMATORS}

    class Both(Sink):
        name = "estimate_ab"

        def on_step(self, record) -> None:
            f = record.particles.fetch("pose", "log_weight")
            tracks["mean"].append(weighted_mean_pose(f["pose"], f["log_weight"]))
            tracks["cluster"].append(dominant_cluster(f["pose"], f["log_weight"], cfg.filter.estimate_link_m).pose)
            tracks["best"].append(f["pose"][int(np.argmax(f["log_weight"]))].copy())

    session = Session(cfg)
    try:
        result = run_session(session, [Both(cfg, None)])
    finally:
        session.close()
    src = session.source
    row = {"config": config, "seed": seed}
    for e in ESTIMATORS:
        est = np.array(tracks[e])
        row[f"{e}_jump_m"] = metrics.max_jump(est, result.dead_reckoning)
        if result.truth is not None:
            row[f"{e}_aligned_m"] = metrics.ate_rmse(metrics.apply_se2(metrics.align_se2(est, result.truth), est),
                                                     result.truth)
        elif src.reference() is not None:
            err, _ = metrics.reference_errors(result.times, metrics.body_point(est, src.reference_point),
                                              *src.reference(), True)
            row[f"{e}_aligned_m"] = float(np.sqrt(np.mean(np.sum(err**2, 1))))
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("configs", nargs="+")
    ap.add_argument("--seeds", default="1-10")
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json")
    args = ap.parse_args()
    from slamcore.sweep import parse_seeds

    jobs = [(c, s, args.set) for c in args.configs for s in parse_seeds(args.seeds)]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(one, jobs))
    print("| config | seed | " + " | ".join(f"{e} aligned [m] | {e} jump [m]" for e in ESTIMATORS) + " |")
    print("|---|---:|" + "---:|---:|" * len(ESTIMATORS))
    for r in rows:
        print(f"| {r['config']} | {r['seed']} | " + " | ".join(
            f"{r.get(f'{e}_aligned_m', float('nan')):.3f} | {r[f'{e}_jump_m']:.2f}" for e in ESTIMATORS) + " |")
    for c in args.configs:
        mine = [r for r in rows if r["config"] == c]
        for e in ESTIMATORS:
            a = [r.get(f"{e}_aligned_m", np.nan) for r in mine]
            j = [r[f"{e}_jump_m"] for r in mine]
            print(f"{c} {e}: aligned median {np.median(a):.3f} worst {np.max(a):.3f}; "
                  f"jump median {np.median(j):.2f} worst {np.max(j):.2f} ({len(mine)} seeds)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
