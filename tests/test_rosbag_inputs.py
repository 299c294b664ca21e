"""The bag source's cameras and ground truth on bags written here with rosbags from real data: KITTI frames as
Image (and CompressedImage PNG) with CameraInfo, the camera's transform, the native source's odometry as
TwistStamped and its poses as PoseStamped give the KITTI source's run; UTIAS odometry as TwistStamped gives the
UTIAS source's dead reckoning; NavSatFix fixes against hand-derived distances; one line for each bad camera bag."""

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from test_rosbag_source import nanoseconds

from conftest import dataset, need
from slamcore.config import load_config
from slamcore.errors import ConfigError
from slamcore.plugins import get_registry
from slamcore.session import open_source
from slamcore.sources.geodesy import E2, A, east_north
from slamcore.sources.rosbag import RosbagOptions, RosbagSource, rotation

rosbags = pytest.importorskip("rosbags")
from rosbags.rosbag2 import Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

STORE = get_typestore(Stores.ROS2_HUMBLE)
T = STORE.types
SEQ = dataset("kitti-odometry-snippets", "seq06_frames000-050")
UTIAS = dataset("utias-mrclam", "MRCLAM_Dataset6")
FRAMES = 10
OPTICAL = (-0.5, 0.5, -0.5, 0.5)  # base_link (x forward, z up) -> an optical frame (z forward, y down): REP 103
RUN = ("--set", "output.sinks.plot=false", "--set", "output.sinks.mcap=false")


class BagWriter:
    """A ROS 2 bag (sqlite3) written a message at a time, a connection per topic as it first comes."""

    def __init__(self, path: Path):
        self.path, self.writer, self.conns = path, Writer(path, version=9), {}

    def __enter__(self) -> "BagWriter":
        self.writer.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.writer.close()

    def write(self, topic: str, msgtype: str, ns: int, msg: Any) -> None:
        if topic not in self.conns:
            self.conns[topic] = self.writer.add_connection(topic, msgtype, typestore=STORE)
        self.writer.write(self.conns[topic], ns, STORE.serialize_cdr(msg, msgtype))


def header(ns: int, frame: str):
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                                    frame_id=frame)


def vec(x: float = 0.0, y: float = 0.0, z: float = 0.0):
    return T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)


def quat(x: float, y: float, z: float, w: float):
    return T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w)


def heading(yaw: float):
    return quat(0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2)))


def twist(ns: int, v: float, w: float):
    return T["geometry_msgs/msg/TwistStamped"](header=header(ns, "base_link"),
                                               twist=T["geometry_msgs/msg/Twist"](linear=vec(x=v), angular=vec(z=w)))


def pose_stamped(ns: int, x: float, y: float, yaw: float):
    return T["geometry_msgs/msg/PoseStamped"](header=header(ns, "map"), pose=T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0), orientation=heading(yaw)))


def tf_static(ns: int, child: str, xyz: tuple[float, float, float], q: tuple[float, float, float, float]):
    tr = T["geometry_msgs/msg/TransformStamped"](header=header(ns, "base_link"), child_frame_id=child,
                                                 transform=T["geometry_msgs/msg/Transform"](
                                                     translation=vec(*xyz), rotation=quat(*q)))
    return T["tf2_msgs/msg/TFMessage"](transforms=[tr])


def camera_info(ns: int, P0: np.ndarray, width: int, height: int, d: tuple[float, ...] = (0.0,) * 5):
    K = np.array([P0[0, 0], 0.0, P0[0, 2], 0.0, P0[1, 1], P0[1, 2], 0.0, 0.0, 1.0])
    return T["sensor_msgs/msg/CameraInfo"](
        header=header(ns, "camera"), height=height, width=width, distortion_model="plumb_bob",
        d=np.array(d, float), k=K, r=np.eye(3).ravel(), p=P0.ravel().astype(float), binning_x=0, binning_y=0,
        roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))


