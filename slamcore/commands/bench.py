"""`slamcore bench`: per-block times in the layout of the paper's Table 1."""

from __future__ import annotations

import json
from argparse import ArgumentParser, Namespace

from slamcore.commands.arguments import csv_ints, csv_list, positive_int
from slamcore.commands.base import Command
from slamcore.errors import EXIT_OK, ConfigError


class Bench(Command):
    """`slamcore bench`: per-block times in the layout of the paper's Table 1."""

    name = "bench"
    help = "per-block times in the layout of the paper's Table 1"

    def add_arguments(self, parser: ArgumentParser) -> None:
        parser.add_argument("--backends", type=csv_list, default=["numpy"], help="comma-separated backends to time "
                            "(numpy)")
        parser.add_argument("--particles", type=csv_ints, default=[16, 256, 1024, 4096],
                            help="comma-separated particle counts (16,256,1024,4096)")
        parser.add_argument("--steps", type=positive_int, default=100, help="steps a repeat (100)")
        parser.add_argument("--repeats", type=positive_int, default=3, help="repeats of each cell; the table gives "
                            "medians (3)")
        parser.add_argument("--sync", choices=["block", "step"], default="block", help="backends.sync: block (each "
                            "block finished and timed whole, Table 1) or step (finished once a step; device backends "
                            "add their own kernel time and the host's share)")
        parser.add_argument("--config", help="base YAML config (default: the built-in simulator)")
        parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                            help="override a key of the base config (repeatable)")
        parser.add_argument("--json", help="write the records to this file")
        parser.add_argument("--plot", help="write the paper's Figures 2-5 (time, speedup, CPP against particles) to "
                            "this PNG")
        parser.add_argument("--baseline", help="the backend speedups are measured against (default: the first that is "
                            "a CPU baseline, such as cpu_mp, else the first)")
        parser.add_argument("--from-json", action="append", default=[], metavar="FILE",
                            help="plot these saved records instead of running (repeatable)")

    def run(self, args: Namespace) -> int:
        from slamcore.bench import bench, cpu_clock_hz, default_baseline, format_table, records
        from slamcore.config import apply_override, load_raw
        from slamcore.outdir import BENCH_JSON, PNG, check_output_file, write_output

        inputs = [*args.from_json, args.config]
        if args.json:  # refused before the benchmark runs, not after
            check_output_file(args.json, BENCH_JSON, inputs, "--json")
        if args.plot:
            check_output_file(args.plot, PNG, [*inputs, args.json], "--plot")
        if args.from_json:  # plot saved records, run nothing; damaged records are one line (slamcore.readback)
            from slamcore.readback import bench_records

            recs = bench_records(args.from_json)
        else:
            base = load_raw(args.config)
            for assignment in args.set:
                apply_override(base, assignment)
            cells = bench(args.backends, args.particles, args.steps, args.repeats, base, sync=args.sync)
            baseline = args.baseline or default_baseline(args.backends)
            print(format_table(cells, args.repeats, baseline if len(args.backends) > 1 else None))
            recs = records(cells)
            if args.json:
                write_output(args.json, BENCH_JSON, json.dumps(recs, indent=1) + "\n", inputs, "--json")
                print(f"records written to {args.json}")
        if args.plot:
            from slamcore.plot import plot_bench

            names = {r["backend"] for r in recs}
            baseline = args.baseline or default_baseline(list(dict.fromkeys(r["backend"] for r in recs)))
            if baseline not in names:
                raise ConfigError(f"--baseline {baseline}: no records of that backend")
            plot_bench(args.plot, recs, baseline, cpu_clock_hz()[0], [*inputs, args.json])
            print(f"plot written to {args.plot}")
        return EXIT_OK
