"""Side by side: `slamcore bench` of two installs, alternated round by round on one machine, so that both see the
same load. Prints each (backend, particles) cell's median Total over the rounds for both, their ratio and the
rounds' spread, and saves every round's records as JSON. A side is a checkout with its own virtual environment
(DIR/.venv/bin/slamcore) or a command that runs slamcore (`"env PYTHONPATH=/tmp/a python3 -m slamcore.cli"`);
each runs in a scratch folder, so that neither imports the other's sources.

    python benchmarks/ab_commits.py --before ../before --after . --rounds 2 \
        --backends numpy,opencl,opengl-compute --particles 1024,4096 --out benchmarks/results/ab.json
    python benchmarks/ab_commits.py --pool A.json             # a saved run's tables again
    python benchmarks/ab_commits.py --pool A.json B.json      # the rounds of saved runs, paired and pooled

The paired ratio of a round (after / before within the round, both seeing that round's load) is the statistic
to read on a noisy machine; `--pool` prints its median and quartiles over every round of the files given.
`--sync step --figure host` compares the host's own time a step under `backends.sync: step` (the bench's wall
minus the kernels' time, over the steps, in us) instead of Total; `--figure wall` the wall time.
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import tempfile
from pathlib import Path

import numpy as np


def command(side: str) -> list[str]:
    """The command that runs one side's slamcore."""
    tree = Path(side)
    return [str((tree / ".venv" / "bin" / "slamcore").resolve())] if tree.is_dir() else shlex.split(side)


def bench(side: str, backends: str, particles: str, steps: int, sync: str = "block") -> list[dict]:
    with tempfile.TemporaryDirectory() as scratch:
        out = Path(scratch) / "records.json"
        cmd = [*command(side), "bench", "--backends", backends, "--particles", particles, "--steps", str(steps),
               "--sync", sync, "--json", str(out)]
        subprocess.run(cmd, cwd=scratch, check=True, capture_output=True, text=True)
        return json.loads(out.read_text())


def figures(records: list[dict], figure: str) -> dict[tuple[str, int], float]:
    """Each (backend, particles) cell's figure in one round's records: a block's median ms ("total", "wall"), or
    "host", the host's own us a step (wall - device, over the steps)."""
    by = {(r["backend"], r["particles"], r["block"]): r for r in records}
    out = {}
    for (backend, m, block), r in by.items():
        if figure == "host" and block == "wall" and (backend, m, "device") in by:
            out[(backend, m)] = 1e3 * (r["median_ms"] - by[(backend, m, "device")]["median_ms"]) / r["steps"]
        elif block == figure:
            out[(backend, m)] = r["median_ms"]
    return out


def paired(runs: list[dict], figure: str = "total") -> dict[tuple[str, int], list[float]]:
    """Each cell's after / before figure of every round of the runs (one saved file's rounds each)."""
    out: dict[tuple[str, int], list[float]] = {}
    for run in runs:
        for before, after in zip(run["before"], run["after"], strict=False):
            b = figures(before, run.get("figure", figure))
            for key, v in figures(after, run.get("figure", figure)).items():
                if key in b:
                    out.setdefault(key, []).append(v / b[key])
    return out


def print_paired(runs: list[dict]) -> None:
    print("paired after / before a round: median [quartiles] (range), rounds")
    for (backend, particles), ratios in paired(runs).items():
        q1, q2, q3 = np.percentile(ratios, [25, 50, 75])
        print(f"{backend:<16}{particles:>10}{q2:>8.3f} [{q1:.3f}-{q3:.3f}] ({min(ratios):.2f}-{max(ratios):.2f})"
              f"{len(ratios):>4}")


def report(runs: dict, steps: int) -> None:
    """Each cell's median figure over the rounds for both sides, their ratio and the rounds' range, then the
    paired ratios."""
    figure = runs.get("figure", "total")

    def totals(side: str) -> dict[tuple[str, int], list[float]]:
        cells: dict[tuple[str, int], list[float]] = {}
        for records in runs[side]:
            for key, v in figures(records, figure).items():
                cells.setdefault(key, []).append(v)
        return cells

    before, after = totals("before"), totals("after")
    rounds = len(runs["before"])
    what = {"host": "host us a step", "wall": f"wall ms for {steps} steps"}.get(figure, f"Total ms for {steps} steps")
    print(f"{what} (backends.sync: {runs.get('sync', 'block')}), median over {rounds} alternated rounds (each the "
          "median of 3 runs); the rounds' range in brackets")
    print(f"{'backend':<16}{'particles':>10}{'before':>26}{'after':>26}{'after/before':>14}")
    for key, b in before.items():
        a = after[key]

        def cell(v: list[float]) -> str:
            return f"{np.median(v):.2f} [{min(v):.0f}-{max(v):.0f}]"

        print(f"{key[0]:<16}{key[1]:>10}{cell(b):>26}{cell(a):>26}{np.median(a) / np.median(b):>14.3f}")
    print_paired([runs])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pool", nargs="+", type=Path, metavar="JSON", help="pool the rounds of saved runs, run nothing")
    ap.add_argument("--before", help="a checkout with .venv/, or a command running slamcore")
    ap.add_argument("--after", help="the same for the other side")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--backends", default="numpy,opencl,opengl-compute")
    ap.add_argument("--particles", default="1024,4096")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--sync", default="block", choices=["block", "step"], help="backends.sync of the benches")
    ap.add_argument("--figure", default="total", choices=["total", "wall", "host"],
                    help="what to compare: Total, the wall time, or the host's us a step (wall - device)")
    args = ap.parse_args()
    if args.pool:
        saved = [json.loads(f.read_text()) for f in args.pool]
        if len(saved) == 1:
            report(saved[0], args.steps)
        else:
            print_paired(saved)
        return
    if not (args.before and args.after and args.out):
        ap.error("--before, --after and --out are needed unless --pool")
    runs: dict = {"before": [], "after": [], "sync": args.sync, "figure": args.figure}
    for _ in range(args.rounds):
        for side in ("before", "after"):
            runs[side].append(bench(getattr(args, side), args.backends, args.particles, args.steps, args.sync))
        args.out.write_text(json.dumps(runs, indent=1) + "\n")  # every round kept, should a later one not end

    report(runs, args.steps)
    print(f"records: {args.out}")


if __name__ == "__main__":
    main()