def image(ns: int, pixels: np.ndarray, encoding: str = "mono8"):
    """An Image of (H, W[, C]) pixels, uint8 or (mono16) uint16, rows unpadded."""
    data = np.ascontiguousarray(pixels).view(np.uint8).ravel()
    h = pixels.shape[0]
    return T["sensor_msgs/msg/Image"](header=header(ns, "camera"), height=h, width=pixels.shape[1],
                                      encoding=encoding, is_bigendian=0, step=data.size // h, data=data)


def compressed(ns: int, pixels: np.ndarray):
    import cv2

    png = cv2.imencode(".png", pixels)[1].ravel()
    return T["sensor_msgs/msg/CompressedImage"](header=header(ns, "camera"), format="png", data=png)


def kitti(frames: int = FRAMES):
    """The native KITTI source over the first `frames` frames, as configs/kitti.yaml sets it."""
    cfg = load_config("configs/kitti.yaml", [f"source.path={need(SEQ)}", f"source.frames={frames}"])
    return open_source(cfg, get_registry())


def write_kitti_bag(path: Path, frames: int = FRAMES, *, compress: bool = False, info: bool = True,
                    d: tuple[float, ...] = (0.0,) * 5, encoding: str = "mono8", tf: bool = True) -> Path:
    """KITTI's frames as /camera/image_raw (mono8 Image, or /camera/image_raw/compressed PNG), /camera/camera_info
    (K of calib.txt's P0), the camera 1.65 m over base_link looking ahead (/tf_static), the native source's
    made-up odometry as /odom TwistStamped (frame k's reading holds to frame k + 1) and its poses as
    /ground_truth PoseStamped, all at the frames' stamps."""
    import cv2

    src = kitti(frames)
    odo = src.odometry()
    ns = [nanoseconds(t) for t in src.times]
    with BagWriter(path) as w:
        if tf:
            w.write("/tf_static", "tf2_msgs/msg/TFMessage", ns[0], tf_static(ns[0], "camera", (0.0, 0.0, 1.65),
                                                                              OPTICAL))
        for k, (n, p) in enumerate(zip(ns, src.images, strict=True)):
            pixels = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
            if encoding == "mono16":
                pixels = pixels.astype(np.uint16) * 257
            if info:
                w.write("/camera/camera_info", "sensor_msgs/msg/CameraInfo", n,
                        camera_info(n, src.P0, pixels.shape[1], pixels.shape[0], d))
            if compress:
                w.write("/camera/image_raw/compressed", "sensor_msgs/msg/CompressedImage", n, compressed(n, pixels))
            else:
                w.write("/camera/image_raw", "sensor_msgs/msg/Image", n, image(n, pixels, encoding))
            v, om = odo[k, :2] if k < len(odo) else (0.0, 0.0)
            w.write("/odom", "geometry_msgs/msg/TwistStamped", n, twist(n, float(v), float(om)))
            w.write("/ground_truth", "geometry_msgs/msg/PoseStamped", n, pose_stamped(n, *map(float, src.truth[k])))
    return path


def bag_config(tmp_path: Path, source: dict[str, Any], base: str = "configs/kitti.yaml") -> Path:
    """`base` with its source section replaced by a rosbag source."""
    cfg = yaml.safe_load(Path(base).read_text())
    cfg["source"] = {"kind": "rosbag", "scan": None, **source}
    out = tmp_path / f"bag-{len(list(tmp_path.glob('bag-*.yaml')))}.yaml"
    out.write_text(yaml.safe_dump(cfg))
    return out


def tum(path: Path) -> np.ndarray:
    return np.loadtxt(path, ndmin=2)


SCORES = ("steps", "observations", "ate_rmse_m", "dead_reckoning_ate_rmse_m", "ate_se2_aligned_rmse_m",
          "pose_nees_mean", "max_jump_m", "resamples")


@pytest.mark.parametrize("compress", [False, True])
def test_a_kitti_bag_gives_the_kitti_sources_run(cli, tmp_path, compress):
    """KITTI's first frames as a bag (mono8 Image, or CompressedImage PNG: lossless) run the camera sensor to the
    KITTI source's trajectory (1e-9 m), ground truth and summary figures: the intrinsics come from CameraInfo, the
    camera's mount from /tf_static, the truth (and so the start pose) from /ground_truth."""
    import json

    bag = write_kitti_bag(tmp_path / "kitti", compress=compress)
    over = ("--set", "filter.particles=16", *RUN)
    r = cli("run", "configs/kitti.yaml", "--out", str(tmp_path / "native"), "--set", f"source.path={need(SEQ)}",
            "--set", f"source.frames={FRAMES}", *over)
    assert r.returncode == 0, r.stderr
    topic = "/camera/image_raw/compressed" if compress else "/camera/image_raw"
    cfg = bag_config(tmp_path, {"path": str(bag), "odometry": "/odom", "image": topic,
                                "ground_truth": "/ground_truth"})
    r = cli("run", str(cfg), "--out", str(tmp_path / "bag"), *over)
    assert r.returncode == 0, r.stderr
    for name in ("trajectory.tum", "groundtruth.tum", "dead_reckoning.tum"):
        a, b = (tum(tmp_path / d / name) for d in ("native", "bag"))
        assert a.shape == b.shape == (FRAMES, 8) and np.abs(a - b).max() <= 1e-9, name
    a, b = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("native", "bag"))
    assert a["observations"] > 0 and a["ate_rmse_m"] is not None
    for key in SCORES:
        assert b[key] == pytest.approx(a[key], abs=1e-9), key


def test_an_imported_camera_bag_replays_the_same_run(cli, tmp_path):
    """`slamcore import rosbag` of a camera bag logs its images (lossless PNG) and the resolved camera; the replay
    runs the camera sensor on the same pixels to the bag's trajectory, to the byte."""
    bag = write_kitti_bag(tmp_path / "kitti")
    cfg = bag_config(tmp_path, {"path": str(bag), "odometry": "/odom", "image": "/camera/image_raw"})
    over = ("--set", "filter.particles=16", "--set", "output.sinks.plot=false")
    r = cli("import", "rosbag", str(bag), "-o", str(tmp_path / "k.mcap"), "--config", str(cfg))
    assert r.returncode == 0, r.stderr
    r = cli("run", str(cfg), "--out", str(tmp_path / "bag"), *over)
    assert r.returncode == 0, r.stderr
    r = cli("replay", str(tmp_path / "k.mcap"), "--config", str(cfg), "--out", str(tmp_path / "mcap"), *over)
    assert r.returncode == 0, r.stderr
    a, b = ((tmp_path / d / "trajectory.tum").read_bytes() for d in ("bag", "mcap"))
    assert a == b and len(a.splitlines()) == FRAMES


