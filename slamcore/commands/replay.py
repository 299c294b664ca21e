"""`slamcore replay`: re-run SLAM from the inputs recorded in a slamcore MCAP."""

from __future__ import annotations

from argparse import ArgumentParser, Namespace

from slamcore.commands.base import Command
from slamcore.commands.run import check_live, check_out, live_overrides, positional, print_summary, run_options
from slamcore.errors import EXIT_INTERRUPTED, EXIT_OK, ConfigError


class Replay(Command):
    """`slamcore replay`: re-run SLAM from the inputs recorded in a slamcore MCAP."""

    name = "replay"
    help = "re-run SLAM from the inputs recorded in a slamcore MCAP"

    def add_arguments(self, parser: ArgumentParser) -> None:
        parser.add_argument("log", nargs="?", help="run.mcap of a run, or an imported dataset")
        parser.add_argument("--config", help="run with this config instead of the recorded one")
        run_options(parser)

    def run(self, args: Namespace) -> int:
        from slamcore.config import apply_override, load_raw, parse_config
        from slamcore.record.reader import read_log
        from slamcore.run import run

        args.log = positional(args, "log", "a run's run.mcap or an imported dataset")
        check_out(args.out)
        log = read_log(args.log)
        if args.config:
            data = load_raw(args.config)
        elif log.config_yaml:
            data = log.replay_config()  # the recording machine's forced worker count is not carried over
        else:
            raise ConfigError(f"{args.log}: records no config (an import?); pass --config CONFIG.yaml")
        data["source"] = {"kind": "mcap", "path": str(args.log)}
        for assignment in args.set + live_overrides(args):
            apply_override(data, assignment)
        cfg = parse_config(data, args.config or f"{args.log} (recorded config)")
        check_live(cfg, args)
        result = run(cfg, args.out, progress=args.progress)
        print_summary(result, cfg, args.out, args.json)
        return EXIT_INTERRUPTED if result.interrupted else EXIT_OK
