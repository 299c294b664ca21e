"""ROS 1 and ROS 2 bags (`source.kind: rosbag`, `source.path` = a ROS 1 `.bag` file or a ROS 2 bag folder, sqlite3
or MCAP storage), read with the optional `rosbags` package (`pip install 'slamcore[ros]'`).

A step per message on `source.odometry`: nav_msgs/msg/Odometry, whose controls are the unicycle readings (v, w, dt)
of the poses' increments since the previous step (as the CARMEN source derives them), or
geometry_msgs/msg/TwistStamped, whose speed and turn rate hold from one message to the next. The odometry is taken
as `base_frame`'s motion (the frame the mounts are on): the unicycle model has no sideways motion, so Odometry whose
child_frame_id is away from the turning centre (the middle of the driven wheels), which moves sideways in a turn,
loses that part; set base_frame (and the odometry's frame) at the turning centre: base_link or base_footprint on
most robots. Times are the messages' header stamps, or with `source.stamps: record` the times the bag recorded
them (for publishers that never stamped them, header.stamp 0, or whose stamps jump back while the bag's order is
fine: both are one line saying so). Scans and images outside the odometry's span are dropped, said once where
some lie more than an odometry interval beyond its ends. The step's raw data, for the sensor that reads them:

- the sensor_msgs/msg/LaserScan messages on `source.scan` stamped since the previous step (`Step.raw["laser"]`,
  with their intensities where present; a range outside [range_min, range_max] or not finite is no return). The
  laser's mount (x, y, yaw on `base_frame`) is `laser_mount` where given, else the chain of transforms on
  /tf_static (then /tf) from `base_frame` to the scans' frame_id (the run records it as `laser_mount`, and its
  x, y as the range-bearing model's `measurement.offset` where the config leaves that out: the filter's sensor
  sits at the mount, the bearings already hold its yaw);
- the last image on `source.image` stamped since the previous step (`Step.raw["camera"]`, grey:
  `slamcore.sources.ros_images`), sensor_msgs/msg/Image or CompressedImage, for the camera sensor. The camera's
  intrinsics and image size come from the first sensor_msgs/msg/CameraInfo on `source.camera_info`, its mount
  (x, y, height, yaw_deg, pitch_deg) from the transforms from `base_frame` to the images' frame_id, an optical
  frame (z forward, x right, y down: REP 103; `base_frame`'s origin taken as on the floor; a roll about the
  optical axis is not modelled), each where the config's `measurement` leaves it out (`resolve_config`).

`source.ground_truth`: a geometry_msgs/msg/PoseStamped, PoseWithCovarianceStamped or nav_msgs/msg/Odometry topic
is each step's truth, interpolated at its time (the ATE is then taken as for KITTI and UTIAS), and the run starts at
the first step's truth pose; where the poses do not span every step they are the reference at their own times
instead (aligned when they do not span the first step). sensor_msgs/msg/NavSatFix fixes (those with a fix) are the
reference in east-north metres on the plane tangent to WGS-84 at the first fix (`slamcore.sources.geodesy`: within
1 mm of the distances along the ground up to 6 km from it), SE(2)-aligned, as Victoria Park's GPS.

A bag's faults are one line each (exit 2), saying what to do: a missing topic, a type this source does not read, a
frame with no transform (naming the frames that reach the sensor's), header stamps all 0 or going backwards, a bag
cut short or damaged, a ROS 2 folder without metadata.yaml, an image encoding the camera sensor cannot take, a
CameraInfo missing (unless the config sets the intrinsics) or with distortion.

`bag_info` (`slamcore info BAG`) prints a config that runs the bag: source.path absolute, `base_frame` the
odometry's frame where the transforms reach the sensor's frame from it, else the root of the tree above the
sensor's frame, the LaserScan's fov and range_max (at most configs/intel.yaml's 15 m), and a stderr line for what
the config cannot run as printed (no CameraInfo, no transform to the sensor).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import Field

from slamcore.errors import ConfigError, install_hint, warn_once
from slamcore.hookspecs import hookimpl
from slamcore.inputs import dropped, input_path, ordered_times
from slamcore.models.camera import Camera
from slamcore.models.motion import wrap_angle
from slamcore.sources.base import CAMERA, LASER, Scan, Source, SourceOptions, Step, pose_controls, raw, sensor_at_mount
from slamcore.sources.geodesy import east_north
from slamcore.sources.ros_images import CAMERA_INFO, COMPRESSED, IMAGE, grey_image, intrinsics

ODOMETRY = "nav_msgs/msg/Odometry"
TWIST = "geometry_msgs/msg/TwistStamped"
LASER_SCAN = "sensor_msgs/msg/LaserScan"
POSE = "geometry_msgs/msg/PoseStamped"
POSE_COV = "geometry_msgs/msg/PoseWithCovarianceStamped"
NAV_SAT_FIX = "sensor_msgs/msg/NavSatFix"
TF_TOPICS = ("/tf_static", "/tf")


def open_bag(path: Path) -> Any:
    """An opened-to-be `rosbags.highlevel.AnyReader` of the bag (ROS 1 or ROS 2; standard types from Humble where
    the bag carries no definitions), or one line saying how to install rosbags."""
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise ConfigError(f"reading ROS bags needs the rosbags package: {install_hint('ros')}") from None
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        inside = sorted(f.name for f in path.iterdir() if f.suffix in (".mcap", ".db3"))
        raise ConfigError(f"{path}: a folder without metadata.yaml, which a ROS 2 bag needs"
                          + (f" (it holds {inside[0]}); write it with `ros2 bag reindex {path}`" if inside else
                             "; give the bag's folder (the one with metadata.yaml) or a ROS 1 .bag file"))
    try:
        return AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
    except Exception as exc:  # rosbags' errors differ by format and version: each is a bag it cannot open
        raise ConfigError(unreadable(path, exc)) from None


def unreadable(path: Path, exc: Exception) -> str:
    """The line for a bag rosbags cannot open or read: a cut or damaged file says what to try."""
    text = str(exc)
    if any(k in text.lower() for k in ("magic", "truncat", "end of file", "unexpected end", "index", "malformed",
                                       "database disk image", "not a database")):
        mcap = sorted(path.glob("*.mcap")) if path.is_dir() else []
        fix = (f"`mcap recover {mcap[0]} -o fixed.mcap` (the mcap CLI) rewrites what is readable; put it in a "
               "folder of its own and run `ros2 bag reindex` on that folder" if mcap else
               f"`ros2 bag reindex {path}` rebuilds its metadata from the storage" if path.is_dir() else
               f"`rosbag reindex {path}` rebuilds its index (ROS 1)")
        return f"{path}: not a readable ROS bag ({text}): the file is cut short or damaged (a recording that did " \
               f"not stop cleanly?); {fix}"
    return f"{path}: not a readable ROS bag ({text})"


def stamp(msg: Any) -> float:
    """A message's header stamp [s], the nearest double to its exact sec + nanosec."""
    return (int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)) / 1_000_000_000