def test_the_camera_comes_from_camera_info_and_tf_unless_the_config_sets_it(tmp_path):
    """resolve_config fills the Camera's intrinsics (CameraInfo's K), image size and mount (an optical frame at
    (0.2, -0.1, 1.2) turned 90 deg left and tilted 10 deg down: by hand, yaw_deg 90 and pitch_deg 10); the
    config's own mount wins, its intrinsics must agree."""
    write_kitti_bag(tmp_path / "kitti", frames=2, tf=False)
    c, s = np.cos(np.deg2rad([45, 5])), np.sin(np.deg2rad([45, 5]))
    q = qmul(qmul((0.0, 0.0, s[0], c[0]), (0.0, s[1], 0.0, c[1])), OPTICAL)  # yaw 90, pitch 10 down, optical
    with BagWriter(tmp_path / "tf") as w:
        w.write("/tf_static", "tf2_msgs/msg/TFMessage", 0, tf_static(0, "camera", (0.2, -0.1, 1.2), q))
    merged = merge(tmp_path / "kitti", tmp_path / "tf", tmp_path / "merged")
    cfg = load_config("configs/kitti.yaml", [f"source.path={need(SEQ)}"])
    src = RosbagSource(RosbagOptions(path=str(merged), odometry="/odom", scan=None, image="/camera/image_raw"), cfg)
    cam = src.resolve_config(cfg).measurement
    P0 = kitti(2).P0
    assert (cam.fku, cam.fkv, cam.cu, cam.cv) == (P0[0, 0], P0[1, 1], P0[0, 2], P0[1, 2])
    assert (cam.width, cam.height_px) == (1226, 370)
    assert (cam.x, cam.y) == pytest.approx((0.2, -0.1), abs=1e-12)
    assert (cam.yaw_deg, cam.pitch_deg) == pytest.approx((90.0, 10.0), abs=1e-9)
    assert np.allclose(cam.mounting()[2], rotation(quat(*q)), atol=1e-12)  # the model's axes are the transform's
    assert cam.height == 1.65  # configs/kitti.yaml sets it: the config wins over the transform's 1.2
    wrong = load_config("configs/kitti.yaml", [f"source.path={need(SEQ)}", "measurement.fku=700"])
    with pytest.raises(ConfigError, match=r"measurement\.fku is 700 but /camera/camera_info says 707\.091"):
        src.resolve_config(wrong)


