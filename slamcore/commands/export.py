"""`slamcore export`: a run's MCAP as a TUM trajectory (a pose topic; evo reads it) or as a ROS 2 or ROS 1 bag."""

from __future__ import annotations

from argparse import ArgumentParser, Namespace

from slamcore.commands.base import Command
from slamcore.errors import EXIT_OK, ConfigError
from slamcore.record import channels as ch


class Export(Command):
    """`slamcore export`: a run's MCAP as a TUM trajectory (a pose topic; evo reads it) or as a ROS 2 or ROS 1
    bag (`slamcore.ros_export`)."""

    name = "export"
    help = "a slamcore MCAP as a TUM trajectory (evo reads it) or a ROS 2 / ROS 1 bag"

    def add_arguments(self, parser: ArgumentParser) -> None:
        parser.add_argument("log", help="a slamcore MCAP (a run's run.mcap)")
        parser.add_argument("-o", "--out", "--output", dest="output", required=True,
                            help="what to write: a TUM file, a ROS 2 bag's folder (ros2) or a ROS 1 .bag file "
                            "(ros1)")
        parser.add_argument("--format", default="tum", choices=("tum", "ros2", "ros1"),
                            help="tum (default): one pose topic as TUM rows; ros2: a ROS 2 bag (MCAP storage) of "
                            "every topic it converts: /slam/pose, /slam/path, /ground_truth/pose, /tf, /tf_static, "
                            "/slam/landmarks, and a laser run's scans (/laser/scan) and occupancy grid (/map); "
                            "ros1: the same as a ROS 1 bag (both need the [ros] extra)")
        parser.add_argument("--topic", help="--format tum only: the poses to write: /slam/pose "
                            "(the estimate, default), /ground_truth/pose, or any PoseInFrame, PosesInFrame (the last "
                            "pose of each message: /slam/path) or FrameTransform topic (/tf: map -> base_link); "
                            "other topics are refused, naming those the log can export")

    def run(self, args: Namespace) -> int:
        if args.format != "tum":
            if args.topic is not None:
                raise ConfigError(f"--topic {args.topic}: --topic is for --format tum (one pose topic); a bag "
                                  f"({args.format}) holds every topic it converts, so drop --topic")
            from slamcore.ros_export import export_ros

            n = export_ros(args.log, args.output, args.format)
            print(f"{args.output}: a {'ROS 2 bag (MCAP storage)' if args.format == 'ros2' else 'ROS 1 bag'} of "
                  f"{n} messages (evo_traj {'bag2' if args.format == 'ros2' else 'bag'} {args.output} /slam/pose)")
            return EXIT_OK
        from slamcore.record.export import export_tum

        topic = args.topic if args.topic is not None else ch.POSE
        n = export_tum(args.log, args.output, topic)
        print(f"{args.output}: {n} poses of {topic} (TUM: t x y z qx qy qz qw; evo_ape tum GT {args.output})")
        return EXIT_OK