def yaw(q: Any) -> float:
    """The heading of a quaternion (rotation about z)."""
    return float(np.arctan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z)))


def rotation(q: Any) -> np.ndarray:
    """The rotation matrix (3, 3) of a quaternion (normalised here)."""
    x, y, z, w = np.array([q.x, q.y, q.z, q.w], float) / np.linalg.norm([q.x, q.y, q.z, q.w])
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


class Bag:
    """A bag's topics and messages, read once, with one line for each fault."""

    def __init__(self, path: Path):
        self.path = path
        self.reader = open_bag(path)

    def __enter__(self) -> Bag:
        try:
            self.reader.open()
        except Exception as exc:
            raise ConfigError(unreadable(self.path, exc)) from None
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

    def stamped(self, topic: str, stamps: str = "header") -> tuple[np.ndarray, list[Any]]:
        """The messages on `topic` in the bag's order and their times [s]: header stamps (`stamps: header`) or
        the bag's record times (`record`). Header stamps that are all 0 (never stamped) or that go backwards while
        the record times do not (the publisher's clock) are one line saying to take the record times."""
        conns = [c for c in self.reader.connections if c.topic == topic]
        msgs, header, record = [], [], []
        for conn, ns, data in self.reader.messages(connections=conns):
            try:
                m = self.reader.deserialize(data, conn.msgtype)
            except Exception as exc:
                raise ConfigError(f"{self.path}: a {conn.msgtype} message on {topic} cannot be read ({exc})") \
                    from None
            msgs.append(m)
            record.append(ns / 1e9)
            if stamps == "header":
                header.append(stamp(m))
        if stamps == "record":
            return np.array(record), msgs
        t = np.array(header)
        if len(t) and not t.any():
            raise ConfigError(f"{self.path}: every message on {topic} has header.stamp 0: its publisher never "
                              "stamped them; set source.stamps: record to time them by the bag's record times "
                              "(or stamp them at the source)")
        back = np.nonzero(np.diff(t) < 0)[0]
        if back.size and not (np.diff(record) < 0).any():
            i = int(back[0]) + 1
            raise ConfigError(f"{self.path}: time goes backwards at record {i + 1} of its messages on {topic} "
                              f"(header.stamp {float(t[i])!r} after {float(t[i - 1])!r}) though the bag recorded "
                              "them in order: the publisher's clock or stamps jumped; set source.stamps: record to "
                              "time them by the bag's record times")
        return t, msgs

    def transforms(self) -> dict[str, tuple[str, np.ndarray, np.ndarray]]:
        """Each child frame's parent and pose in it (translation (3,), rotation (3, 3)), from /tf_static, then /tf
        (the first of each)."""
        tf: dict[str, tuple[str, np.ndarray, np.ndarray]] = {}
        for topic in TF_TOPICS:
            if self.types.get(topic) != "tf2_msgs/msg/TFMessage":
                continue
            for msg in self.messages(topic):
                for tr in msg.transforms:
                    v = tr.transform.translation
                    tf.setdefault(tr.child_frame_id.lstrip("/"), (tr.header.frame_id.lstrip("/"),
                                  np.array([v.x, v.y, v.z], float), rotation(tr.transform.rotation)))
        return tf

    def frame_pose(self, base: str, frame: str, what: str, give: str) -> tuple[np.ndarray, np.ndarray]:
        """The pose of `frame` on `base` (translation, rotation), along the chain of transforms; `what` the
        frame is and `give`, the option that sets the mount instead, for the line when there is no chain (which
        names the frames that do reach `frame`, and the others of the tree)."""
        tf, t, R, f, seen = self.transforms(), np.zeros(3), np.eye(3), frame.lstrip("/"), set()
        while f != base.lstrip("/"):
            if f not in tf or f in seen:
                up = ancestors(tf, frame)[1:]
                others = sorted(({c for c in tf} | {p for p, _, _ in tf.values()}) - set(up) - {frame.lstrip("/")})
                reach = (f"the frames with a transform to it: {', '.join(up)}" if up else
                         "no frame has a transform to it")
                tree = f"; the tree's other frames: {', '.join(others)}" if others else ""
                raise ConfigError(f"{self.path}: no transform from {base} to {what} {frame} on "
                                  f"{' or '.join(TF_TOPICS)}; give {give} or source.base_frame ({reach}{tree})")
            seen.add(f)
            parent, t_p, R_p = tf[f]
            t, R, f = t_p + R_p @ t, R_p @ R, parent
        return t, R

    def mount(self, base: str, frame: str) -> tuple[float, float, float]:
        """The planar pose (x, y, yaw) of the laser's `frame` on `base`."""
        t, R = self.frame_pose(base, frame, "the scans' frame", "source.laser_mount: [x, y, yaw]")
        return float(t[0]), float(t[1]), float(np.arctan2(R[1, 0], R[0, 0]))


