"""`slamcore export RUN.mcap --format ros2|ros1`: a run's answer as a ROS bag (the `[ros]` extra: `rosbags`).

What a bag holds, from the run's MCAP:
- `/slam/pose` (geometry_msgs/PoseWithCovarianceStamped, frame `map`): the estimate of every step, with the log's
  covariance of it (`/slam/pose_covariance`) in the x, y and yaw rows and columns of the 6 x 6 (row-major, over
  x, y, z, roll, pitch, yaw). A planar filter estimates no z, roll or pitch: their variances are `UNESTIMATED`
  (1e6), the convention of planar ROS localizers that a fusing node reads as "no information"; a zero variance in
  a filled matrix would claim them exactly known. A log without them (a plain Foxglove MCAP, or one written before
  they were logged) gives all zeros: ROS's "covariance unknown" (sensor_msgs' convention, which fusing nodes apply
  to a pose too: they assume their own). Not -1 in element 0: that says "no estimate of this field, disregard it",
  and the pose is one.
- `/ground_truth/pose` (geometry_msgs/PoseStamped, frame `map`): the log's ground truth at each step, where it has
  one (`evo_ape bag2 DIR /ground_truth/pose /slam/pose`).
- `/slam/path` (nav_msgs/Path): the whole estimated path, once, at the last step.
- `/tf` (tf2_msgs/TFMessage): map -> odom and odom -> base_link a step, the log's own: odom -> base_link the dead
  reckoning, map -> odom the estimate times its inverse. (A log of map -> base_link only, from before the odom
  frame, gives an identity map -> odom and the estimate as odom -> base_link.)
- `/tf_static`: the log's other transforms (the sensor's mounting on base_link, map -> gps), once each.
- `/slam/landmarks` (visualization_msgs/MarkerArray): the best particle's map at each map message of the log: a
  DELETEALL marker first (so a viewer drops the previous map's markers when the map shrinks), then a flat cylinder
  per landmark scaled to its 2-sigma ellipse (one wider than 50 m drawn 50 m wide and fainter, as in the log), with
  the landmark's index in the map as its id.
- the raw scans of a laser run (each foxglove.LaserScan topic, `/laser/scan`) as sensor_msgs/LaserScan in frame
  `laser`, its mounting (base_link -> laser) on `/tf_static`.
- `/map` (nav_msgs/OccupancyGrid, frame `map`): a laser run's occupancy grid, once at the end: map.pgm's cells as
  map_server publishes them (100 occupied, 0 free, -1 unknown), row 0 at the origin.

`/tf_static` and `/map` are sent once and meant to stay: a ROS 2 bag offers them transient_local, reliable, keep
last 1 (`_latched_qos`, what tf2's static broadcaster and map_server offer, so `ros2 bag play` publishes them so and
a late subscriber still gets them), a ROS 1 bag latches them. Every other topic has no recorded QoS (the player's
default).

Only a slamcore run's log is exported: a topic it reads whose schema is not the one slamcore writes on it (a ROS 2
bag's own .mcap is CDR, a hand-made one JSON) is refused in one line (exit 2), as is a message that does not
decode.

A ROS 2 bag is a folder (MCAP storage; rosbags writes it), a ROS 1 bag one file. Neither replaces a user's files:
a folder is replaced only if slamcore exported it (its `.slamcore-export` mark lists every entry in it), a file
only if it is a ROS 1 bag slamcore wrote (its connections' caller id is `/slamcore`).
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import stat
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from slamcore.errors import ConfigError, install_hint
from slamcore.outdir import Kind, _foreign, _lstat, check_not_input, check_output_file, write_mark, write_output
from slamcore.record import channels as ch
from slamcore.record.reader import log_messages, open_log

EXPORT_MARK = ".slamcore-export"  # a ROS 2 bag folder `slamcore export` wrote, with the list of its files
TF_MESSAGE = "geometry_msgs/TransformStamped[] transforms"  # tf2_msgs/TFMessage's definition (ROS 1 and 2)
CALLERID = "/slamcore"  # the caller id of every connection of a ROS 1 bag slamcore writes
FORMATS = ("ros2", "ros1")
LATCHED = ("/tf_static", ch.MAP)  # sent once and meant to stay (ROS 2: `_latched_qos`; ROS 1: latched)
DELETEALL = 3  # visualization_msgs/Marker's action that drops every marker of the display
#: the schema and encoding slamcore writes on each topic of its log a bag is made of (the scans: by schema)
LOG_SCHEMAS = {ch.POSE: ("foxglove.PoseInFrame", "protobuf"), ch.GROUND_TRUTH: ("foxglove.PoseInFrame", "protobuf"),
               ch.TF: ("foxglove.FrameTransform", "protobuf"), ch.MAP: ("foxglove.Grid", "protobuf"),
               ch.LANDMARKS: ("foxglove.SceneUpdate", "protobuf"),
               ch.POSE_COVARIANCE: ("slamcore.PoseCovariance", "json")}
INSTALL = install_hint("ros")


def _rosbags():
    try:
        import rosbags  # noqa: F401
    except ImportError:
        raise ConfigError(f"ROS bag export needs the rosbags package: {INSTALL}") from None


def _ros1_ours(path: Path) -> bool:
    from rosbags.rosbag1 import Reader

    try:
        with Reader(path) as reader:
            return bool(reader.connections) and all(c.ext.callerid == CALLERID for c in reader.connections)
    except Exception:  # noqa: BLE001 - anything that does not read as a bag is not one slamcore wrote
        return False


ROS1_BAG = Kind("a ROS 1 bag slamcore exported", _ros1_ours)


def _default(ts, node: tuple) -> Any:
    """The zero value of one field type of a typestore's field definitions."""
    from rosbags.typesys.base import Nodetype

    kind, what = node
    if kind == Nodetype.BASE:
        name = what[0]
        return "" if name == "string" else False if name == "bool" else \
            0.0 if name.startswith("float") else 0
    if kind == Nodetype.NAME:
        return _msg(ts, what)
    sub, length = what
    if sub[0] == Nodetype.BASE and sub[1][0] not in ("string", "bool"):
        return np.zeros(length if kind == Nodetype.ARRAY else 0, dtype=np.dtype(sub[1][0]))
    return [_default(ts, sub) for _ in range(length if kind == Nodetype.ARRAY else 0)]


