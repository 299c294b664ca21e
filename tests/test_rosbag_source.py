"""The bag source (`source.kind: rosbag`) on bags written here with rosbags from the Intel CARMEN log: the same run
as the CARMEN source on the same span, and one line for each bag fault."""

from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest

from conftest import dataset, need
from slamcore.errors import ConfigError
from slamcore.sources.carmen import read_log
from slamcore.sources.rosbag import RosbagOptions, RosbagSource

rosbags = pytest.importorskip("rosbags")
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

STEPS = 300
MAX_RANGE = 50.0  # the CARMEN source's default: a range at or beyond it is no return
HALF = float(np.float32(np.pi / 2))  # LaserScan's angles are float32


def carmen_span() -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """The first STEPS scans of the Intel log as the CARMEN source reads them (time-ordered, bad ranges made no
    return), ranges rounded to float32 as a LaserScan carries them and those at MAX_RANGE or beyond made inf."""
    odo, t, scans = read_log(need(dataset("radish-raw", "intel.clf.bz2")), "front")
    ranges = [np.where(r >= MAX_RANGE, np.inf, r.astype(np.float32).astype(float)) for r in scans[:STEPS]]
    return odo[:STEPS], t[:STEPS], ranges


def fov_deg() -> float:
    """A `source.fov_deg` whose half spread in the CARMEN source is exactly the float32 HALF of the bag's scans."""
    guess = np.rad2deg(2 * HALF)
    for k in range(-8, 9):
        fov = float(guess + k * np.spacing(guess))
        if np.deg2rad(fov) / 2 == HALF:
            return fov
    raise AssertionError("no fov_deg gives the float32 half spread")


def write_carmen(path: Path, odo: np.ndarray, t: np.ndarray, ranges: list[np.ndarray]) -> None:
    """The span as a CARMEN log (no returns written as MAX_RANGE, which the source makes no return again)."""
    with open(path, "w") as f:
        for (x, y, th), tk, r in zip(odo.tolist(), t.tolist(), ranges, strict=True):
            beams = " ".join(repr(float(v)) for v in np.minimum(r, MAX_RANGE))
            f.write(f"FLASER {len(r)} {beams} {x!r} {y!r} {th!r} {x!r} {y!r} {th!r} {tk!r} host {tk!r}\n")


def nanoseconds(t: float) -> int:
    """The ns of a time whose nearest double is t (its shortest decimal, exactly)."""
    return int(Decimal(repr(float(t))) * 10**9)