def ancestors(tf: dict[str, tuple[str, np.ndarray, np.ndarray]], frame: str) -> list[str]:
    """`frame`, then each frame above it in the tree of transforms `tf`, up to its root."""
    chain = [frame.lstrip("/")]
    while chain[-1] in tf and tf[chain[-1]][0] not in chain:
        chain.append(tf[chain[-1]][0])
    return chain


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
    "output": {"best_path": True},
}


#: the sections of a camera run that `slamcore info BAG` prints for a bag of images (configs/kitti.yaml's; the
#: intrinsics and mount come from the bag)
CAMERA_RUN: dict[str, Any] = {
    "motion": {"model": "unicycle", "noise_abs": [0.05, 0.03], "noise_rel": [0.01, 0.0]},
    "measurement": {"model": "camera", "sigma_px": 1.0, "rho0": 0.05, "sigma_rho": 0.05, "min_depth": 2.0},
    "sensor": {"kind": "camera", "max_corners": 500, "grid": [12, 4], "new_per_image": 15, "max_search_px": 60,
               "max_zssd": 800},
    "filter": {"particles": 256, "map_capacity": 600, "existence_miss": 1},
}

#: the camera model's fields a CameraInfo gives (`ros_images.intrinsics`); a config that sets them all needs none
INTRINSICS = ("fku", "fkv", "cu", "cv", "width", "height_px")