def _msg(ts, name: str, **fields) -> Any:
    """A message of type `name` of typestore `ts`, every field not given its zero value (the stores' types differ:
    a ROS 2 Marker has fields a ROS 1 one lacks)."""
    _, defs = ts.fielddefs[name]
    return ts.types[name](**{f: fields[f] if f in fields else _default(ts, node) for f, node in defs})


class _Builder:
    """ROS messages of one typestore from slamcore's planar poses and Foxglove's messages."""

    def __init__(self, ts) -> None:
        self.ts = ts

    def header(self, stamp: tuple[int, int], frame: str) -> Any:
        return _msg(self.ts, "std_msgs/msg/Header", frame_id=frame,
                    stamp=_msg(self.ts, "builtin_interfaces/msg/Time", sec=stamp[0], nanosec=stamp[1]))

    def pose(self, position, q) -> Any:
        return _msg(self.ts, "geometry_msgs/msg/Pose",
                    position=_msg(self.ts, "geometry_msgs/msg/Point", x=position.x, y=position.y, z=position.z),
                    orientation=_msg(self.ts, "geometry_msgs/msg/Quaternion", x=q.x, y=q.y, z=q.z, w=q.w))

    def transform(self, stamp, parent: str, child: str, position=None, q=None) -> Any:
        v = (position.x, position.y, position.z) if position is not None else (0.0, 0.0, 0.0)
        r = (q.x, q.y, q.z, q.w) if q is not None else (0.0, 0.0, 0.0, 1.0)
        return _msg(self.ts, "geometry_msgs/msg/TransformStamped", header=self.header(stamp, parent),
                    child_frame_id=child,
                    transform=_msg(self.ts, "geometry_msgs/msg/Transform",
                                   translation=_msg(self.ts, "geometry_msgs/msg/Vector3", x=v[0], y=v[1], z=v[2]),
                                   rotation=_msg(self.ts, "geometry_msgs/msg/Quaternion", x=r[0], y=r[1], z=r[2],
                                                 w=r[3])))

    def markers(self, stamp, scene) -> Any:
        """A MarkerArray of a map's SceneUpdate: DELETEALL first (the previous map's markers go, however many
        there were), then a cylinder per landmark."""
        out = [_msg(self.ts, "visualization_msgs/msg/Marker", header=self.header(stamp, scene.entities[0].frame_id),
                    ns="landmarks", action=DELETEALL)]
        for entity in scene.entities:
            for i, s in enumerate(entity.spheres):
                out.append(_msg(self.ts, "visualization_msgs/msg/Marker", header=self.header(stamp, entity.frame_id),
                                ns="landmarks", id=i, type=3, action=0, pose=self.pose(s.pose.position,
                                                                                       s.pose.orientation),
                                scale=_msg(self.ts, "geometry_msgs/msg/Vector3", x=s.size.x, y=s.size.y,
                                           z=s.size.z),
                                color=_msg(self.ts, "std_msgs/msg/ColorRGBA", r=s.color.r, g=s.color.g,
                                           b=s.color.b, a=s.color.a)))
        return _msg(self.ts, "visualization_msgs/msg/MarkerArray", markers=out)

    def scan(self, stamp, scan, frame: str) -> Any:
        """A sensor_msgs/LaserScan of a foxglove.LaserScan (its ranges evenly spaced from start to end angle);
        range_max is the next float32 above its longest finite return (the log keeps no range limit), so a reader
        that takes a range at or beyond range_max for no return (REP 117) drops none of the scan's returns."""
        ranges = np.asarray(scan.ranges, np.float32)
        finite = ranges[np.isfinite(ranges)]
        step = (scan.end_angle - scan.start_angle) / max(len(ranges) - 1, 1)
        return _msg(self.ts, "sensor_msgs/msg/LaserScan", header=self.header(stamp, frame),
                    angle_min=scan.start_angle, angle_max=scan.end_angle, angle_increment=step,
                    range_max=float(np.nextafter(finite.max(), np.float32(np.inf))) if len(finite) else 0.0,
                    ranges=ranges,
                    intensities=np.asarray(scan.intensities, np.float32))