def write_bag(path: Path, ros: int, odo: np.ndarray, t: np.ndarray, ranges: list[np.ndarray], *,
              mount: tuple[float, float, float] = (0.0, 0.0, 0.0), tf: bool = True, odom_type: str = "Odometry",
              chain: list[tuple[str, str, tuple[float, float, float]]] | None = None,
              swap: int | None = None, intensities: bool = False) -> Path:
    """The span as /odom (nav_msgs/Odometry at each scan's odometry pose), /scan (LaserScan, frame `laser`) and
    /tf_static (base_link -> laser at `mount`, or the (parent, child, pose) transforms of `chain`) in a ROS 1
    (.bag) or ROS 2 (sqlite3) bag. `swap`: the header stamps of odometry messages swap and swap + 1 are exchanged
    (time going backwards). `intensities`: beam i's intensity is i (else none)."""
    if ros == 1:
        from rosbags.rosbag1 import Writer
        store, writer, ser = get_typestore(Stores.ROS1_NOETIC), Writer(path), "serialize_ros1"
        # Noetic's store lacks tf2_msgs (/tf_static's type), defined here as ROS 1 defines it
        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    else:
        from rosbags.rosbag2 import Writer
        store, writer, ser = get_typestore(Stores.ROS2_HUMBLE), Writer(path, version=9), "serialize_cdr"
    T = store.types
    ns = [nanoseconds(v) for v in t]  # the header stamps; the bag's own record times stay in order
    stamps = list(ns)
    if swap is not None:
        stamps[swap], stamps[swap + 1] = ns[swap + 1], ns[swap]

    def header(n: int, frame: str):
        time = T["builtin_interfaces/msg/Time"](sec=n // 10**9, nanosec=n % 10**9)
        extra = {"seq": 0} if ros == 1 else {}
        return T["std_msgs/msg/Header"](stamp=time, frame_id=frame, **extra)

    def quat(yaw: float):
        return T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=float(np.sin(yaw / 2)), w=float(np.cos(yaw / 2)))

    vec = T["geometry_msgs/msg/Vector3"]
    zero6 = np.zeros(36)
    with writer:
        msgtype = {"Odometry": "nav_msgs/msg/Odometry", "Imu": "sensor_msgs/msg/Imu"}[odom_type]
        c_odom = writer.add_connection("/odom", msgtype, typestore=store)
        c_scan = writer.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=store)
        if tf:
            c_tf = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=store)
            trs = [T["geometry_msgs/msg/TransformStamped"](
                header=header(ns[0], parent), child_frame_id=child,
                transform=T["geometry_msgs/msg/Transform"](translation=vec(x=p[0], y=p[1], z=0.0),
                                                           rotation=quat(p[2])))
                for parent, child, p in (chain or [("base_link", "laser", mount)])]
            writer.write(c_tf, ns[0], getattr(store, ser)(T["tf2_msgs/msg/TFMessage"](transforms=trs),
                                                          "tf2_msgs/msg/TFMessage"))
        for k, ((x, y, th), r) in enumerate(zip(odo, ranges, strict=True)):
            if odom_type == "Odometry":
                pose = T["geometry_msgs/msg/PoseWithCovariance"](
                    pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                                                     orientation=quat(th)), covariance=zero6)
                twist = T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](linear=vec(x=0.0, y=0.0, z=0.0),
                                                       angular=vec(x=0.0, y=0.0, z=0.0)), covariance=zero6)
                msg = T["nav_msgs/msg/Odometry"](header=header(stamps[k], "odom"), child_frame_id="base_link",
                                                 pose=pose, twist=twist)
            else:
                still = vec(x=0.0, y=0.0, z=0.0)
                msg = T["sensor_msgs/msg/Imu"](header=header(stamps[k], "base_link"), orientation=quat(0.0),
                                               orientation_covariance=np.zeros(9), angular_velocity=still,
                                               angular_velocity_covariance=np.zeros(9), linear_acceleration=still,
                                               linear_acceleration_covariance=np.zeros(9))
            writer.write(c_odom, ns[k], getattr(store, ser)(msg, msgtype))
            scan = T["sensor_msgs/msg/LaserScan"](
                header=header(ns[k], "laser"), angle_min=-HALF, angle_max=HALF,
                angle_increment=2 * HALF / (len(r) - 1), time_increment=0.0, scan_time=0.0, range_min=0.0,
                range_max=MAX_RANGE, ranges=r.astype(np.float32),
                intensities=np.arange(len(r) if intensities else 0, dtype=np.float32))
            writer.write(c_scan, ns[k], getattr(store, ser)(scan, "sensor_msgs/msg/LaserScan"))
    return path


@pytest.mark.parametrize("ros", [2, 1])
def test_an_intel_bag_gives_the_carmen_sources_run(cli, tmp_path, ros):
    """Intel's first 300 scans as a bag run to the byte the same trajectory (9 decimals: 1e-9 m) as the CARMEN
    source on the same span, written as a CARMEN log with the bag's float32 ranges and angles."""
    odo, t, ranges = carmen_span()
    write_carmen(tmp_path / "span.clf", odo, t, ranges)
    bag = write_bag(tmp_path / ("span.bag" if ros == 1 else "span"), ros, odo, t, ranges)
    args = ("--set", "output.sinks.plot=false", "--set", "output.sinks.mcap=false")
    r = cli("run", "configs/intel.yaml", "--out", str(tmp_path / "carmen"), "--set", f"source.path={tmp_path}/span.clf",
            "--set", f"source.fov_deg={fov_deg()!r}", *args)
    assert r.returncode == 0, r.stderr
    r = cli("run", "configs/intel.yaml", "--out", str(tmp_path / "bag"), "--set", "source.kind=rosbag",
            "--set", f"source.path={bag}", *args)
    assert r.returncode == 0, r.stderr
    for name in ("trajectory.tum", "best_path.tum"):
        a, b = ((tmp_path / d / name).read_bytes() for d in ("carmen", "bag"))
        assert a == b and len(a.splitlines()) == STEPS, name