#: the sections `slamcore info BAG` prints for a bag of odometry alone: dead reckoning through the filter (no
#: sensor, so no landmark ids: association by maximum likelihood, which has nothing to associate)
ODOMETRY_RUN: dict[str, Any] = {"motion": LASER_RUN["motion"], "filter": {"association": {"method": "ml"}}}

#: the types `source.ground_truth` reads, in the order `slamcore info BAG` picks among them
TRUTH = (POSE, POSE_COV, ODOMETRY, NAV_SAT_FIX)


def bag_info(path: str | Path) -> dict[str, Any]:
    """What `slamcore info BAG` says of a bag: its topics (type, message count), time span, and a config that runs
    it: the first odometry topic, the first LaserScan (a laser run, as configs/intel.yaml sets it, its fov and
    range from the scans' own limits) or else the first image (a camera run, as configs/kitti.yaml sets it) and its
    CameraInfo, or else neither (dead reckoning through the filter, `ODOMETRY_RUN`), and a ground truth (the
    first pose topic besides the odometry, else NavSatFix) where there is one. `base_frame` is the odometry's
    frame where the transforms reach the sensor's frame from it, else the root of the tree above the sensor's
    frame (`sensor_base`). What the config cannot run as printed is said on stderr
    (a `slamcore: warning:` line each): no CameraInfo, no transform to the sensor; header stamps that are all 0 or
    jump back make it `source.stamps: record`, said too."""
    p = input_path(path, "a ROS bag")
    with Bag(p) as bag:
        r = bag.reader
        topics = [{"topic": c.topic, "type": c.msgtype, "messages": int(c.msgcount)}
                  for c in sorted(r.connections, key=lambda c: c.topic)]

        def first(*types: str, but: str | None = None, named: str = "") -> str | None:
            """The first topic of the first of `types` there is, besides `but`; one whose name holds `named` first."""
            hits = [t["topic"] for k in types for t in topics if t["type"] == k and t["topic"] != but]
            return next((h for h in hits if named in h), next(iter(hits), None))

        def first_message(topic: str) -> Any:
            return next(bag.messages(topic), None)

        odom = first(ODOMETRY, named="odom") or first(TWIST)  # /odom before /ground_truth, both Odometry
        scan = first(LASER_SCAN)
        image = first(IMAGE, COMPRESSED) if scan is None else None
        info = first(CAMERA_INFO) if image is not None else None
        truth = first(*TRUTH, but=odom)
        span = (r.start_time / 1e9, r.end_time / 1e9) if topics else (None, None)
        config = None
        if odom is not None:
            m = first_message(odom)
            own = (m.child_frame_id if bag.types[odom] == ODOMETRY else m.header.frame_id) if m is not None else ""
            world = {m.header.frame_id.lstrip("/")} if m is not None and bag.types[odom] == ODOMETRY else set()
            sensor = first_message(scan or image) if scan or image else None
            frame = sensor.header.frame_id if sensor is not None else ""
            if not frame and info is not None:
                ci = first_message(info)
                frame = ci.header.frame_id if ci is not None else ""
            base = sensor_base(bag, own or "base_link", frame, p, world) if frame else own or "base_link"
            source: dict[str, Any] = {"kind": "rosbag", "path": os.path.abspath(p), "odometry": odom, "scan": scan}
            if image is not None:
                source.update(image=image, camera_info=info)
                if info is None:
                    warn_once(f"{p}: {image} has no {CAMERA_INFO} beside it: the config's camera needs its "
                              f"intrinsics: give source.camera_info its topic, or the measurement's "
                              f"{', '.join(INTRINSICS)}")
            source.update(ground_truth=truth, base_frame=base)
            runnable(bag, source, frame if scan is not None else "")
            config = {"seed": 1, "source": source}
            if scan is not None:
                config.update(laser_run(sensor))
            else:
                config.update(CAMERA_RUN if image is not None else ODOMETRY_RUN)
    return {"path": str(p), "messages": sum(t["messages"] for t in topics), "start_s": span[0], "end_s": span[1],
            "topics": topics, "config": config}