LASER_FRAME = "laser"  # a scan's frame in the bag: base_link -> laser is its mounting (on /tf_static)


def occupancy_grid(b: _Builder, grid) -> Any:
    """The nav_msgs/OccupancyGrid of the log's /map (a foxglove.Grid of map.pgm's trinary values, field
    `slamcore.sinks.mcap.CELL_FIELD`): data 100 occupied, 0 free, -1 unknown (what map_server publishes of map.pgm),
    row-major from the origin, as the Grid's rows are."""
    from slamcore.sinks.grid import FREE, OCCUPIED
    from slamcore.sinks.mcap import CELL_FIELD

    offset = next((f.offset for f in grid.fields if f.name == CELL_FIELD), None)
    if offset is None:
        raise ConfigError(f"{ch.MAP}: a grid without the {CELL_FIELD!r} field slamcore writes; not a run's map")
    cols = grid.column_count
    rows = len(grid.data) // grid.row_stride
    raw = np.frombuffer(grid.data, np.uint8)[:rows * grid.row_stride].reshape(rows, grid.row_stride)
    cells = raw[:, offset:offset + cols * grid.cell_stride:grid.cell_stride]
    data = np.where(cells == OCCUPIED, 100, np.where(cells == FREE, 0, -1)).astype(np.int8)
    stamp = (grid.timestamp.seconds, grid.timestamp.nanos)
    info = _msg(b.ts, "nav_msgs/msg/MapMetaData", resolution=grid.cell_size.x, width=cols, height=rows,
                origin=b.pose(grid.pose.position, grid.pose.orientation),
                map_load_time=_msg(b.ts, "builtin_interfaces/msg/Time", sec=stamp[0], nanosec=stamp[1]))
    return _msg(b.ts, "nav_msgs/msg/OccupancyGrid", header=b.header(stamp, grid.frame_id), info=info,
                data=data.reshape(-1))


UNESTIMATED = 1e6  # the variance of z, roll and pitch in /slam/pose: a planar filter does not estimate them