def qmul(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, float, float, float]:
    """The Hamilton product a b of quaternions (x, y, z, w): rotation b, then a."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def merge(a: Path, b: Path, out: Path) -> Path:
    """The messages of bags a and b in one bag."""
    from rosbags.highlevel import AnyReader

    with AnyReader([a, b], default_typestore=STORE) as r, BagWriter(out) as w:
        for conn, ns, data in r.messages():
            if conn.topic not in w.conns:
                w.conns[conn.topic] = w.writer.add_connection(conn.topic, conn.msgtype, typestore=STORE)
            w.writer.write(w.conns[conn.topic], ns, data)
    return out


def ros1_copy(src: Path, dst: Path) -> Path:
    """A ROS 2 bag's messages in a ROS 1 bag, in Noetic's types (headers with seq, CameraInfo's K and D)."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.typesys import get_types_from_msg

    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    N = store.types

    def hdr(h):
        stamp = N["builtin_interfaces/msg/Time"](sec=h.stamp.sec, nanosec=h.stamp.nanosec)
        return N["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=h.frame_id)

    with AnyReader([src], default_typestore=STORE) as r, Writer1(dst) as w:
        conns = {}
        for conn, ns, data in r.messages():
            m = r.deserialize(data, conn.msgtype)
            if conn.msgtype == "sensor_msgs/msg/CameraInfo":
                roi = N["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                            do_rectify=False)
                m = N[conn.msgtype](header=hdr(m.header), height=m.height, width=m.width,
                                    distortion_model=m.distortion_model, D=m.d, K=m.k, R=m.r, P=m.p, binning_x=0,
                                    binning_y=0, roi=roi)
            elif conn.msgtype == "tf2_msgs/msg/TFMessage":
                m = N[conn.msgtype](transforms=[N["geometry_msgs/msg/TransformStamped"](
                    header=hdr(tr.header), child_frame_id=tr.child_frame_id, transform=tr.transform)
                    for tr in m.transforms])
            else:
                m.header = hdr(m.header)
            if conn.topic not in conns:
                conns[conn.topic] = w.add_connection(conn.topic, conn.msgtype, typestore=store)
            w.write(conns[conn.topic], ns, store.serialize_ros1(m, conn.msgtype))
    return dst


def test_a_ros1_camera_bag_reads_as_the_ros2_one(tmp_path):
    """The same frames, CameraInfo (ROS 1 names its matrices K and D) and transform in a ROS 1 bag: the same
    images, intrinsics and mount as from the ROS 2 bag."""
    ros2 = write_kitti_bag(tmp_path / "ros2", frames=3)
    ros1 = ros1_copy(ros2, tmp_path / "ros1.bag")
    cfg = load_config("configs/kitti.yaml", [f"source.path={need(SEQ)}"])
    a, b = (RosbagSource(RosbagOptions(path=str(p), odometry="/odom", scan=None, image="/camera/image_raw"), cfg)
            for p in (ros2, ros1))
    assert a.resolve_config(cfg).measurement == b.resolve_config(cfg).measurement
    steps = list(zip(a.steps(), b.steps(), strict=True))
    assert len(steps) == 3 and all(np.array_equal(sa.raw["camera"], sb.raw["camera"]) and sa.t == sb.t
                                   for sa, sb in steps)


def test_a_colour_image_is_made_grey():
    """rgb8 (the grey frame in three equal channels) is the grey frame again: 0.299 + 0.587 + 0.114 = 1."""
    from slamcore.sources.ros_images import grey_image

    grey = np.arange(24, dtype=np.uint8).reshape(4, 6) * 10
    for enc, pixels in (("rgb8", np.repeat(grey[:, :, None], 3, 2)), ("mono8", grey),
                        ("bgra8", np.concatenate([np.repeat(grey[:, :, None], 3, 2),
                                                  np.full((4, 6, 1), 255, np.uint8)], 2))):
        assert np.array_equal(grey_image(image(0, pixels, enc), "sensor_msgs/msg/Image", "x"), grey), enc
    padded = image(0, np.pad(grey, ((0, 0), (0, 2))))  # rows of 8 bytes holding 6 pixels
    padded.width = 6
    assert np.array_equal(grey_image(padded, "sensor_msgs/msg/Image", "x"), grey)


def write_utias_bag(path: Path, src: Any) -> Path:
    """UTIAS robot 1's odometry over the source's window as /odom TwistStamped: a message at each reading's time
    where it changes and at each of the source's step times (the reading in force there: the cuts of the UTIAS
    source's control rows, `slamcore.sources.piecewise_controls`), and its Vicon poses as /ground_truth
    PoseStamped."""
    t0, T_ = src.window[0], src.step_times()
    odo, gt = src.odo, src.gt
    changed = np.r_[True, np.any(odo[1:, 1:] != odo[:-1, 1:], axis=1)]  # a repeated reading holds anyway
    inside = changed & (odo[:, 0] > t0) & (odo[:, 0] < T_[-1])
    times = np.unique(np.concatenate([[t0], odo[inside, 0], T_]))
    reading = odo[np.clip(np.searchsorted(odo[:, 0], times, side="right") - 1, 0, len(odo) - 1), 1:3]
    with BagWriter(path) as w:
        for t, (v, om) in zip(times, reading, strict=True):
            n = nanoseconds(t)
            w.write("/odom", "geometry_msgs/msg/TwistStamped", n, twist(n, float(v), float(om)))
        for t, x, y, th in gt[(gt[:, 0] >= t0 - 1) & (gt[:, 0] <= T_[-1] + 1)]:
            n = nanoseconds(t)
            w.write("/ground_truth", "geometry_msgs/msg/PoseStamped", n, pose_stamped(n, x, y, th))
    return path


def test_utias_odometry_as_twist_stamped_gives_the_utias_sources_dead_reckoning(cli, tmp_path):
    """UTIAS robot 1's first 30 s: its odometry as TwistStamped and its Vicon truth as PoseStamped give, at the
    native source's step times, the UTIAS source's dead reckoning and ground truth to 1e-9 m. The barcode sightings
    have no standard ROS message, so the bag has no observations: what is compared is dead reckoning (the
    integrated odometry from the truth's start pose), not the filter's estimate."""
    over = ["source.duration_s=30", "source.max_step_s=1000"]  # steps at sightings only: their times are ms
    cfg = load_config("configs/utias.yaml", [f"source.path={need(UTIAS)}", *over])
    bag = write_utias_bag(tmp_path / "utias", open_source(cfg, get_registry()))
    r = cli("run", "configs/utias.yaml", "--out", str(tmp_path / "native"), "--set", f"source.path={UTIAS}",
            *[a for o in over for a in ("--set", o)], "--set", "filter.particles=4", *RUN)
    assert r.returncode == 0, r.stderr
    bag_cfg = bag_config(tmp_path, {"path": str(bag), "odometry": "/odom", "ground_truth": "/ground_truth"},
                         "configs/utias.yaml")
    r = cli("run", str(bag_cfg), "--out", str(tmp_path / "bag"), "--set", "filter.particles=4",
            "--set", "filter.association.method=ml", *RUN)
    assert r.returncode == 0, r.stderr
    for name in ("dead_reckoning.tum", "groundtruth.tum"):
        a, b = (tum(tmp_path / d / name) for d in ("native", "bag"))
        at = np.searchsorted(b[:, 0], a[:, 0])
        assert len(a) > 50 and np.abs(b[at, 0] - a[:, 0]).max() < 1e-6  # every native step is a bag step
        assert np.abs(b[at, 1:3] - a[:, 1:3]).max() <= 1e-9, name


def test_infos_config_of_a_bag_of_odometry_alone_runs_it(cli, tmp_path):
    """A bag of odometry and ground truth only (UTIAS's TwistStamped and Vicon poses): the config info prints runs
    (no sensor, so no landmark ids: association by maximum likelihood, with nothing to associate) and gives the
    UTIAS source's dead reckoning (the odometry as recorded: the printed motion has no scale calibration)."""
    over = ["source.duration_s=30", "source.max_step_s=1000"]
    cfg = load_config("configs/utias.yaml", [f"source.path={need(UTIAS)}", *over])
    bag = write_utias_bag(tmp_path / "utias", open_source(cfg, get_registry()))
    only = cli("info", str(bag), "--config-only")
    assert only.returncode == 0 and not only.stderr, only.stderr
    (tmp_path / "info.yaml").write_text(only.stdout)
    r = cli("run", str(tmp_path / "info.yaml"), "--out", str(tmp_path / "run"), "--set", "filter.particles=4", *RUN)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["steps"] > 50 and s["observations"] == 0 and s["ate_rmse_m"] is not None
    native = cli("run", "configs/utias.yaml", "--out", str(tmp_path / "native"), "--set", f"source.path={UTIAS}",
                 *[a for o in over for a in ("--set", o)], "--set", "filter.particles=4", "--set", "motion.scale=[1,1]",
                 *RUN)
    assert native.returncode == 0, native.stderr
    a, b = (tum(tmp_path / d / "dead_reckoning.tum") for d in ("native", "run"))
    at = np.searchsorted(b[:, 0], a[:, 0])
    assert np.abs(b[at, 1:3] - a[:, 1:3]).max() <= 1e-9


def test_info_of_a_bag_whose_odom_is_of_another_type_names_it(cli, tmp_path):
    """/odom as PoseStamped: no odometry topic, and the line says what /odom is."""
    with BagWriter(tmp_path / "posed") as w:
        for k in range(1, 4):
            w.write("/odom", "geometry_msgs/msg/PoseStamped", k * 10**9, pose_stamped(k * 10**9, 0.1 * k, 0.0, 0.0))
    r = cli("info", str(tmp_path / "posed"), "--config-only")
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [
        f"slamcore: error: {tmp_path / 'posed'}: no nav_msgs/msg/Odometry or geometry_msgs/msg/TwistStamped topic "
        "(/odom is geometry_msgs/msg/PoseStamped): source.kind: rosbag needs one"], r.stderr


def test_navsatfix_east_north_against_hand_derived_distances(tmp_path):
    """0.001 deg of latitude is (M(lat) + h) pi / 180 000 north (the meridian's radius of curvature M: 110.574 m at
    the equator, 111.132 m at 45 deg, at altitude h = 0), 0.001 deg of longitude (N(lat) + h) cos(lat) pi / 180 000
    east (111.319 m at the equator, 55.800 m at 60 deg): the tangent plane matches them to 1 mm."""
    step = np.pi / 180_000
    for lat, h in ((0.0, 0.0), (45.0, 300.0), (60.0, 50.0)):
        s2 = np.sin(np.deg2rad(lat)) ** 2
        M, N = A * (1 - E2) / (1 - E2 * s2) ** 1.5, A / np.sqrt(1 - E2 * s2)
        en = east_north([lat, lat + 0.001, lat], [10.0, 10.0, 10.001], [h, h, h])
        assert en[1] == pytest.approx([0.0, (M + h) * step], abs=1e-3)
        assert en[2] == pytest.approx([(N + h) * np.cos(np.deg2rad(lat)) * step, 0.0], abs=1e-3)
    assert east_north([0.0, 0.001], [0.0, 0.0], [0.0, 0.0])[1, 1] == pytest.approx(110.574, abs=1e-3)
    assert east_north([0.0, 0.0], [0.0, 0.001], [0.0, 0.0])[1, 0] == pytest.approx(111.319, abs=1e-3)
    assert east_north([45.0, 45.001], [0.0, 0.0], [0.0, 0.0])[1, 1] == pytest.approx(111.132, abs=1e-3)
    assert east_north([60.0, 60.0], [0.0, 0.001], [0.0, 0.0])[1, 0] == pytest.approx(55.800, abs=1e-3)


def truth_msg(kind: str, ns: int, x: float, y: float, yaw: float):
    pose = pose_stamped(ns, x, y, yaw)
    if kind == "PoseStamped":
        return "geometry_msgs/msg/PoseStamped", pose
    cov = T["geometry_msgs/msg/PoseWithCovariance"](pose=pose.pose, covariance=np.zeros(36))
    if kind == "PoseWithCovarianceStamped":
        return "geometry_msgs/msg/PoseWithCovarianceStamped", T["geometry_msgs/msg/PoseWithCovarianceStamped"](
            header=pose.header, pose=cov)
    still = T["geometry_msgs/msg/TwistWithCovariance"](twist=T["geometry_msgs/msg/Twist"](linear=vec(), angular=vec()),
                                                       covariance=np.zeros(36))
    return "nav_msgs/msg/Odometry", T["nav_msgs/msg/Odometry"](header=pose.header, child_frame_id="base_link",
                                                               pose=cov, twist=still)


@pytest.mark.parametrize("kind", ["PoseStamped", "PoseWithCovarianceStamped", "Odometry"])
def test_pose_ground_truth_is_each_steps_truth_or_else_the_reference(tmp_path, kind):
    """Truth poses (t, 2t, 0.1t) at t = 0.5, 1.5, ...: each step's truth is that line at its time (linear
    interpolation is exact on it) and the run starts at the first step's; truth that starts after the first step
    is the reference at its own times instead (positions, aligned), the run starting at the origin."""
    def bag(name: str, first: float) -> RosbagSource:
        with BagWriter(tmp_path / name) as w:
            for k in range(1, 6):
                w.write("/odom", "geometry_msgs/msg/TwistStamped", k * 10**9, twist(k * 10**9, 1.0, 0.0))
            for t in np.arange(first, 6.0, 1.0):
                n = int(t * 10**9)
                msgtype, msg = truth_msg(kind, n, t, 2 * t, 0.1 * t)
                w.write("/truth", msgtype, n, msg)
        return RosbagSource(RosbagOptions(path=str(tmp_path / name), scan=None, ground_truth="/truth"), None)

    src = bag("all", 0.5)
    truth = np.array([s.truth for s in src.steps()])
    t = np.arange(1.0, 6.0)
    assert truth == pytest.approx(np.column_stack([t, 2 * t, 0.1 * t]), abs=1e-12)
    assert src.initial_pose() == pytest.approx([1.0, 2.0, 0.1], abs=1e-12) and src.reference() is None
    assert not src.align_reference
    late = bag("late", 2.5)
    ref_t, ref_xy = late.reference()
    assert ref_t.tolist() == [2.5, 3.5, 4.5, 5.5] and ref_xy == pytest.approx(np.column_stack([ref_t, 2 * ref_t]))
    assert late.align_reference and late.initial_pose().tolist() == [0, 0, 0]
    assert all(s.truth is None for s in late.steps())


def geodetic(origin: tuple[float, float, float], en: np.ndarray) -> np.ndarray:
    """(lat, lon, alt) (N, 3) of points (east, north) on the plane tangent to WGS-84 at `origin` (ENU -> ECEF,
    then ECEF -> geodetic by fixed-point iteration to 1e-15 rad), the inverse of east_north."""
    from slamcore.sources.geodesy import ecef

    lat0, lon0 = np.deg2rad(origin[:2])
    east = np.array([-np.sin(lon0), np.cos(lon0), 0.0])
    north = np.array([-np.sin(lat0) * np.cos(lon0), -np.sin(lat0) * np.sin(lon0), np.cos(lat0)])
    p = ecef(np.array([origin[0]]), np.array([origin[1]]), np.array([origin[2]]))[0] + en[:, :1] * east + \
        en[:, 1:2] * north
    lon, r = np.arctan2(p[:, 1], p[:, 0]), np.hypot(p[:, 0], p[:, 1])
    lat = np.arctan2(p[:, 2], r * (1 - E2))
    for _ in range(20):
        n = A / np.sqrt(1 - E2 * np.sin(lat) ** 2)
        h = r / np.cos(lat) - n
        lat = np.arctan2(p[:, 2], r * (1 - E2 * n / (n + h)))
    return np.column_stack([np.rad2deg(lat), np.rad2deg(lon), h])


def test_navsatfix_ground_truth_scores_a_kitti_bag_as_its_poses_do(cli, tmp_path):
    """KITTI's truth positions as NavSatFix fixes (put on the tangent plane at 48 N, 11 E, 500 m and taken back to
    latitude and longitude): the run is scored against them as against the poses, SE(2)-aligned (GPS is in a frame
    of its own): its ATE is the native run's aligned ATE, and its groundtruth.tum the poses' positions (to 1e-6 m:
    ECEF coordinates are 6e6 m, their doubles 1e-9 m apart)."""
    import json

    bag = write_kitti_bag(tmp_path / "kitti")
    truth = kitti().truth
    fixes = geodetic((48.0, 11.0, 500.0), truth[:, :2] - truth[0, :2])
    fix, status = T["sensor_msgs/msg/NavSatFix"], T["sensor_msgs/msg/NavSatStatus"]
    with BagWriter(tmp_path / "gps") as w:
        for t, (lat, lon, alt) in zip(kitti().times, fixes, strict=True):
            n = nanoseconds(t)
            w.write("/fix", "sensor_msgs/msg/NavSatFix", n, fix(
                header=header(n, "gps"), status=status(status=0, service=1), latitude=lat, longitude=lon,
                altitude=alt, position_covariance=np.zeros(9), position_covariance_type=0))
    merged = merge(bag, tmp_path / "gps", tmp_path / "merged")
    over = ("--set", "filter.particles=16", *RUN)
    r = cli("run", "configs/kitti.yaml", "--out", str(tmp_path / "native"), "--set", f"source.path={need(SEQ)}",
            "--set", f"source.frames={FRAMES}", *over)
    assert r.returncode == 0, r.stderr
    cfg = bag_config(tmp_path, {"path": str(merged), "odometry": "/odom", "image": "/camera/image_raw",
                                "ground_truth": "/fix"})
    r = cli("run", str(cfg), "--out", str(tmp_path / "bag"), *over)
    assert r.returncode == 0, r.stderr
    a, b = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("native", "bag"))
    assert b["ate_aligned"] and a["ate_se2_aligned_rmse_m"] > 1e-3
    assert b["ate_rmse_m"] == pytest.approx(a["ate_se2_aligned_rmse_m"], abs=1e-6), (a, b)
    gt = tum(tmp_path / "bag" / "groundtruth.tum")
    assert gt.shape[0] == FRAMES and np.abs(gt[:, 1:3] - (truth[:, :2] - truth[0, :2])).max() <= 1e-6


def test_navsatfix_fixes_are_the_reference_east_north_of_the_first(tmp_path):
    """NavSatFix ground truth is the run's reference (aligned: GPS is in its own frame), fixes without a fix
    (status -1) left out."""
    fix = T["sensor_msgs/msg/NavSatFix"]
    status = T["sensor_msgs/msg/NavSatStatus"]
    with BagWriter(tmp_path / "gps") as w:
        for k in range(4):
            n = 10**9 * (k + 1)
            w.write("/odom", "geometry_msgs/msg/TwistStamped", n, twist(n, 1.0, 0.0))
            w.write("/fix", "sensor_msgs/msg/NavSatFix", n, fix(
                header=header(n, "gps"), status=status(status=-1 if k == 2 else 0, service=1),
                latitude=45.0 + 0.001 * k, longitude=7.0, altitude=300.0, position_covariance=np.zeros(9),
                position_covariance_type=0))
    src = RosbagSource(RosbagOptions(path=str(tmp_path / "gps"), scan=None, ground_truth="/fix"), None)
    t, xy = src.reference()
    assert t.tolist() == [1.0, 2.0, 4.0] and src.align_reference and src.initial_pose().tolist() == [0, 0, 0]
    assert xy[:, 0] == pytest.approx([0, 0, 0], abs=1e-3)
    assert xy[2, 1] == pytest.approx(3 * 111.1370, abs=2e-3)  # 0.003 deg north at 45 deg, 300 m up
    assert all(s.truth is None for s in src.steps())


@pytest.mark.parametrize(("bag_kw", "options", "line"), [
    ({"info": False}, {}, r"no topic /camera/camera_info \(source\.camera_info\); its topics: "),
    ({"encoding": "mono16"}, {}, r"/camera/image_raw has encoding mono16; the camera sensor takes 8-bit images: "
                                 r"mono8, 8UC1, rgb8"),
    ({"d": (0.1, 0.0, 0.0, 0.0, 0.0)}, {}, r"/camera/camera_info: the camera has distortion \[0\.1, 0\.0, 0\.0, "
                                           r"0\.0, 0\.0\] \(plumb_bob\); the camera model has none: use the "
                                           r"rectified image \(image_rect\)"),
    ({"tf": False}, {}, r"no transform from base_link to the images' frame camera on /tf_static or /tf; give the "
                        r"camera's measurement\.x, y, height, yaw_deg and pitch_deg or source\.base_frame"),
    ({}, {"image": "/odom"}, r"/odom \(source\.image\) is geometry_msgs/msg/TwistStamped; this source reads "
                             r"sensor_msgs/msg/Image or sensor_msgs/msg/CompressedImage there"),
    ({}, {"ground_truth": "/camera/image_raw"}, r"/camera/image_raw \(source\.ground_truth\) is "
                                                r"sensor_msgs/msg/Image; this source reads geometry_msgs/msg/"
                                                r"PoseStamped or"),
])
def test_a_bad_camera_bag_is_one_line(cli, tmp_path, bag_kw, options, line):
    bag = write_kitti_bag(tmp_path / "bad", frames=2, **bag_kw)
    cfg = bag_config(tmp_path, {"path": str(bag), "odometry": "/odom", "image": "/camera/image_raw", **options})
    r = cli("run", str(cfg), "--out", str(tmp_path / "out"), *RUN)
    assert r.returncode == 2, r.stderr
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and __import__("re").search(line, err[0]), r.stderr


def test_unreadable_images_and_calibrations_are_one_line():
    from slamcore.sources.ros_images import grey_image, intrinsics

    bad = T["sensor_msgs/msg/CompressedImage"](header=header(0, "camera"), format="png",
                                                data=np.frombuffer(b"not a png", np.uint8))
    with pytest.raises(ConfigError, match=r"^x: not a readable image \(format png\)$"):
        grey_image(bad, "sensor_msgs/msg/CompressedImage", "x")
    short = image(0, np.zeros((4, 6), np.uint8))
    short.height = 5
    with pytest.raises(ConfigError, match=r"^x: 24 bytes do not hold 5 rows of 6 \(6 px of mono8\)$"):
        grey_image(short, "sensor_msgs/msg/Image", "x")
    uncalibrated = camera_info(0, np.zeros((3, 4)), 640, 480)
    with pytest.raises(ConfigError, match=r"^x: its K is not a camera matrix \(9 values; 9 with positive focal"):
        intrinsics(uncalibrated, "x")


def test_images_of_another_size_than_camera_info_says_are_one_line(tmp_path):
    bag = write_kitti_bag(tmp_path / "kitti", frames=2)
    with BagWriter(tmp_path / "info") as w:
        w.write("/other_info", "sensor_msgs/msg/CameraInfo", 0, camera_info(0, kitti(2).P0, 640, 480))
    merged = merge(bag, tmp_path / "info", tmp_path / "merged")
    cfg = load_config("configs/kitti.yaml", [f"source.path={need(SEQ)}"])
    with pytest.raises(ConfigError, match=r"/camera/image_raw's images are 1226x370 but /other_info says 640x480; "
                                          r"they are of other cameras$"):
        RosbagSource(RosbagOptions(path=str(merged), odometry="/odom", scan=None, image="/camera/image_raw",
                                   camera_info="/other_info"), cfg)


def test_an_image_needs_the_camera_model(cli, tmp_path):
    bag = write_kitti_bag(tmp_path / "kitti", frames=2)
    r = cli("run", "configs/intel.yaml", "--out", str(tmp_path / "out"), "--set", "source.kind=rosbag",
            "--set", f"source.path={bag}", "--set", "source.scan=null", "--set", "source.image=/camera/image_raw",
            *RUN)
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [
        "slamcore: error: source.image needs measurement.model: camera and sensor.kind: camera"], r.stderr


def test_info_prints_a_camera_config_with_ground_truth_that_runs(cli, tmp_path):
    """`slamcore info BAG` of a camera bag lists its image, camera_info and ground-truth topics and prints a config
    that sets them (a camera run, configs/kitti.yaml's sections); that config runs it."""
    bag = write_kitti_bag(tmp_path / "kitti", frames=4)
    r = cli("info", str(bag))
    assert r.returncode == 0, r.stderr
    rows = [ln.split() for ln in r.stdout.splitlines()[1:6]]
    assert rows == [["/camera/camera_info", "4", "sensor_msgs/msg/CameraInfo"],
                    ["/camera/image_raw", "4", "sensor_msgs/msg/Image"],
                    ["/ground_truth", "4", "geometry_msgs/msg/PoseStamped"],
                    ["/odom", "4", "geometry_msgs/msg/TwistStamped"],
                    ["/tf_static", "1", "tf2_msgs/msg/TFMessage"]]
    only = cli("info", str(bag), "--config-only")
    assert only.returncode == 0, only.stderr
    cfg = yaml.safe_load(only.stdout)
    assert {k: cfg["source"][k] for k in ("odometry", "scan", "image", "camera_info", "ground_truth")} == {
        "odometry": "/odom", "scan": None, "image": "/camera/image_raw", "camera_info": "/camera/camera_info",
        "ground_truth": "/ground_truth"}
    assert cfg["sensor"]["kind"] == "camera" and cfg["measurement"]["model"] == "camera"
    (tmp_path / "info.yaml").write_text(only.stdout)
    r = cli("run", str(tmp_path / "info.yaml"), "--out", str(tmp_path / "run"), "--set", "filter.particles=8", *RUN)
    assert r.returncode == 0, r.stderr
    import json

    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["steps"] == 4 and s["observations"] > 0 and s["ate_rmse_m"] is not None


def test_info_takes_odom_as_the_odometry_and_the_other_odometry_as_ground_truth(tmp_path):
    """Two nav_msgs/Odometry topics: the one named odom drives the run (though another sorts first), the other is
    its ground truth."""
    from slamcore.sources.rosbag import bag_info

    with BagWriter(tmp_path / "two") as w:
        for k in range(1, 4):
            for topic in ("/odom", "/a_truth"):
                msgtype, msg = truth_msg("Odometry", k * 10**9, 0.1 * k, 0.0, 0.0)
                w.write(topic, msgtype, k * 10**9, msg)
    source = bag_info(tmp_path / "two")["config"]["source"]
    assert (source["odometry"], source["ground_truth"], source["scan"]) == ("/odom", "/a_truth", None)


def test_info_of_images_without_camera_info_prints_the_camera_and_says_so(cli, tmp_path):
    """No CameraInfo: info prints the camera config (exit 0) with one stderr line saying so; its run fails in one
    line about the CameraInfo; with the measurement's intrinsics (calib.txt's P0) it runs."""
    bag = write_kitti_bag(tmp_path / "kitti", frames=3, info=False)
    only = cli("info", str(bag), "--config-only")
    assert only.returncode == 0, only.stderr
    assert only.stderr.splitlines() == [f"slamcore: warning: {bag}: /camera/image_raw has no sensor_msgs/msg/"
                                        "CameraInfo beside it: the config's camera needs its intrinsics: give "
                                        "source.camera_info its topic, or the measurement's fku, fkv, cu, cv, "
                                        "width, height_px"]
    cfg = yaml.safe_load(only.stdout)
    assert cfg["source"]["image"] == "/camera/image_raw" and cfg["source"]["camera_info"] is None
    assert cfg["measurement"]["model"] == "camera" and cfg["sensor"]["kind"] == "camera"
    (tmp_path / "info.yaml").write_text(only.stdout)
    r = cli("run", str(tmp_path / "info.yaml"), "--out", str(tmp_path / "run"), *RUN)
    err = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(err) == 1 and "no topic /camera/camera_info (source.camera_info)" in err[0]
    assert err[0].endswith("the camera's intrinsics come from a sensor_msgs/msg/CameraInfo: give "
                           "source.camera_info its topic, or set the measurement's fku, fkv, cu, cv, width, "
                           "height_px"), r.stderr
    P0 = kitti(3).P0
    given = [f"measurement.{k}={v}" for k, v in
             {"fku": P0[0, 0], "fkv": P0[1, 1], "cu": P0[0, 2], "cv": P0[1, 2], "width": 1226,
              "height_px": 370}.items()]
    r = cli("run", str(tmp_path / "info.yaml"), "--out", str(tmp_path / "run"), "--set", "filter.particles=8",
            *[a for g in given for a in ("--set", g)], *RUN)
    assert r.returncode == 0, r.stderr
    recorded = yaml.safe_load((tmp_path / "run" / "config.yaml").read_text())["measurement"]
    assert recorded["fku"] == P0[0, 0] and recorded["height"] == pytest.approx(1.65, abs=1e-12)  # mount from tf
