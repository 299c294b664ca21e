"""Each seed's ATE against dead reckoning's, from a `slamcore sweep` folder (its sweep.json): per group, a row a
seed (unaligned ATE, SE(2)-aligned ATE, dead reckoning's, their ratio), then median [quartiles] / worst of each
column and the seeds on which the filter is not better than dead reckoning.

    python benchmarks/camera_vs_dead_reckoning.py runs/SWEEP [> benchmarks/results/....txt]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

COLUMNS = (("ATE", "ate_rmse_m"), ("aligned", "ate_se2_aligned_rmse_m"), ("DR", "dead_reckoning_ate_rmse_m"))


def spread(values: list[float]) -> str:
    """median [q1, q3] / worst."""
    q1, q2, q3 = np.percentile(values, [25, 50, 75])
    return f"{q2:.3f} [{q1:.3f}, {q3:.3f}] / {max(values):.3f}"


def table(rows: list[dict]) -> list[str]:
    """The lines of one group's table: a row a seed, then the spread of each column and the seeds not beaten."""
    rows = sorted(rows, key=lambda r: r["seed"])
    out = [f"{'seed':>5}{'ATE':>8}{'aligned':>9}{'DR':>8}{'ATE/DR':>8}"]
    for r in rows:
        ate, aligned, dr = (r[k] for _, k in COLUMNS)
        out.append(f"{r['seed']:>5}{ate:>8.3f}{aligned:>9.3f}{dr:>8.3f}{ate / dr:>8.3f}")
    for name, key in COLUMNS:
        out.append(f"{name:<8} median [q1, q3] / worst: {spread([r[key] for r in rows])}")
    out.append(f"ATE/DR   median [q1, q3] / worst: {spread([r['ate_rmse_m'] / r[COLUMNS[2][1]] for r in rows])}")
    worse = [r["seed"] for r in rows if r["ate_rmse_m"] >= r["dead_reckoning_ate_rmse_m"]]
    out.append(f"not better than dead reckoning: {len(worse)} of {len(rows)} seeds {worse}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep", type=Path, help="a slamcore sweep folder (with sweep.json)")
    args = ap.parse_args()
    rows = [r for r in json.loads((args.sweep / "sweep.json").read_text())["rows"] if r.get("status") == "ok"]
    for group in dict.fromkeys(r["group"] for r in rows):
        print(f"## {group}")
        print("\n".join(table([r for r in rows if r["group"] == group])))
        print()


if __name__ == "__main__":
    main()