def pose_covariance(cov3: np.ndarray | None) -> np.ndarray:
    """The 6 x 6 row-major covariance (x, y, z, roll, pitch, yaw) of a planar estimate's 3 x 3 (x, y, yaw):
    `UNESTIMATED` for z, roll and pitch; all zeros (ROS's "covariance unknown") without one."""
    out = np.zeros((6, 6))
    if cov3 is not None:
        idx = np.array([0, 1, 5])
        out[np.ix_(idx, idx)] = np.asarray(cov3, float).reshape(3, 3)
        out[2, 2] = out[3, 3] = out[4, 4] = UNESTIMATED
    return out.reshape(-1)


class _Messages:
    """The ROS messages of one log, converted a log message at a time: (topic, time [ns], message) in `out`."""

    def __init__(self, b: _Builder, covs: dict[int, np.ndarray]):
        self.b = b
        self.covs = covs  # the estimate's covariance by log time (the pose's)
        self.out: list[tuple[str, int, Any]] = []
        self.path: list[Any] = []  # the estimate's poses
        self.last: tuple[tuple[int, int], int] | None = None  # the last pose's stamp and log time
        self.statics: dict[tuple[str, str], Any] = {}  # the transforms that do not move (/tf_static), by frames
        self.odom: dict[int, Any] = {}  # map -> odom by log time, waiting for its odom -> base_link

    def pose(self, m: Any) -> None:
        from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

        b, msg = self.b, PoseInFrame.FromString(m.data)
        stamp = (msg.timestamp.seconds, msg.timestamp.nanos)
        header = b.header(stamp, msg.frame_id)
        pose = b.pose(msg.pose.position, msg.pose.orientation)
        self.out.append((ch.POSE, m.log_time, _msg(
            b.ts, "geometry_msgs/msg/PoseWithCovarianceStamped", header=header,
            pose=_msg(b.ts, "geometry_msgs/msg/PoseWithCovariance", pose=pose,
                      covariance=pose_covariance(self.covs.get(m.log_time))))))
        self.path.append(_msg(b.ts, "geometry_msgs/msg/PoseStamped", header=header, pose=pose))
        self.last = (stamp, m.log_time)

    def truth(self, m: Any) -> None:
        from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

        b, msg = self.b, PoseInFrame.FromString(m.data)
        self.out.append((ch.GROUND_TRUTH, m.log_time, _msg(
            b.ts, "geometry_msgs/msg/PoseStamped", header=b.header((msg.timestamp.seconds, msg.timestamp.nanos),
                                                                   msg.frame_id),
            pose=b.pose(msg.pose.position, msg.pose.orientation))))

    def transform(self, m: Any) -> None:
        from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform

        b, msg = self.b, FrameTransform.FromString(m.data)
        stamp = (msg.timestamp.seconds, msg.timestamp.nanos)
        frames = (msg.parent_frame_id, msg.child_frame_id)
        if frames == ("map", "odom"):
            self.odom[m.log_time] = b.transform(stamp, "map", "odom", msg.translation, msg.rotation)
        elif frames in (("odom", "base_link"), ("map", "base_link")):
            above = self.odom.pop(m.log_time, None) if frames[0] == "odom" else b.transform(stamp, "map", "odom")
            self.out.append((ch.TF, m.log_time, _msg(b.ts, "tf2_msgs/msg/TFMessage", transforms=[
                *([above] if above is not None else []),
                b.transform(stamp, "odom", "base_link", msg.translation, msg.rotation)])))
        else:  # sent again and again in the log (so a viewer that seeks has them): once here
            self.statics.setdefault(frames, b.transform(stamp, *frames, msg.translation, msg.rotation))

    def grid(self, m: Any) -> None:
        from foxglove_schemas_protobuf.Grid_pb2 import Grid

        self.out.append((ch.MAP, m.log_time, occupancy_grid(self.b, Grid.FromString(m.data))))

    def scan(self, topic: str, m: Any) -> None:
        from foxglove_schemas_protobuf.LaserScan_pb2 import LaserScan

        b, msg = self.b, LaserScan.FromString(m.data)
        stamp = (msg.timestamp.seconds, msg.timestamp.nanos)
        if not any(child == LASER_FRAME for _, child in self.statics):  # the scan's pose is its mounting
            self.statics[(msg.frame_id, LASER_FRAME)] = b.transform(stamp, msg.frame_id, LASER_FRAME,
                                                                    msg.pose.position, msg.pose.orientation)
        self.out.append((topic, m.log_time, b.scan(stamp, msg, LASER_FRAME)))

    def landmarks(self, m: Any) -> None:
        from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

        msg = SceneUpdate.FromString(m.data)
        if msg.entities:
            e = msg.entities[0].timestamp
            self.out.append((ch.LANDMARKS, m.log_time, self.b.markers((e.seconds, e.nanos), msg)))

    def finish(self, log: str | Path) -> list[tuple[str, int, Any]]:
        """Everything, the statics once and the whole path at the last pose, in log-time order."""
        if self.last is None:
            raise ConfigError(f"{log}: {ch.POSE} holds no poses; nothing to export")
        b, out = self.b, self.out
        if self.statics:
            out.append(("/tf_static", out[0][1], _msg(b.ts, "tf2_msgs/msg/TFMessage",
                                                      transforms=list(self.statics.values()))))
        stamp, t = self.last
        out.append((ch.PATH, t, _msg(b.ts, "nav_msgs/msg/Path", header=b.header(stamp, "map"), poses=self.path)))
        out.sort(key=lambda r: r[1])  # stable: a step's messages keep their order
        return out


