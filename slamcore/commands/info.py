"""`slamcore info`: topics, message counts, time span and the recorded config of an MCAP; of a ROS bag (a `.bag`
file or a ROS 2 bag folder), its topics, types and counts and a config that runs it."""

from __future__ import annotations

from argparse import ArgumentParser, Namespace
from collections.abc import Callable
from pathlib import Path

from slamcore.commands.base import Command, print_json
from slamcore.errors import EXIT_OK, ConfigError


class Info(Command):
    """`slamcore info`: topics, message counts, time span and the recorded config of an MCAP; of a ROS bag (a `.bag`
file or a ROS 2 bag folder), its topics, types and counts and a config that runs it."""

    name = "info"
    help = "topics, message counts, time span and the recorded config of an MCAP (of a ROS bag: a config that runs it)"

    def add_arguments(self, parser: ArgumentParser) -> None:
        parser.add_argument("file", help="an MCAP file, or a ROS bag (a .bag file or a ROS 2 bag folder)")
        parser.add_argument("--no-config", action="store_true", help="do not print the recorded config")
        parser.add_argument("--json", action="store_true", help="print it all as JSON")
        parser.add_argument("--config-only", action="store_true", help="print only the config (of a ROS bag: one "
                            "that runs it, to save as a file: slamcore info BAG --config-only > bag.yaml)")
        parser.add_argument("--verify", action="store_true", help="also say what was checked: info always reads the "
                            "whole file (every chunk's CRC, the data section's CRC and the digest of the recorded "
                            "config; exit 2 at the first damage)")

    def run(self, args: Namespace) -> int:
        from slamcore.record.integrity import verify
        from slamcore.record.reader import info

        path = Path(args.file)
        if not path.exists() and not path.is_symlink():
            raise ConfigError(f"{path}: cannot read (No such file or directory); check the path of an MCAP log or a "
                              "ROS bag")
        if path.is_dir() or path.suffix == ".bag":
            return self.bag(args)
        if path.suffix == ".db3" or ros2_mcap(path):  # a file inside a ROS 2 bag: the bag is its folder
            if (path.parent / "metadata.yaml").is_file():
                args.file = str(path.parent)
                return self.bag(args)
            raise ConfigError(f"{path}: a ROS 2 bag's {'sqlite3' if path.suffix == '.db3' else 'MCAP'} storage "
                              "without its metadata.yaml beside it; write it with `ros2 bag reindex "
                              f"{path.parent}`, then give the folder")
        d = info(args.file)
        checked = verify(args.file)  # always: a damaged chunk is one line and exit 2, never a listing with exit 0
        if args.verify:
            d["verify"] = checked
        s = None
        if d["summary"]:  # the run's summary.json as the log recorded it: a damaged one is one line
            from slamcore.readback import parse_json, summary_dict

            where = f"{args.file}: the recorded summary"
            s = summary_dict(parse_json(d["summary"], where, "the log is damaged"), where)
        if args.config_only:  # the recorded config as it is: `slamcore run` takes it back
            if not d["config"]:
                raise ConfigError(f"{args.file}: the log records no config")
            print(d["config"].rstrip())
            return EXIT_OK
        if args.json:
            print_json(d)
            return EXIT_OK
        listing(d, "", lambda t: f"{t['schema']} ({t['encoding']})")
        print(f"metadata: {', '.join(d['metadata']) or 'none'}")
        if s is not None:
            ate = f", ATE {s['ate_rmse_m']:.3f} m" if s.get("ate_rmse_m") is not None else ""
            print(f"summary: {s.get('steps')} steps, {s.get('particles')} particles, seed {s.get('seed')}{ate}")
        if args.verify:
            v = d["verify"]
            crc = "the chunk and data-section CRCs" if v["data_crc"] else "the chunk CRCs (no data-section CRC)"
            dig = "the digest of the recorded config matches" if v["digest"] else "no digest (an older log)"
            print(f"verified: {v['messages']} messages in {v['chunks']} chunks; {crc} match; {dig}")
        if d["config"] and not args.no_config:
            print("recorded config:")
            for line in d["config"].rstrip().splitlines():
                print(f"  {line}")
        return EXIT_OK

    def bag(self, args: Namespace) -> int:
        """A ROS bag's topics, types and counts, and a config that runs it."""
        import yaml

        from slamcore.sources.rosbag import bag_info

        d = bag_info(args.file)
        if args.config_only:
            if d["config"] is None:
                raise ConfigError(f"{args.file}: {no_odometry(d['topics'])}")
            print(yaml.safe_dump(d["config"], sort_keys=False).rstrip())
            return EXIT_OK
        if args.json:
            print_json(d)
            return EXIT_OK
        listing(d, "a ROS bag, ", lambda t: t["type"])
        if d["config"] is None:
            print(no_odometry(d["topics"]))
        elif not args.no_config:
            print("a config that runs it (save it, then slamcore run FILE):")
            print(yaml.safe_dump(d["config"], sort_keys=False).rstrip())
        return EXIT_OK


def ros2_mcap(path: Path) -> bool:
    """Whether `path` is an MCAP file a ROS 2 bag wrote (profile ros2, or its channels CDR), not a slamcore log."""
    try:
        from mcap.reader import make_reader

        from slamcore.inputs import open_input

        with open_input(path, "an MCAP log") as f:  # never blocks on a FIFO (refused: the reader's to say)
            if f.read(8) != b"\x89MCAP0\r\n":
                return False
            f.seek(0)
            reader = make_reader(f)
            if reader.get_header().profile == "ros2":
                return True
            summary = reader.get_summary()
            return summary is not None and any(c.message_encoding == "cdr" for c in summary.channels.values())
    except Exception:  # a damaged or unreadable file is the MCAP reader's to say
        return False


def listing(d: dict, kind: str, what: Callable[[dict], str]) -> None:
    """A log's or a bag's first lines: its path, message count and time span, then a line a topic (its count and
    `what` it holds)."""
    span = "" if d["start_s"] is None else f", {d['start_s']:.3f} s to {d['end_s']:.3f} s " \
        f"({d['end_s'] - d['start_s']:.3f} s)"
    print(f"{d['path']}: {kind}{d['messages']} messages{span}")
    width = max((len(t["topic"]) for t in d["topics"]), default=5) + 2
    for t in d["topics"]:
        print(f"  {t['topic']:<{width}}{t['messages']:>8}  {what(t)}")


def no_odometry(topics: list[dict]) -> str:
    """What a bag without an odometry topic lacks, naming the topics that look like one (odom or twist in the
    name) and their types."""
    near = [f"{t['topic']} is {t['type']}" for t in topics if any(w in t["topic"].lower() for w in ("odom", "twist"))]
    return ("no nav_msgs/msg/Odometry or geometry_msgs/msg/TwistStamped topic"
            + (f" ({'; '.join(near)})" if near else "") + ": source.kind: rosbag needs one")
