"""`slamcore sweep`: many runs as one command: configs x --grid values x seeds, with tables."""

from __future__ import annotations

from argparse import ArgumentParser, Namespace
from pathlib import Path

from slamcore.commands.base import Command
from slamcore.errors import EXIT_OK, EXIT_RUNTIME, ConfigError


class Sweep(Command):
    """`slamcore sweep`: many runs as one command: configs x --grid values x seeds, with tables."""

    name = "sweep"
    help = "many runs as one command: configs x --grid values x seeds, with tables"

    def add_arguments(self, parser: ArgumentParser) -> None:
        parser.add_argument("configs", nargs="+", help="YAML configs")
        parser.add_argument("--seeds", default="1-10", help="seeds: 1-10, 1,3,5 or 1-3,7 (default 1-10)")
        parser.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2",
                            help="a key and its values; several --grid give their cartesian product")
        parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                            help="override a key in every run")
        parser.add_argument("-o", "--out", required=True, help="folder of the sweep: one folder a run, sweep.csv, "
                            "sweep.json")
        parser.add_argument("--jobs", type=int, default=2, help="local processes (default 2)")
        parser.add_argument("--ray", metavar="ADDRESS", help="run on Ray: auto (a local instance) or a cluster's "
                            "address")
        parser.add_argument("--metric", action="append", metavar="KEY", help="summary keys to tabulate (default: "
                            "aligned and unaligned ATE, aligned map RMSE, largest jump, wall time); the first is "
                            "box-plotted")
        parser.add_argument("--over", type=float, help="count the runs whose first metric exceeds this")
        parser.add_argument("--keep-logs", action="store_true",
                            help="keep each run's run.mcap, trajectory.png and a laser run's map.pgm")

    def run(self, args: Namespace) -> int:
        from slamcore import sweep

        if args.jobs < 1:
            raise ConfigError(f"sweep: --jobs must be at least 1, got {args.jobs}")
        out = Path(args.out)
        jobs = sweep.plan(args.configs, sweep.parse_seeds(args.seeds), sweep.parse_grid(args.grid), args.set, out,
                          args.keep_logs)
        execute = sweep.ray_executor(args.ray) if args.ray else sweep.local_executor(args.jobs)
        metrics = args.metric or list(sweep.DEFAULT_METRICS)
        rows, table = sweep.sweep(jobs, out, execute, metrics, args.over)
        print(table)
        failed = [r for r in rows if r["status"] != "ok"]
        written = [n for n in ("sweep.csv", "sweep.json", "sweep.md", "sweep.png") if (out / n).exists()]
        print(f"{len(rows) - len(failed)} of {len(rows)} runs ok; {', '.join(written)} in {out}/")
        for r in failed:
            print(f"failed: {r['group']} seed {r['seed']}: {r['error']}")
        return EXIT_RUNTIME if failed else EXIT_OK