def _check_schemas(log: str | Path, summary) -> None:
    """One line (ConfigError) for a topic the bag is made of that holds other messages than slamcore writes on
    it: the log is not a slamcore run's."""
    for c in summary.channels.values():
        want = LOG_SCHEMAS.get(c.topic)
        schema = summary.schemas.get(c.schema_id)
        got = (schema.name if schema is not None else "no schema", c.message_encoding)
        if want is not None and got != want:
            hint = "; a ROS 2 bag's own .mcap is a bag already: evo and ros2 bag read its folder as it is" \
                if c.message_encoding == "cdr" else ""
            raise ConfigError(f"{log}: {c.topic} holds {got[0]} ({got[1]}), not {want[0]} ({want[1]}): not a "
                              f"slamcore run's log; export the run.mcap of a run (slamcore run CONFIG -o DIR){hint}")


def _covariances(reader, log: str | Path, summary) -> dict[int, np.ndarray]:
    """The estimate's 3 x 3 covariance by log time (/slam/pose_covariance); one line for a message that is not
    slamcore's."""
    out = {}
    for _, m in log_messages(reader, log, [ch.POSE_COVARIANCE]):
        if m.channel_id in summary.channels:
            try:
                out[m.log_time] = np.asarray(json.loads(m.data)["covariance"], float).reshape(3, 3)
            except (ValueError, KeyError, TypeError):
                raise ConfigError(f"{log}: {ch.POSE_COVARIANCE} at log time {m.log_time} ns: not a "
                                  "slamcore.PoseCovariance (a 3 x 3 covariance); the log is damaged") from None
    return out


def _ros_messages(log: str | Path, b: _Builder) -> list[tuple[str, int, Any]]:
    """(topic, time [ns], ROS message) of the log's estimate, transforms and map, in log-time order."""
    from google.protobuf.message import DecodeError

    f, reader, summary = open_log(log)
    try:
        if not any(c.topic == ch.POSE for c in summary.channels.values()):
            raise ConfigError(f"{log}: no {ch.POSE} channel; a ROS export needs a run's log (slamcore run -o)")
        _check_schemas(log, summary)
        scans = sorted(c.topic for c in summary.channels.values()
                       if getattr(summary.schemas.get(c.schema_id), "name", None) == "foxglove.LaserScan")
        conv = _Messages(b, _covariances(reader, log, summary))
        handle = {ch.POSE: conv.pose, ch.GROUND_TRUTH: conv.truth, ch.TF: conv.transform, ch.MAP: conv.grid,
                  ch.LANDMARKS: conv.landmarks}
        for _, m in log_messages(reader, log, [*handle, *scans]):
            if m.channel_id in summary.channels:
                topic = summary.channels[m.channel_id].topic
                try:
                    if topic in handle:
                        handle[topic](m)
                    else:
                        conv.scan(topic, m)
                except DecodeError:
                    schema = LOG_SCHEMAS.get(topic, ("foxglove.LaserScan",))[0]
                    raise ConfigError(f"{log}: {topic} at log time {m.log_time} ns: not a {schema} message; the "
                                      "log is damaged or was not written by slamcore") from None
    finally:
        f.close()
    return conv.finish(log)