def test_the_laser_mount_comes_from_tf_static_and_intensities_are_kept(tmp_path):
    odo, t, ranges = carmen_span()
    bag = write_bag(tmp_path / "span", 2, odo[:5], t[:5], ranges[:5], mount=(0.3, -0.1, 0.5), intensities=True)
    steps = list(RosbagSource(RosbagOptions(path=str(bag)), None).steps())
    assert [len(s.raw["laser"]) for s in steps] == [1] * 5
    scan = steps[2].raw["laser"][0]
    assert np.array_equal(scan.intensities, np.arange(len(ranges[2]), dtype=float))
    assert scan.mount == pytest.approx((0.3, -0.1, 0.5), abs=1e-12) and scan.t == t[2]
    assert np.array_equal(scan.ranges, ranges[2]) and scan.angle_min == -HALF and scan.angle_max == HALF
    given = RosbagSource(RosbagOptions(path=str(bag), laser_mount=(1.0, 2.0, 3.0)), None)
    assert list(given.steps())[1].raw["laser"][0].mount == (1.0, 2.0, 3.0)


def test_the_laser_mount_follows_a_chain_of_transforms(tmp_path):
    """base_link -> mast at (1, 0) turned 90 deg, mast -> laser 0.5 m ahead and turned 45 deg more: by hand, the
    laser sits at (1, 0.5) on base_link, turned 135 deg; `base_frame` may name the intermediate frame."""
    odo, t, ranges = carmen_span()
    chain = [("base_link", "mast", (1.0, 0.0, np.pi / 2)), ("mast", "laser", (0.5, 0.0, np.pi / 4))]
    bag = write_bag(tmp_path / "span", 2, odo[:3], t[:3], ranges[:3], chain=chain)
    scan = list(RosbagSource(RosbagOptions(path=str(bag)), None).steps())[1].raw["laser"][0]
    assert scan.mount == pytest.approx((1.0, 0.5, 3 * np.pi / 4), abs=1e-12) and scan.intensities is None
    scan = list(RosbagSource(RosbagOptions(path=str(bag), base_frame="mast"), None).steps())[1].raw["laser"][0]
    assert scan.mount == pytest.approx((0.5, 0.0, np.pi / 4), abs=1e-12)


@pytest.mark.parametrize(("options", "bag_kw", "line"), [
    ({"odometry": "/wheels"}, {},
     r"no topic /wheels \(source\.odometry\); its topics: /odom \(nav_msgs/msg/Odometry\)"),
    ({}, {"odom_type": "Imu"}, r"/odom \(source\.odometry\) is sensor_msgs/msg/Imu; this source reads "
                               r"nav_msgs/msg/Odometry or geometry_msgs/msg/TwistStamped"),
    ({}, {"tf": False}, r"no transform from base_link to the scans' frame laser on /tf_static or /tf"),
    ({}, {"swap": 2}, r"time goes backwards at record 4 of its messages on /odom"),
])
def test_a_bad_bag_is_one_line(tmp_path, options, bag_kw, line):
    odo, t, ranges = carmen_span()
    bag = write_bag(tmp_path / "bad", 2, odo[:6], t[:6], ranges[:6], **bag_kw)
    with pytest.raises(ConfigError, match=line) as err:
        RosbagSource(RosbagOptions(path=str(bag), **options), None)
    assert "\n" not in str(err.value)


def test_not_a_bag_is_one_line(tmp_path):
    (tmp_path / "x.bag").write_text("not a bag\n")
    with pytest.raises(ConfigError, match=r"x\.bag: not a readable ROS bag"):
        RosbagSource(RosbagOptions(path=str(tmp_path / "x.bag")), None)


def test_without_rosbags_the_source_says_how_to_install_it(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)  # import fails as if rosbags were not installed
    line = r"^reading ROS bags needs the rosbags package: pip install 'slamcore\[ros\]'$"
    with pytest.raises(ConfigError, match=line):
        RosbagSource(RosbagOptions(path=str(tmp_path)), None)


