"""Side by side: `slamcore bench` of two checkouts (each with its own virtual environment), alternated round by
round on one machine, so that both see the same load. Prints each (backend, particles) cell's median Total over
the rounds for both and their ratio, and saves every round's records as JSON.

    python benchmarks/ab_commits.py --before ../before --after . --rounds 2 \
        --backends numpy,opencl,opengl-compute --particles 1024,4096 --out benchmarks/results/ab.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
from pathlib import Path

import numpy as np


def bench(tree: Path, backends: str, particles: str, steps: int) -> list[dict]:
    with tempfile.NamedTemporaryFile(suffix=".json") as f:
        cmd = [str(tree / ".venv" / "bin" / "slamcore"), "bench", "--backends", backends, "--particles", particles,
               "--steps", str(steps), "--json", f.name]
        subprocess.run(cmd, cwd=tree, check=True, capture_output=True, text=True)
        return json.loads(Path(f.name).read_text())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", type=Path, required=True)
    ap.add_argument("--after", type=Path, required=True)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--backends", default="numpy,opencl,opengl-compute")
    ap.add_argument("--particles", default="1024,4096")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    runs: dict[str, list[list[dict]]] = {"before": [], "after": []}
    for _ in range(args.rounds):
        for side in ("before", "after"):
            runs[side].append(bench(getattr(args, side).resolve(), args.backends, args.particles, args.steps))
    args.out.write_text(json.dumps(runs, indent=1) + "\n")

    def totals(side: str) -> dict[tuple[str, int], float]:
        cells: dict[tuple[str, int], list[float]] = {}
        for records in runs[side]:
            for r in records:
                if r["block"] == "total":
                    cells.setdefault((r["backend"], r["particles"]), []).append(r["median_ms"])
        return {k: float(np.median(v)) for k, v in cells.items()}

    before, after = totals("before"), totals("after")
    print(f"Total ms for {args.steps} steps, median over {args.rounds} alternated rounds (each the median of 3 runs)")
    print(f"{'backend':<16}{'particles':>10}{'before':>12}{'after':>12}{'after/before':>14}")
    for key in before:
        print(f"{key[0]:<16}{key[1]:>10}{before[key]:>12.2f}{after[key]:>12.2f}{after[key] / before[key]:>14.3f}")
    print(f"records: {args.out}")


if __name__ == "__main__":
    main()