def _latched_qos() -> Any:
    """The offered QoS of a topic sent once (`LATCHED`): transient_local, reliable, keep last 1, the other
    policies unspecified (0: the default), as tf2's static broadcaster and map_server offer them."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    return Qos(history=QosHistory.KEEP_LAST, depth=1, reliability=QosReliability.RELIABLE,
               durability=QosDurability.TRANSIENT_LOCAL, deadline=QosTime(0, 0), lifespan=QosTime(0, 0),
               liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=QosTime(0, 0),
               avoid_ros_namespace_conventions=False)


def _write(kind: str, path: Path, log: str | Path) -> int:
    """Write the bag at `path` (which must not exist); the count of messages."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if kind == "ros2":
        from rosbags.rosbag2 import StoragePlugin, Writer

        ts = get_typestore(Stores.ROS2_HUMBLE)
        writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        serialize = ts.serialize_cdr
        connect = {}
    else:
        from rosbags.rosbag1 import Writer

        ts = get_typestore(Stores.ROS1_NOETIC)
        ts.register(get_types_from_msg(TF_MESSAGE, "tf2_msgs/msg/TFMessage"))  # not in rosbags' noetic store
        writer = Writer(path)
        serialize = ts.serialize_ros1
        connect = {"callerid": CALLERID}
    messages = _ros_messages(log, _Builder(ts))
    with writer:
        conns = {}
        for topic, t, msg in messages:
            if topic not in conns:
                extra = {} if topic not in LATCHED else \
                    {"latching": 1} if kind == "ros1" else {"offered_qos_profiles": [_latched_qos()]}
                conns[topic] = writer.add_connection(topic, msg.__msgtype__, typestore=ts, **connect, **extra)
            writer.write(conns[topic], t, serialize(msg, msg.__msgtype__))
    return len(messages)


def export_ros(log: str | Path, out: str | Path, kind: str = "ros2") -> int:
    """Write the run's log `log` as a ROS bag at `out` (`kind`: "ros2", a folder with MCAP storage, or "ros1",
    a file); returns the count of messages. Without rosbags, one line naming the `[ros]` extra (exit 2)."""
    _rosbags()
    if kind not in FORMATS:
        raise ConfigError(f"--format {kind}: not a bag format; choose one of {', '.join(FORMATS)} (or tum)")
    if kind == "ros1":
        check_output_file(out, ROS1_BAG, [log])
        with tempfile.TemporaryDirectory(prefix="slamcore-ros1-") as tmp:
            bag = Path(tmp) / "out.bag"
            n = _write(kind, bag, log)
            with open(bag, "rb") as src:
                write_output(out, ROS1_BAG, lambda dst: shutil.copyfileobj(src, dst), [log])
        return n
    p = Path(os.path.abspath(out))
    check_not_input(p, [log], "-o", folder=True)
    st = _lstat(p)
    if st is not None and stat.S_ISLNK(st.st_mode):
        raise ConfigError(f"{out}: is a symbolic link; choose a real folder for -o")
    if st is not None and not stat.S_ISDIR(st.st_mode):
        raise ConfigError(f"{out}: is a file; a ROS 2 bag is a folder, so choose a new folder for -o")
    if st is not None and (why := _foreign(p, EXPORT_MARK, "-o", out)) is not None:
        raise ConfigError(why)
    staging = p.parent / f".{p.name}.{secrets.token_hex(4)}.partial"
    staging.mkdir(parents=True)
    try:
        bag = staging / p.name  # rosbags names the storage file after its folder
        n = _write(kind, bag, log)
        write_mark(bag, EXPORT_MARK)
        if st is not None:
            shutil.rmtree(p)
        os.replace(bag, p)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return n
