"""Issue 17's targets from saved sweeps (`slamcore sweep` output folders or their sweep.json files).

    python benchmarks/accuracy_targets.py utias runs/utias-report
    python benchmarks/accuracy_targets.py vp runs/vp-report
    python benchmarks/accuracy_targets.py particles runs/gpu-vp [--metric ate_se2_aligned_rmse_m] [--plot F.png]
    python benchmarks/accuracy_targets.py sim runs/sim-nees
    python benchmarks/accuracy_targets.py backends runs/mix-a runs/mix-b runs/mix-c
    ... --seeds 1-10 (a subset of the seeds), --only filter.association.gate_chi2=1000 (one value of a grid key)

Prints markdown tables: medians, quartiles and worst over seeds, and the targets' own figures (UTIAS: the mean over
robots of the per-robot medians, runs above 0.40 m, the unaligned excess over the batch smoother; backends: each
group's median and worst against numpy's; particles: accuracy against particles and wall time, with `--plot` a
figure of accuracy against wall time, one point per particle count, per dataset).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

# GTSAM batch smoother (Levenberg-Marquardt) on UTIAS Dataset 6, unaligned ATE per robot [m] (issue 17's table)
BATCH_ATE = {1: 0.437, 2: 0.193, 3: 0.149, 4: 0.617, 5: 0.396}


def rows_of(paths: list[str]) -> list[dict]:
    rows = []
    for p in paths:
        f = Path(p) / "sweep.json" if Path(p).is_dir() else Path(p)
        if f.exists():
            rows += json.loads(f.read_text())["rows"]
        else:  # a sweep cut short: the rows its finished runs left (job.json)
            rows += [json.loads(j.read_text())["row"] for j in sorted(Path(p).rglob("job.json"))]
    return [r for r in rows if r["status"] == "ok"]


def q(values) -> str:
    a = np.asarray([v for v in values if v is not None], float)
    if not len(a):
        return "- | - | -"
    return f"{np.median(a):.3f} | {np.percentile(a, 25):.3f}-{np.percentile(a, 75):.3f} | {a.max():.3f}"


def utias(rows: list[dict]) -> None:
    print("| robot | seeds | aligned ATE median | quartiles | worst | unaligned median | quartiles | worst | "
          "worst unaligned - batch | map aligned median | rotation median [deg] | largest jump [m] |")
    print("|---:|---:|---:|---|---:|---:|---|---:|---:|---:|---:|---:|")
    med, un_med, over, maps = [], [], 0, []
    for robot in sorted({int(r["source.robot"]) for r in rows}):
        mine = [r for r in rows if int(r["source.robot"]) == robot]
        al = [r["ate_se2_aligned_rmse_m"] for r in mine]
        un = [r["ate_rmse_m"] for r in mine]
        mp = [r["map_se2_aligned_rmse_m"] for r in mine if r["map_se2_aligned_rmse_m"] is not None]
        med.append(np.median(al))
        un_med.append(np.median(un))
        maps.append(np.median(mp))
        over += sum(a > 0.40 for a in al)
        print(f"| {robot} | {len(mine)} | {q(al)} | {q(un)} | {max(un) - BATCH_ATE[robot]:+.3f} | "
              f"{np.median(mp):.3f} | {np.median([r['alignment_rotation_deg'] for r in mine]):+.1f} | "
              f"{max(r['max_jump_m'] for r in mine):.2f} |")
    print(f"\nmean over robots of the per-robot median: aligned ATE {np.mean(med):.3f} m, unaligned "
          f"{np.mean(un_med):.3f} m, aligned map RMSE {np.mean(maps):.3f} m; runs with aligned ATE above 0.40 m: "
          f"{over} of {len(rows)}; worst aligned {max(r['ate_se2_aligned_rmse_m'] for r in rows):.3f} m, unaligned "
          f"{max(r['ate_rmse_m'] for r in rows):.3f} m")


def single(rows: list[dict], metric: str) -> None:
    print(f"| group | seeds | {metric} median | quartiles | worst | unaligned median | largest jump median | worst | "
          "wall median [s] |")
    print("|---|---:|---:|---|---:|---:|---:|---:|---:|")
    for g in dict.fromkeys(r["group"] for r in rows):
        mine = [r for r in rows if r["group"] == g]
        print(f"| {g} | {len(mine)} | {q([r[metric] for r in mine])} | "
              f"{np.median([r['ate_rmse_m'] for r in mine if r['ate_rmse_m'] is not None] or [np.nan]):.3f} | "
              f"{np.median([r['max_jump_m'] for r in mine]):.2f} | {max(r['max_jump_m'] for r in mine):.2f} | "
              f"{np.median([r['wall_s'] for r in mine]):.1f} |")


def particles(rows: list[dict], metric: str, plot: str | None) -> None:
    """Accuracy against particles: one row per (config, particle count); runs over several robots (UTIAS) also give
    the mean over robots of the per-robot median, the figure issue 17's UTIAS target is stated in."""
    print(f"| config | particles | runs | {metric} median | quartiles | worst | unaligned median | "
          "mean over robots of the per-robot median | wall median [s] | quartiles |")
    print("|---|---:|---:|---:|---|---:|---:|---:|---:|---|")
    points: dict[str, list[tuple[int, float, float, float, float]]] = {}
    for cfg in sorted({r["config"] for r in rows}):
        for n in sorted({int(r["filter.particles"]) for r in rows if r["config"] == cfg}):
            mine = [r for r in rows if r["config"] == cfg and int(r["filter.particles"]) == n]
            a = np.array([r[metric] for r in mine], float)
            wall = np.array([r["wall_s"] for r in mine], float)
            robots = sorted({r["source.robot"] for r in mine if r.get("source.robot") is not None})
            per_robot = "-"
            if len(robots) > 1:
                medians = [np.median([r[metric] for r in mine if r["source.robot"] == rb]) for rb in robots]
                per_robot = f"{np.mean(medians):.3f}"
            un = [r["ate_rmse_m"] for r in mine if r.get("ate_rmse_m") is not None]
            print(f"| {cfg} | {n} | {len(mine)} | {q(a)} | {np.median(un) if un else np.nan:.3f} | {per_robot} | "
                  f"{np.median(wall):.1f} | {np.percentile(wall, 25):.1f}-{np.percentile(wall, 75):.1f} |")
            points.setdefault(cfg, []).append((n, np.median(wall), *np.percentile(a, [25, 50, 75])))
    if plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6.5, 4.2))
        for cfg, pts in points.items():
            n, wall, lo, med, hi = (np.array(v) for v in zip(*pts, strict=True))
            ax.errorbar(wall, med, yerr=[med - lo, hi - med], marker="o", capsize=3, label=cfg)
            for ni, wi, mi in zip(n, wall, med, strict=True):
                ax.annotate(f"{ni}", (wi, mi), textcoords="offset points", xytext=(5, 4), fontsize=8)
        ax.set_xscale("log")
        ax.set_xlabel("wall time of a run, median over seeds [s]")
        ax.set_ylabel(f"{metric}: median, quartiles")
        ax.set_title("accuracy against time (labels: particles)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(plot, dpi=120)
        print(f"\nplot: {plot}")


def sim(rows: list[dict]) -> None:
    print("| config | particles | seeds | ATE median | quartiles | worst | aligned median | quartiles | worst | "
          "NEES mean (median over seeds) | NEES median (median over seeds) |")
    print("|---|---:|---:|---:|---|---:|---:|---|---:|---:|---:|")
    medians = {}
    for cfg in sorted({r["config"] for r in rows}):
        for n in sorted({int(r["particles"]) for r in rows if r["config"] == cfg}):
            mine = [r for r in rows if r["config"] == cfg and int(r["particles"]) == n]
            medians[cfg, n] = np.median([r["ate_rmse_m"] for r in mine])
            print(f"| {cfg} | {n} | {len(mine)} | {q([r['ate_rmse_m'] for r in mine])} | "
                  f"{q([r['ate_se2_aligned_rmse_m'] for r in mine])} | "
                  f"{np.median([r['pose_nees_mean'] for r in mine]):.1f} | "
                  f"{np.median([r['pose_nees_median'] for r in mine]):.1f} |")
    for cfg in sorted({c for c, _ in medians}):
        ns = sorted(n for c, n in medians if c == cfg)
        if len(ns) > 1:
            print(f"{cfg}: median ATE at {ns[-1]} / at {ns[0]} particles = "
                  f"{medians[cfg, ns[-1]] / medians[cfg, ns[0]]:.2f}")


def backends(rows: list[dict]) -> None:
    groups = list(dict.fromkeys(r["group"] for r in rows))
    ref = [r["ate_rmse_m"] for r in rows if r.get("backends.default") == "numpy"]
    print("| group | seeds | ATE median | quartiles | worst | median / numpy's | worst / numpy's | aligned median | "
          "quartiles | worst |")
    print("|---|---:|---:|---|---:|---:|---:|---:|---|---:|")
    for g in groups:
        a = [r["ate_rmse_m"] for r in rows if r["group"] == g]
        al = [r["ate_se2_aligned_rmse_m"] for r in rows if r["group"] == g]
        print(f"| {g} | {len(a)} | {q(a)} | {np.median(a) / np.median(ref):.3f} | {max(a) / max(ref):.3f} | "
              f"{q(al)} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("kind", choices=["utias", "vp", "particles", "sim", "backends"])
    ap.add_argument("sweeps", nargs="+")
    ap.add_argument("--metric", default="ate_se2_aligned_rmse_m")
    ap.add_argument("--plot", help="particles: also save accuracy against wall time as this PNG")
    ap.add_argument("--seeds", help="only these seeds (1-10, 1,3,5)")
    ap.add_argument("--only", action="append", default=[], metavar="KEY=VALUE",
                    help="only the runs whose grid key has this value (repeatable)")
    args = ap.parse_args()
    rows = rows_of(args.sweeps)
    for item in args.only:
        key, value = item.split("=", 1)
        rows = [r for r in rows if str(r.get(key)) == value]
    if args.seeds:
        from slamcore.sweep import parse_seeds

        keep = set(parse_seeds(args.seeds))
        rows = [r for r in rows if int(r["seed"]) in keep]
    if args.kind == "utias":
        utias(rows)
    elif args.kind == "vp":
        single(rows, args.metric)
    elif args.kind == "particles":
        particles(rows, args.metric, args.plot)
    elif args.kind == "sim":
        sim(rows)
    else:
        backends(rows)


if __name__ == "__main__":
    main()
