"""ROS 1 and ROS 2 bags (`source.kind: rosbag`, `source.path` = a ROS 1 `.bag` file or a ROS 2 bag folder, sqlite3
or MCAP storage), read with the optional `rosbags` package (`pip install 'slamcore[ros]'`).

A step per message on `source.odometry`: nav_msgs/msg/Odometry, whose controls are the unicycle readings (v, w, dt)
of the poses' increments since the previous step (as the CARMEN source derives them), or
geometry_msgs/msg/TwistStamped, whose speed and turn rate hold from one message to the next. The step's raw data are
the sensor_msgs/msg/LaserScan messages on `source.scan` stamped since the previous step (`Step.raw["laser"]`, with
their intensities where present; a range outside [range_min, range_max] or not finite is no return), for the laser
sensor. Times are the messages' header stamps. The laser's mount (x, y, yaw on `base_frame`) is `laser_mount`
where given, else the chain of transforms on /tf_static (then /tf) from `base_frame` to the scans' frame_id.
A bag's faults are one line each (exit 2): a missing topic, a type this source does not read, a frame with no
transform, time going backwards.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import Field

from slamcore.errors import ConfigError
from slamcore.hookspecs import hookimpl
from slamcore.inputs import dropped, input_path, ordered_times
from slamcore.sources.base import LASER, Scan, Source, SourceOptions, Step, pose_controls

ODOMETRY = "nav_msgs/msg/Odometry"
TWIST = "geometry_msgs/msg/TwistStamped"
LASER_SCAN = "sensor_msgs/msg/LaserScan"
TF_TOPICS = ("/tf_static", "/tf")


def open_bag(path: Path) -> Any:
    """An opened-to-be `rosbags.highlevel.AnyReader` of the bag (ROS 1 or ROS 2; standard types from Humble where
    the bag carries no definitions), or one line saying how to install rosbags."""
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise ConfigError("reading ROS bags needs the rosbags package: pip install 'slamcore[ros]'") from None
    try:
        return AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
    except Exception as exc:  # rosbags' errors differ by format and version: each is a bag it cannot open
        raise ConfigError(f"{path}: not a readable ROS bag ({exc})") from None


def stamp(msg: Any) -> float:
    """A message's header stamp [s], the nearest double to its exact sec + nanosec."""
    return (int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)) / 1_000_000_000


def yaw(q: Any) -> float:
    """The heading of a quaternion (rotation about z)."""
    return float(np.arctan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z)))


def compose(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    """Planar pose b (in a's frame) in a's parent frame."""
    c, s = np.cos(a[2]), np.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], float(np.arctan2(np.sin(a[2] + b[2]),
                                                                                     np.cos(a[2] + b[2]))))


