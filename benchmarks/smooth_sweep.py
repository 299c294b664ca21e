"""`slamcore smooth` on every run of a sweep, and the filter's figures against the smoothed ones per group.

    slamcore sweep CONFIG --seeds 1-10 [--grid ...] --keep-logs --out runs/S    # keeps run.mcap
    python benchmarks/smooth_sweep.py runs/S [--jobs 4] [--relations radish-raw/aces.relations] [--set K=V]
        [--json FILE]

Each run folder (`S/<group>/seed-<N>/`, docs/architecture.md "Sweeps") holding run.mcap is smoothed (skipped when
it already was with the same --set, unless --force); per group the table gives the median [quartiles] and worst of
the filter's and the smoothed ATE, aligned and unaligned, and of the smoothed map's aligned RMSE. With --relations
(ACES, which has no ground-truth trajectory) the mean translational and rotational relation errors (Kuemmerle et
al. 2009, benchmarks/relations_accuracy.py) of trajectory.tum and trajectory_smoothed.tum are added. A run that cannot
be smoothed is a row with its one error line.
"""

from __future__ import annotations

import argparse
import json
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from slamcore.errors import SlamcoreError
from slamcore.smooth import smooth_run

METRICS = ("filter_ate_se2_aligned_rmse_m", "ate_se2_aligned_rmse_m", "filter_ate_rmse_m", "ate_rmse_m",
           "map_se2_aligned_rmse_m")
RELATIONS = ("filter_rel_trans_m", "rel_trans_m", "filter_rel_rot_deg", "rel_rot_deg")


def run_dirs(sweep: Path) -> list[Path]:
    """The sweep's run folders that kept their log (`--keep-logs`), in order."""
    return sorted(p.parent for p in sweep.glob("*/seed-*/run.mcap"))


def one(job: tuple[Path, str | None, bool, tuple[str, ...]]) -> dict:
    """Smooth one run folder (unless done with the same overrides and not `force`); its row."""
    run_dir, relations, force, overrides = job
    row = {"group": run_dir.parent.name, "seed": int(run_dir.name.split("-", 1)[1]), "run": str(run_dir)}
    try:
        summary = json.loads((run_dir / "summary.json").read_text())
        block = summary.get("smoothed")
        if force or block is None or block.get("overrides", []) != list(overrides) \
                or (relations and "relations" not in block) or not (run_dir / "trajectory_smoothed.tum").is_file():
            block = smooth_run(run_dir, overrides, relations)
        row.update({k: v for k, v in block.items() if not isinstance(v, dict | list)})
        row.update({f"filter_{k}": v for k, v in block["filter"].items()})
    except (SlamcoreError, OSError, ValueError, KeyError) as exc:
        row["error"] = f"{type(exc).__name__}: {exc}"
    return row


def spread(values: list[float]) -> str:
    v = np.array([x for x in values if x is not None], float)
    if not len(v):
        return "n/a"
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return f"{med:.3f} [{q1:.3f}-{q3:.3f}] worst {v.max():.3f}"


def table(rows: list[dict], metrics: tuple[str, ...]) -> str:
    """Per group and metric: median [quartiles] worst, over the runs that were smoothed."""
    lines = []
    for group in sorted({r["group"] for r in rows}):
        done = [r for r in rows if r["group"] == group and "error" not in r]
        failed = sum(1 for r in rows if r["group"] == group and "error" in r)
        lines.append(f"{group}: {len(done)} runs" + (f", {failed} failed" if failed else ""))
        for m in metrics:
            lines.append(f"  {m:32s} {spread([r.get(m) for r in done])}")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep", type=Path, help="a `slamcore sweep --keep-logs` output folder")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--relations", help="a relations file (ACES: $SLAMCORE_DATA/radish-raw/aces.relations)")
    ap.add_argument("--force", action="store_true", help="smooth again runs already smoothed")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="`slamcore smooth --set`: the smoother's models changed from the recorded config")
    ap.add_argument("--json", help="write the rows and the table here")
    args = ap.parse_args()
    dirs = run_dirs(args.sweep)
    if not dirs:
        raise SystemExit(f"{args.sweep}: no run folder with run.mcap (run the sweep with --keep-logs)")
    relations = None if args.relations is None else os.path.expandvars(args.relations)
    with ProcessPoolExecutor(args.jobs) as ex:
        rows = list(ex.map(one, [(d, relations, args.force, tuple(args.set)) for d in dirs]))
    for r in rows:
        if "error" in r:
            print(f"{r['run']}: {r['error']}")
    text = table(rows, METRICS + (RELATIONS if relations else ()))
    print(text)
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "table": text}, indent=1) + "\n")


if __name__ == "__main__":
    main()
