"""What the end of a run moves (issue 31 item 2): the final read before the backends close, as a run does it now
(`slamcore.run.FINAL`: every particle's pose and log weight, and the best particle's map) against the whole final
particle set (`keep=PERSISTENT`, what every run read back before), side by side in one process, alternating.

    python benchmarks/end_fetch.py [--backend opencl] [--particles 65536,262144] [--steps 5] [--repeats 3]
        [--json FILE]

Each cell runs the bench's simulator world (`slamcore.bench`'s base config, no sinks) for `--steps` steps and times
the run's last two reads (`Scheduler.keep_final`: the fields kept whole, then the best particle's rows), counted
under `readback`. Prints a table (median of the repeats) and saves the records.
"""

from __future__ import annotations

import argparse
import statistics

from slamcore.bench import bench_config, print_table
from slamcore.plugins import get_registry
from slamcore.run import FINAL, run_session
from slamcore.session import Session
from slamcore.state import PERSISTENT


def end_read(backend: str, particles: int, steps: int, keep: tuple[str, ...]) -> tuple[float, int]:
    """The seconds and bytes of a run's end read, keeping `keep` of every particle."""
    registry = get_registry()
    session = Session(bench_config({}, backend, particles, steps, registry, "step"), registry)
    try:
        result = run_session(session, [], keep)
    finally:
        session.close()
    st = result.stats["readback"]
    return sum(st.transfer_s[-2:]), sum(st.transfer_bytes[-2:])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backend", default="opencl")
    ap.add_argument("--particles", default="65536,262144")
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", help="write the records here")
    args = ap.parse_args()
    recs = []
    for m in [int(x) for x in args.particles.split(",")]:
        got: dict[str, list[tuple[float, int]]] = {"FINAL": [], "PERSISTENT": []}
        for _ in range(args.repeats):
            for name, keep in (("PERSISTENT", PERSISTENT), ("FINAL", FINAL)):
                got[name].append(end_read(args.backend, m, args.steps, keep))
        for name, rows in got.items():
            recs.append({"backend": args.backend, "particles": m, "keep": name,
                         "median_s": statistics.median(r[0] for r in rows), "bytes": rows[0][1],
                         "all_s": [r[0] for r in rows]})
    lines = [f"The end of a run's read ({args.backend}, {args.steps} steps, median of {args.repeats})",
             f"{'particles':>10} {'keep':>11} {'MB':>10} {'ms':>10}"]
    for r in recs:
        lines.append(f"{r['particles']:>10} {r['keep']:>11} {r['bytes'] / 1e6:>10.2f} {1e3 * r['median_s']:>10.2f}")
    print_table(lines, args.json, records=recs)


if __name__ == "__main__":
    main()