class Bag:
    """A bag's topics and messages, read once, with one line for each fault."""

    def __init__(self, path: Path):
        self.path = path
        self.reader = open_bag(path)

    def __enter__(self) -> Bag:
        try:
            self.reader.open()
        except Exception as exc:
            raise ConfigError(f"{self.path}: not a readable ROS bag ({exc})") from None
        self.types = {c.topic: c.msgtype for c in self.reader.connections}
        return self

    def __exit__(self, *exc: object) -> None:
        self.reader.close()

    def topic(self, topic: str, option: str, types: tuple[str, ...]) -> str:
        """The type of `topic`, which must be in the bag and of one of `types`."""
        if topic not in self.types:
            have = ", ".join(f"{t} ({m})" for t, m in sorted(self.types.items())) or "none"
            raise ConfigError(f"{self.path}: no topic {topic} ({option}); its topics: {have}")
        if self.types[topic] not in types:
            raise ConfigError(f"{self.path}: {topic} ({option}) is {self.types[topic]}; this source reads "
                              f"{' or '.join(types)} there")
        return self.types[topic]

    def messages(self, topic: str) -> Iterator[Any]:
        """The messages on `topic`, deserialized, in the bag's order."""
        conns = [c for c in self.reader.connections if c.topic == topic]
        for conn, _, data in self.reader.messages(connections=conns):
            try:
                yield self.reader.deserialize(data, conn.msgtype)
            except Exception as exc:
                raise ConfigError(f"{self.path}: a {conn.msgtype} message on {topic} cannot be read ({exc})") \
                    from None

    def transforms(self) -> dict[str, tuple[str, tuple[float, float, float]]]:
        """Each child frame's parent and planar pose in it, from /tf_static, then /tf (the first of each)."""
        tf: dict[str, tuple[str, tuple[float, float, float]]] = {}
        for topic in TF_TOPICS:
            if self.types.get(topic) != "tf2_msgs/msg/TFMessage":
                continue
            for msg in self.messages(topic):
                for tr in msg.transforms:
                    v, pose = tr.transform.translation, tr.transform
                    tf.setdefault(tr.child_frame_id.lstrip("/"),
                                  (tr.header.frame_id.lstrip("/"), (float(v.x), float(v.y), yaw(pose.rotation))))
        return tf

    def mount(self, base: str, frame: str) -> tuple[float, float, float]:
        """The planar pose of `frame` on `base`, along the chain of transforms."""
        tf, pose, f, seen = self.transforms(), (0.0, 0.0, 0.0), frame.lstrip("/"), set()
        while f != base.lstrip("/"):
            if f not in tf or f in seen:
                raise ConfigError(f"{self.path}: no transform from {base} to the scans' frame {frame} on "
                                  f"{' or '.join(TF_TOPICS)}; give source.laser_mount: [x, y, yaw] or "
                                  "source.base_frame")
            seen.add(f)
            parent, tr = tf[f]
            pose, f = compose(tr, pose), parent
        return pose


#: the sections of a laser run that `slamcore info BAG` prints with the bag's source (configs/intel.yaml's)
LASER_RUN: dict[str, Any] = {
    "motion": {"model": "unicycle", "noise_abs": [0.01, 0.005], "noise_rel": [0.05, 0.05]},
    "measurement": {"model": "range_bearing", "sigma_range": 0.05, "sigma_bearing_deg": 1.0, "max_range": 15.0,
                    "fov_deg": 180},
    "sensor": {"kind": "laser", "max_range_m": 15.0,
               "extractor": {"kind": "corners", "max_return_m": 15.0, "split_m": 0.1, "min_points": 4,
                             "min_length_m": 0.25}},
    "filter": {"particles": 100, "map_capacity": 300, "existence_initial": 1, "existence_miss": 1,
               "association": {"method": "ml", "new_landmark_p": 0.001}},
}


def bag_info(path: str | Path) -> dict[str, Any]:
    """What `slamcore info BAG` says of a bag: its topics (type, message count), time span, and a config that runs
    it (the first odometry and LaserScan topics, the odometry's child frame as base_frame, a laser run's sections
    as configs/intel.yaml sets them)."""
    p = input_path(path, "a ROS bag")
    with Bag(p) as bag:
        r = bag.reader
        topics = [{"topic": c.topic, "type": c.msgtype, "messages": int(c.msgcount)}
                  for c in sorted(r.connections, key=lambda c: c.topic)]
        odom = next((t["topic"] for t in topics if t["type"] == ODOMETRY), None) \
            or next((t["topic"] for t in topics if t["type"] == TWIST), None)
        scan = next((t["topic"] for t in topics if t["type"] == LASER_SCAN), None)
        base = "base_link"
        if odom is not None and bag.types[odom] == ODOMETRY:
            base = next(bag.messages(odom)).child_frame_id or base
        span = (r.start_time / 1e9, r.end_time / 1e9) if topics else (None, None)
    config = None
    if odom is not None:
        config = {"seed": 1, "source": {"kind": "rosbag", "path": str(p), "odometry": odom, "scan": scan,
                                        "base_frame": base}}
        config.update(LASER_RUN if scan is not None else {"motion": LASER_RUN["motion"]})
    return {"path": str(p), "messages": sum(t["messages"] for t in topics), "start_s": span[0], "end_s": span[1],
            "topics": topics, "config": config}