def runnable(bag: Bag, source: dict[str, Any], laser_frame: str) -> None:
    """What the printed `source` section needs to run, added to it: with no transform from its base frame to
    the scans' `laser_frame`, `laser_mount` [0, 0, 0] (the laser at the base frame, as `sensor_base` says); with
    header stamps that are all 0 or jump back on any topic the run times, `stamps: record` (said once)."""
    if laser_frame:
        try:
            bag.mount(source["base_frame"], laser_frame)
        except ConfigError:
            source["laser_mount"] = [0.0, 0.0, 0.0]
    for topic in (source["odometry"], source["scan"], source.get("image")):
        try:
            if topic is not None and "stamps" not in source:
                bag.stamped(topic)
        except ConfigError as exc:
            source["stamps"] = "record"
            warn_once(f"{exc} (the config printed does)")


def sensor_base(bag: Bag, own: str, frame: str, where: Path, world: set[str] | None = None) -> str:
    """The frame to take the mounts on for a sensor whose messages are in `frame`: the odometry's frame `own`
    where the transforms reach `frame` from it, else the root of the tree above `frame` (base_footprint above
    base_link above laser) below the fixed frames (`world`: the odometry's own frame_id, and map, odom, world,
    earth); with no transform to `frame` at all, `own`, and a warning that the run needs the mount given."""
    up = ancestors(bag.transforms(), frame)
    fixed = (world or set()) | {"map", "odom", "world", "earth"}
    up = up[:next((i for i, f in enumerate(up) if f in fixed), len(up))]
    if own.lstrip("/") in up:
        return own
    if len(up) > 1:
        return up[-1]
    warn_once(f"{where}: no transform reaches the sensor's frame {frame} on {' or '.join(TF_TOPICS)}: the run "
              "needs its mount in the config (a laser's source.laser_mount, which the printed config sets to "
              "[0, 0, 0], the laser at the base frame: measure it and set it; a camera's measurement.x, y, height, "
              "yaw_deg and pitch_deg)")
    return own


def laser_run(scan: Any) -> dict[str, Any]:
    """LASER_RUN with the scans' field of view (angle_min to angle_max) and the usable range at most the scanner's
    range_max (the corners of configs/intel.yaml stay within its 15 m)."""
    fov = round(float(np.rad2deg(scan.angle_max - scan.angle_min)), 1)
    fov = min(fov, 360.0)
    reach = min(float(scan.range_max), LASER_RUN["measurement"]["max_range"]) if np.isfinite(scan.range_max) and \
        scan.range_max > 0 else LASER_RUN["measurement"]["max_range"]
    run = {k: dict(v) for k, v in LASER_RUN.items()}
    run["measurement"].update(max_range=reach, fov_deg=fov if fov != int(fov) else int(fov))
    run["sensor"].update(max_range_m=reach, extractor={**LASER_RUN["sensor"]["extractor"], "max_return_m": reach})
    return run


class RosbagOptions(SourceOptions):
    kind: str = Field("rosbag", description="this source")
    path: str | None = Field(None, description="a ROS 1 .bag file or a ROS 2 bag folder (sqlite3 or MCAP storage); "
                             "required")
    odometry: str = Field("/odom", description="the odometry topic: nav_msgs/msg/Odometry (controls from "
                          "consecutive poses) or geometry_msgs/msg/TwistStamped (speed and turn rate); a step each")
    scan: str | None = Field("/scan", description="the sensor_msgs/msg/LaserScan topic (null: none)")
    image: str | None = Field(None, description="the camera's sensor_msgs/msg/Image or CompressedImage topic, for "
                              "the camera sensor (null: none)")
    camera_info: str | None = Field(None, description="the sensor_msgs/msg/CameraInfo topic of the intrinsics "
                                    "(default: camera_info beside the image topic: /camera/camera_info for "
                                    "/camera/image_raw and /camera/image_raw/compressed)")
    ground_truth: str | None = Field(None, description="the ground truth: a geometry_msgs/msg/PoseStamped, "
                                     "PoseWithCovarianceStamped or nav_msgs/msg/Odometry topic, or "
                                     "sensor_msgs/msg/NavSatFix fixes (east-north around the first; null: none)")
    base_frame: str = Field("base_link", description="the vehicle's frame, which the sensors' mounts are taken on "
                            "and the odometry is read as (Odometry's child_frame_id, TwistStamped's frame_id: keep "
                            "them the same frame); the unicycle motion has no sideways part, so a base_frame away "
                            "from the turning centre (the middle of the driven wheels) loses the odometry's sideways "
                            "motion in turns")
    laser_mount: tuple[float, float, float] | None = Field(
        None, description="the laser's [x, y, yaw] on base_frame [m, m, rad] (default: from /tf_static or /tf; the "
        "run records the one it read)")
    stamps: Literal["header", "record"] = Field(
        "header", description="the messages' times: their header stamps, or the times the bag recorded them (for "
        "a bag whose publishers did not stamp them, or whose clock jumped)")


