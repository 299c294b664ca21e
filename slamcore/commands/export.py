"""`slamcore export`: a pose topic of a slamcore MCAP as a TUM trajectory (evo reads it)."""

from __future__ import annotations

from argparse import ArgumentParser, Namespace

from slamcore.commands.base import Command
from slamcore.errors import EXIT_OK


class Export(Command):
    """`slamcore export`: a pose topic of a slamcore MCAP as a TUM trajectory (evo reads it)."""

    name = "export"
    help = "a pose topic of a slamcore MCAP as a TUM trajectory (evo reads it)"

    def add_arguments(self, parser: ArgumentParser) -> None:
        parser.add_argument("log", help="a slamcore MCAP (a run's run.mcap)")
        parser.add_argument("-o", "--out", "--output", dest="output", required=True, help="TUM file to write")
        parser.add_argument("--topic", default="/slam/pose", help="the poses to write: /slam/pose (the estimate, "
                            "default), /ground_truth/pose, or any PoseInFrame, PosesInFrame (the last pose of each "
                            "message: /slam/path) or FrameTransform topic (/tf: map -> base_link); other topics are "
                            "refused, naming those the log can export")

    def run(self, args: Namespace) -> int:
        from slamcore.record.export import export_tum

        n = export_tum(args.log, args.output, args.topic)
        print(f"{args.output}: {n} poses of {args.topic} (TUM: t x y z qx qy qz qw; evo_ape tum GT {args.output})")
        return EXIT_OK