class RosbagOptions(SourceOptions):
    kind: str = Field("rosbag", description="this source")
    path: str = Field(..., description="a ROS 1 .bag file or a ROS 2 bag folder (sqlite3 or MCAP storage)")
    odometry: str = Field("/odom", description="the odometry topic: nav_msgs/msg/Odometry (controls from "
                          "consecutive poses) or geometry_msgs/msg/TwistStamped (speed and turn rate); a step each")
    scan: str | None = Field("/scan", description="the sensor_msgs/msg/LaserScan topic (null: none)")
    base_frame: str = Field("base_link", description="the vehicle's frame, which the laser's mount is taken on")
    laser_mount: tuple[float, float, float] | None = Field(
        None, description="the laser's [x, y, yaw] on base_frame [m, m, rad] (default: from /tf_static or /tf)")


class RosbagSource(Source):
    kind = "rosbag"
    Options = RosbagOptions

    def __init__(self, options: RosbagOptions, config):
        super().__init__(options, config)
        path = input_path(options.path, "a ROS bag (source.path)")
        where = str(path)
        with Bag(path) as bag:
            kind = bag.topic(options.odometry, "source.odometry", (ODOMETRY, TWIST))
            t, values = [], []
            for m in bag.messages(options.odometry):
                t.append(stamp(m))
                if kind == ODOMETRY:
                    p = m.pose.pose
                    values.append((float(p.position.x), float(p.position.y), yaw(p.orientation)))
                else:
                    values.append((float(m.twist.linear.x), float(m.twist.angular.z)))
            if not t:
                raise ConfigError(f"{where}: no messages on {options.odometry} (source.odometry)")
            keep = ordered_times(np.array(t), where, f"messages on {options.odometry}")
            self.t, values_ = np.array(t)[keep], np.array(values, float).reshape(len(t), -1)[keep]
            if kind == ODOMETRY:
                self.u = pose_controls(values_, self.t)
            else:  # each reading holds until the next message
                self.u = np.column_stack([values_[:-1], np.maximum(np.diff(self.t), 1e-6)])
            self.scans: list[list[Scan]] = [[] for _ in self.t]
            if options.scan is not None:
                bag.topic(options.scan, "source.scan", (LASER_SCAN,))
                self._read_scans(bag, where)

    def _read_scans(self, bag: Bag, where: str) -> None:
        o = self.options
        msgs = list(bag.messages(o.scan))
        if not msgs:
            raise ConfigError(f"{where}: no messages on {o.scan} (source.scan)")
        ts = np.array([stamp(m) for m in msgs])
        mount = o.laser_mount if o.laser_mount is not None else bag.mount(o.base_frame, msgs[0].header.frame_id)
        order = ordered_times(ts, where, f"messages on {o.scan}")
        inside = order[(ts[order] >= self.t[0]) & (ts[order] <= self.t[-1])]
        dropped(where, len(order) - len(inside), len(order), f"scans on {o.scan}", "outside the odometry's span")
        for i in inside:
            m = msgs[i]
            r = np.asarray(m.ranges, float)
            r = np.where(np.isfinite(r) & (r >= m.range_min) & (r <= m.range_max), r, np.inf)  # else no return
            inten = np.asarray(m.intensities, float) if len(m.intensities) == len(r) else None
            k = int(np.searchsorted(self.t, ts[i], side="left"))  # the step whose span (t[k-1], t[k]] holds it
            self.scans[k].append(Scan(float(ts[i]), r, float(m.angle_min), float(m.angle_max), tuple(mount),
                                      inten))

    def initial_pose(self) -> np.ndarray:
        return np.zeros(3)  # the run's frame starts at the first odometry message

    def length(self) -> int:
        return len(self.t)

    def carries_ids(self) -> bool:
        """Scans only: a laser sensor's features, which have no ids."""
        return False

    def steps(self) -> Iterator[Step]:
        for k in range(len(self.t)):
            yield Step(t=float(self.t[k]), controls=self.u[k - 1:k] if k else np.zeros((0, 3)), z=np.zeros((0, 2)),
                       raw={LASER: self.scans[k]} if self.options.scan is not None else {})


@hookimpl
def register_sources(register):
    register(RosbagSource)