class RosbagSource(Source):
    kind = "rosbag"
    Options = RosbagOptions

    def __init__(self, options: RosbagOptions, config):
        super().__init__(options, config)
        if options.path is None:
            raise ConfigError("source.path: give the bag's path (a ROS 1 .bag file or a ROS 2 bag folder)")
        path = input_path(options.path, "a ROS bag (source.path)")
        self.laser_mount: tuple[float, ...] | None = None
        where, self.path = str(path), path
        self.camera: dict[str, float | int] = {}
        self.image_of: dict[int, int] = {}  # image message (in the bag's order) -> the step it belongs to
        self.truth: np.ndarray | None = None
        self.start: np.ndarray | None = None
        self._reference: tuple[np.ndarray, np.ndarray] | None = None
        with Bag(path) as bag:
            kind = bag.topic(options.odometry, "source.odometry", (ODOMETRY, TWIST))
            t, msgs = bag.stamped(options.odometry, options.stamps)
            values = [planar(m.pose.pose) if kind == ODOMETRY else (float(m.twist.linear.x), float(m.twist.angular.z))
                      for m in msgs]
            if not len(t):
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
            if options.image is not None:
                self._read_camera(bag, where, config)
            if options.ground_truth is not None:
                self._read_truth(bag, where)

    def _read_scans(self, bag: Bag, where: str) -> None:
        o = self.options
        ts, msgs = bag.stamped(o.scan, o.stamps)
        if not msgs:
            raise ConfigError(f"{where}: no messages on {o.scan} (source.scan)")
        mount = o.laser_mount if o.laser_mount is not None else bag.mount(o.base_frame, msgs[0].header.frame_id)
        self.laser_mount = tuple(float(v) for v in mount)
        for k, i in self.in_steps(ts, where, f"scans on {o.scan}"):
            m = msgs[i]
            r = np.asarray(m.ranges, float)
            r = np.where(np.isfinite(r) & (r >= m.range_min) & (r <= m.range_max), r, np.inf)  # else no return
            inten = np.asarray(m.intensities, float) if len(m.intensities) == len(r) else None
            self.scans[k].append(Scan(float(ts[i]), r, float(m.angle_min), float(m.angle_max), tuple(mount),
                                      inten))

    def in_steps(self, ts: np.ndarray, where: str, what: str) -> Iterator[tuple[int, int]]:
        """(step, message) for each message stamped `ts` in the odometry's span, in time order: the step whose span
        (t[k-1], t[k]] holds it. The others are dropped, said once where some lie more than the odometry's median
        interval before its first message or after its last (a sensor that starts a little before the odometry,
        or stops a little after, loses nothing a user would miss)."""
        order = ordered_times(ts, where, what)
        t = ts[order]
        inside = order[(t >= self.t[0]) & (t <= self.t[-1])]
        gap = float(np.median(np.diff(self.t))) if len(self.t) > 1 else 0.0  # its typical interval
        far = int(np.sum(t < self.t[0] - gap) + np.sum(t > self.t[-1] + gap))
        if far:
            dropped(where, len(order) - len(inside), len(order), what, "outside the odometry's span")
        for i in inside:
            yield int(np.searchsorted(self.t, ts[i], side="left")), int(i)

    def _read_camera(self, bag: Bag, where: str, config: Any) -> None:
        """The images' steps (the last image of a step's span; the others dropped, said once), the intrinsics of
        the first CameraInfo and the camera's mount from the transforms, for `resolve_config`."""
        o = self.options
        if config is not None and not isinstance(config.measurement, Camera):
            raise ConfigError("source.image needs measurement.model: camera and sensor.kind: camera")
        self.image_type = bag.topic(o.image, "source.image", (IMAGE, COMPRESSED))
        info_topic, info = self.camera_info_topic(), None
        cam = config.measurement if config is not None else None
        if info_topic in bag.types or cam is None or not all(k in cam.model_fields_set for k in INTRINSICS):
            try:
                bag.topic(info_topic, "source.camera_info", (CAMERA_INFO,))
            except ConfigError as exc:
                raise ConfigError(f"{exc}; the camera's intrinsics come from a {CAMERA_INFO}: give "
                                  "source.camera_info its topic, or set the measurement's "
                                  f"{', '.join(INTRINSICS)}") from None
            info = next(bag.messages(info_topic), None)
            if info is None:
                raise ConfigError(f"{where}: no messages on {info_topic} (source.camera_info)")
            self.camera = intrinsics(info, f"{where}: {info_topic}")
        size = (self.camera["width"], self.camera["height_px"]) if info is not None else (cam.width, cam.height_px)
        ts, msgs = bag.stamped(o.image, o.stamps)
        first = msgs[0] if msgs else None
        del msgs  # the images are read again as the steps reach them (`images`)
        if first is None:
            raise ConfigError(f"{where}: no messages on {o.image} (source.image)")
        h, w = grey_image(first, self.image_type, f"{where}: {o.image}").shape  # its encoding, its size
        if (w, h) != size:
            raise ConfigError(f"{where}: {o.image}'s images are {w}x{h} but "
                              f"{info_topic if info is not None else 'measurement.width, height_px'} says "
                              f"{size[0]}x{size[1]}; they are of other cameras")
        pairs = list(self.in_steps(np.array(ts), where, f"images on {o.image}"))
        last = dict(pairs)  # step -> its last image (pairs are in time order)
        self.image_of = {i: k for k, i in last.items()}
        dropped(where, len(pairs) - len(last), len(pairs), f"images on {o.image}",
                "more than one in a step's span: the last is kept; publish odometry at least as often")
        frame = first.header.frame_id or (info.header.frame_id if info is not None else "")
        t, R = bag.frame_pose(o.base_frame, frame, "the images' frame", "the camera's measurement.x, y, height, "
                              "yaw_deg and pitch_deg")
        axis = R[:, 2]  # the optical axis (z of an optical frame: x right, y down, z forward, REP 103)
        self.camera_mount = {"x": float(t[0]), "y": float(t[1]), "height": float(t[2]),
                             "yaw_deg": float(np.rad2deg(np.arctan2(axis[1], axis[0]))) + 0.0,
                             "pitch_deg": float(np.rad2deg(np.arctan2(-axis[2], np.hypot(axis[0], axis[1])))) + 0.0}

    def camera_info_topic(self) -> str:
        """`source.camera_info`, or camera_info beside the image topic."""
        o = self.options
        image = o.image.removesuffix("/compressed")  # image_transport's topic of the same camera
        return o.camera_info or f"{image.rsplit('/', 1)[0]}/camera_info"

    def _read_truth(self, bag: Bag, where: str) -> None:
        """A pose topic as each step's truth (interpolated at the step's time), or as the reference at its own times
        where it does not span every step; NavSatFix fixes as the reference (east-north, aligned)."""
        o = self.options
        kind = bag.topic(o.ground_truth, "source.ground_truth", TRUTH)
        what = f"messages on {o.ground_truth}"
        ts, msgs = bag.stamped(o.ground_truth, o.stamps)
        if kind == NAV_SAT_FIX:
            fix = [i for i, m in enumerate(msgs)
                   if m.status.status >= 0 and np.isfinite([m.latitude, m.longitude]).all()]
            ts, msgs = ts[fix], [msgs[i] for i in fix]
        if not msgs:
            raise ConfigError(f"{where}: no messages on {o.ground_truth} (source.ground_truth)"
                              + (" with a fix" if kind == NAV_SAT_FIX else ""))
        keep = ordered_times(ts, where, what)
        ts, msgs = ts[keep], [msgs[i] for i in keep]
        if kind == NAV_SAT_FIX:
            xy = east_north(*np.array([(m.latitude, m.longitude, m.altitude) for m in msgs], float).T)
            self._reference, self.align_reference = (ts, xy), True
            return
        poses = np.array([planar(m.pose if kind == POSE else m.pose.pose) for m in msgs])
        inside = (self.t >= ts[0]) & (self.t <= ts[-1])
        truth = interpolate(ts, poses, self.t[inside])
        if inside.all():
            self.truth = truth
        else:  # scored at its own times, within the run's
            self._reference = (ts, poses[:, :2])
        self.start = truth[0] if inside[0] else None
        self.align_reference = not inside[0]  # without the first step's truth, the run starts in its own frame

    def resolve_config(self, config):
        """The laser's mount read from the transforms as `source.laser_mount` (the run records it); the camera's
        intrinsics and image size from the CameraInfo, its mount (x, y, height, yaw_deg,
        pitch_deg) from the transforms, where the config leaves them out; intrinsics it sets must agree (within
        1e-3 px)."""
        if self.laser_mount is not None and self.options.laser_mount is None:  # recorded as the run read it
            config = config.model_copy(update={"source": config.source.model_copy(
                update={"laser_mount": list(self.laser_mount)})})
        if self.laser_mount is not None:
            config = sensor_at_mount(config, self.laser_mount, "source.laser_mount or the transforms")
        if self.options.image is None:
            return config
        cam = config.measurement
        info = self.camera_info_topic()
        wrong = [f"measurement.{k} is {getattr(cam, k):g} but {info} says {v:g}" for k, v in self.camera.items()
                 if k in cam.model_fields_set and abs(getattr(cam, k) - v) > 1e-3]
        if wrong:
            raise ConfigError(f"{'; '.join(wrong)}; remove those keys from the config to take them from the bag")
        fill = {k: v for k, v in {**self.camera, **self.camera_mount}.items() if k not in cam.model_fields_set}
        return config.model_copy(update={"measurement": cam.model_copy(update=fill)}) if fill else config

    def initial_pose(self) -> np.ndarray:
        """The ground truth's pose at the first step, where it has one; else the origin (the run's frame starts at
        the first odometry message)."""
        return np.zeros(3) if self.start is None else self.start.copy()

    def reference(self) -> tuple[np.ndarray, np.ndarray] | None:
        return self._reference

    def length(self) -> int:
        return len(self.t)

    def carries_ids(self) -> bool:
        """Scans and images only: a laser or camera sensor's features, which have no ids (the camera's are its
        own tracks)."""
        return False

    def images(self) -> Iterator[tuple[int, np.ndarray]]:
        """(step, grey image) for each image kept, read from the bag as the steps reach it."""
        o = self.options
        with Bag(self.path) as bag:
            for i, m in enumerate(bag.messages(o.image)):
                if i in self.image_of:
                    yield self.image_of[i], grey_image(m, self.image_type, f"{bag.path}: {o.image}")

    def steps(self) -> Iterator[Step]:
        frames = self.images() if self.image_of else iter(())
        nxt = next(frames, None)  # the bag's images are in time order (ordered_times): their steps only grow
        for k in range(len(self.t)):
            image = None
            if nxt is not None and nxt[0] == k:
                image, nxt = nxt[1], next(frames, None)
            yield Step(t=float(self.t[k]), controls=self.u[k - 1:k] if k else np.zeros((0, 3)), z=np.zeros((0, 2)),
                       truth=None if self.truth is None else self.truth[k].copy(),
                       raw=raw(**{LASER: self.scans[k] if self.options.scan is not None else None,
                                  CAMERA: image}))


def planar(pose: Any) -> tuple[float, float, float]:
    """A geometry_msgs/Pose as (x, y, heading)."""
    return float(pose.position.x), float(pose.position.y), yaw(pose.orientation)


def interpolate(ts: np.ndarray, poses: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Poses (N, 3) stamped ts at times t within them: linear in x, y and the unwrapped heading (as the UTIAS
    source takes its Vicon truth at the steps)."""
    th = wrap_angle(np.interp(t, ts, np.unwrap(poses[:, 2])))
    return np.column_stack([np.interp(t, ts, poses[:, 0]), np.interp(t, ts, poses[:, 1]), th])


@hookimpl
def register_sources(register):
    register(RosbagSource)
