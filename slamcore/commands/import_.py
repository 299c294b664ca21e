"""`slamcore import`: convert a dataset folder into a slamcore MCAP."""

from __future__ import annotations

from argparse import ArgumentParser, Namespace

from slamcore.commands.base import Command
from slamcore.errors import EXIT_OK


class Import(Command):
    """`slamcore import`: convert a dataset folder into a slamcore MCAP."""

    name = "import"
    help = "convert a dataset folder into a slamcore MCAP"

    def add_arguments(self, parser: ArgumentParser) -> None:
        parser.add_argument("kind", help="source kind (any source.kind: utias, victoria-park, kitti, carmen, "
                            "rosbag, sim-camera, ...)")
        parser.add_argument("path", help="the dataset: a folder, a log file or a ROS bag")
        parser.add_argument("-o", "--out", "--output", dest="output", required=True, help="MCAP file to write")
        parser.add_argument("--robot", type=int, help="robot number (UTIAS)")
        parser.add_argument("--config", help="config whose source and model sections describe the data")
        parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                            help="override a config key (value read as YAML; repeatable)")

    def run(self, args: Namespace) -> int:
        from slamcore.config import load_config
        from slamcore.record.importer import import_source

        overrides = [f"source.kind={args.kind.replace('-', '_')}", f"source.path={args.path}", *args.set]
        if args.robot is not None:
            overrides.append(f"source.robot={args.robot}")
        cfg = load_config(args.config, overrides)
        n = import_source(cfg, args.output)
        print(f"{args.output}: {n} steps from {args.kind} {args.path}")
        if args.config is None:
            print("imported with the default config's step grouping; to replay the run of a config, import with "
                  "--config CONFIG (then `slamcore replay` uses it)")
        return EXIT_OK