def test_twist_stamped_readings_hold_until_the_next_message(tmp_path):
    """geometry_msgs/TwistStamped as unicycle readings: step k's control is message k - 1's (v, w) over the gap."""
    from rosbags.rosbag2 import Writer

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    ns = [1_700_000_000_000_000_000 + k * 50_000_000 + (k % 3) * 7 for k in range(5)]
    vw = [(0.5, 0.1), (0.6, -0.2), (0.0, 0.0), (1.25, 0.3), (0.2, 0.0)]
    with Writer(tmp_path / "twist", version=9) as w:
        c = w.add_connection("/cmd", "geometry_msgs/msg/TwistStamped", typestore=store)
        for n, (v, om) in zip(ns, vw, strict=True):
            msg = T["geometry_msgs/msg/TwistStamped"](
                header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=n // 10**9,
                                                                                       nanosec=n % 10**9),
                                                frame_id="base_link"),
                twist=T["geometry_msgs/msg/Twist"](linear=T["geometry_msgs/msg/Vector3"](x=v, y=0.0, z=0.0),
                                                   angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=om)))
            w.write(c, n, store.serialize_cdr(msg, "geometry_msgs/msg/TwistStamped"))
    src = RosbagSource(RosbagOptions(path=str(tmp_path / "twist"), odometry="/cmd", scan=None), None)
    steps = list(src.steps())
    assert [s.t for s in steps] == [n / 10**9 for n in ns] and steps[0].controls.shape == (0, 3)
    for k in range(1, 5):
        assert steps[k].controls.tolist() == [[*vw[k - 1], ns[k] / 10**9 - ns[k - 1] / 10**9]]
        assert steps[k].raw == {}


def test_info_lists_a_bags_topics_and_prints_a_config_that_runs_it(cli, tmp_path):
    """`slamcore info BAG`: topics, types and counts; its config runs the bag as configs/intel.yaml does."""
    odo, t, ranges = carmen_span()
    bag = write_bag(tmp_path / "span", 2, odo, t, ranges)
    r = cli("info", str(bag))
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].startswith(f"{bag}: a ROS bag, {2 * STEPS + 1} messages, ")
    assert [ln.split() for ln in lines[1:4]] == [["/odom", str(STEPS), "nav_msgs/msg/Odometry"],
                                                 ["/scan", str(STEPS), "sensor_msgs/msg/LaserScan"],
                                                 ["/tf_static", "1", "tf2_msgs/msg/TFMessage"]]
    assert lines[4] == "a config that runs it (save it, then slamcore run FILE):"
    (tmp_path / "bag.yaml").write_text("\n".join(lines[5:]) + "\n")
    args = ("--set", "output.sinks.plot=false", "--set", "output.sinks.mcap=false")
    r = cli("run", str(tmp_path / "bag.yaml"), "--out", str(tmp_path / "info"), *args)
    assert r.returncode == 0, r.stderr
    r = cli("run", "configs/intel.yaml", "--out", str(tmp_path / "intel"), "--set", "source.kind=rosbag",
            "--set", f"source.path={bag}", *args)
    assert r.returncode == 0, r.stderr
    a, b = ((tmp_path / d / "trajectory.tum").read_bytes() for d in ("info", "intel"))
    assert a == b and len(a.splitlines()) == STEPS
    only = cli("info", str(bag), "--config-only")  # the README's route: slamcore info BAG --config-only > bag.yaml
    assert only.returncode == 0 and only.stdout == "\n".join(lines[5:]) + "\n", only.stderr


def test_an_imported_bag_replays_the_same_run(cli, tmp_path):
    """`slamcore import rosbag BAG --config C -o run.mcap` logs the scans and odometry; its replay is the bag's run."""
    odo, t, ranges = carmen_span()
    bag = write_bag(tmp_path / "span", 2, odo, t, ranges, mount=(0.1, 0.0, 0.0))
    mcap = tmp_path / "span.mcap"
    r = cli("import", "rosbag", str(bag), "-o", str(mcap), "--config", "configs/intel.yaml")
    assert r.returncode == 0, r.stderr
    args = ("--set", "output.sinks.plot=false", "--set", "output.best_path=true")
    r = cli("run", "configs/intel.yaml", "--out", str(tmp_path / "bag"), "--set", "source.kind=rosbag",
            "--set", f"source.path={bag}", *args)
    assert r.returncode == 0, r.stderr
    r = cli("replay", str(mcap), "--config", "configs/intel.yaml", "--out", str(tmp_path / "mcap"), *args)
    assert r.returncode == 0, r.stderr
    for name in ("trajectory.tum", "best_path.tum"):
        a, b = ((tmp_path / d / name).read_bytes() for d in ("bag", "mcap"))
        assert a == b and len(a.splitlines()) == STEPS, name
