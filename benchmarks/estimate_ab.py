"""The estimators side by side on the same particles: each run is made once, and every step the weighted mean
of all particles, the dominant cluster's mean and the best particle's pose come from the same particle set (the
estimate does not feed back into the filter, so the runs are the same; only the answer differs), and so do the
continuous answers (`filter.estimate_follow`, `slamcore.pose_estimate.BoundedFollow`) of the mean and the cluster
at each bound of `--follow` (metres a step; `--follow-deg` the heading's): `cluster~1` is the cluster followed
within 1 m a step, what `--set filter.estimate_follow=true` gives.

    python benchmarks/estimate_ab.py configs/victoria_park.yaml --seeds 1-10 [--set key=value ...] [--jobs 2]
        [--follow 0.5,1,2] [--follow-deg 10]

Prints per seed and estimator the aligned ATE (with `--relations FILE`, the relations metric's translational mean
too) and the largest jump (the estimate's one-step excess over dead reckoning), the medians and worst over seeds,
and for each followed answer the hypothesis changes (events) a run; `--json FILE` saves the rows.
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from slamcore import metrics

RAW = ("mean", "cluster", "best")
FOLLOWED = ("mean", "cluster")  # the raw estimates whose continuous answers are scored too


def estimators(follow: list[float]) -> list[str]:
    """The estimators' names: the raw ones, then each of FOLLOWED at each bound (`cluster~1`)."""
    return [*RAW, *(f"{e}~{m:g}" for m in follow for e in FOLLOWED)]


def one(job: tuple[str, int, list[str], list[float], float, str | None]) -> dict:
    from slamcore.config import load_config
    from slamcore.evaluate import reference_accuracy
    from slamcore.pose_estimate import BoundedFollow, dominant_cluster, weighted_mean_pose
    from slamcore.run import run_session
    from slamcore.session import Session
    from slamcore.sinks import Sink

    config, seed, overrides, follow, follow_deg, relations = job
    rel = metrics.read_relations(relations) if relations else None
    cfg = load_config(config, [*overrides, f"seed={seed}", "output.sinks.plot=false", "output.sinks.mcap=false"])
    names = estimators(follow)
    tracks: dict[str, list[np.ndarray]] = {e: [] for e in names}
    followers = {f"{e}~{m:g}": (e, BoundedFollow(m, np.radians(follow_deg))) for m in follow for e in FOLLOWED}
    events = dict.fromkeys(followers, 0)

    class Both(Sink):
        name = "estimate_ab"

        def on_step(self, record) -> None:
            f = record.particles.fetch("pose", "log_weight")
            tracks["mean"].append(weighted_mean_pose(f["pose"], f["log_weight"]))
            tracks["cluster"].append(dominant_cluster(f["pose"], f["log_weight"], cfg.filter.estimate_link_m).pose)
            tracks["best"].append(f["pose"][int(np.argmax(f["log_weight"]))].copy())
            moved = cfg.motion.displacement(record.inputs.controls)
            for name, (e, follower) in followers.items():
                pose, jump = follower.follow(tracks[e][-1], *moved)
                tracks[name].append(pose)
                events[name] += jump is not None

    session = Session(cfg)
    try:
        result = run_session(session, [Both(cfg, None)])
    finally:
        session.close()
    src = session.source
    row = {"config": config, "seed": seed}
    for e in names:
        est = np.array(tracks[e])
        row[f"{e}_jump_m"] = metrics.max_jump(est, result.dead_reckoning)
        if e in events:
            row[f"{e}_events"] = events[e]
        if result.truth is not None:
            row[f"{e}_aligned_m"] = metrics.ate_rmse(metrics.apply_se2(metrics.align_se2(est, result.truth), est),
                                                     result.truth)
        elif src.reference() is not None:
            found, _, _ = reference_accuracy(result.times, est, result.dead_reckoning, src.reference(), True,
                                             src.reference_point)
            row[f"{e}_aligned_m"] = found.get("ate_se2_aligned_rmse_m", float("nan"))
        if rel is not None:
            row[f"{e}_relations_m"] = float(np.mean(metrics.relations_errors(result.times, est, rel)[0]))
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("configs", nargs="+")
    ap.add_argument("--seeds", default="1-10")
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--follow", default="0.5,1,2", help="the followed answers' bounds, metres a step")
    ap.add_argument("--follow-deg", type=float, default=10.0, help="their heading bound, degrees a step")
    ap.add_argument("--relations", help="a .relations file: score each estimator's translational relations mean too "
                    "(ACES: $SLAMCORE_DATA/radish-raw/aces.relations)")
    ap.add_argument("--json")
    args = ap.parse_args()
    from slamcore.sweep import parse_seeds

    follow = [float(m) for m in args.follow.split(",") if m]
    names = estimators(follow)
    jobs = [(c, s, args.set, follow, args.follow_deg, args.relations)
            for c in args.configs for s in parse_seeds(args.seeds)]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(one, jobs))
    print("| config | seed | " + " | ".join(f"{e} aligned [m] | {e} jump [m]" for e in names) + " |")
    print("|---|---:|" + "---:|---:|" * len(names))
    for r in rows:
        print(f"| {r['config']} | {r['seed']} | " + " | ".join(
            f"{r.get(f'{e}_aligned_m', float('nan')):.3f} | {r[f'{e}_jump_m']:.2f}" for e in names) + " |")
    for c in args.configs:
        mine = [r for r in rows if r["config"] == c]
        for e in names:
            a = [r.get(f"{e}_aligned_m", np.nan) for r in mine]
            j = [r[f"{e}_jump_m"] for r in mine]
            q = np.percentile(a, [25, 75])
            rm = [r[f"{e}_relations_m"] for r in mine if f"{e}_relations_m" in r]
            ev = f"; relations mean, median {np.median(rm):.3f} worst {np.max(rm):.3f}" if rm else ""
            ev += f"; events median {np.median([r[f'{e}_events'] for r in mine]):g}" if f"{e}_events" in mine[0] else ""
            print(f"{c} {e}: aligned median {np.median(a):.3f} ({q[0]:.3f}-{q[1]:.3f}) worst {np.max(a):.3f}; "
                  f"jump median {np.median(j):.2f} worst {np.max(j):.2f}{ev} ({len(mine)} seeds)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
