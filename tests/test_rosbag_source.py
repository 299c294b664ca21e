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
              swap: int | None = None, intensities: bool = False, odom_stamps: list[int] | None = None,
              odom_at: range | None = None, half: float = HALF, range_max: float = MAX_RANGE,
              storage: str = "sqlite3", scan_stamps: list[int] | None = None) -> Path:
    """The span as /odom (nav_msgs/Odometry at each scan's odometry pose, child base_link; or TwistStamped, frame
    base_footprint, standing still), /scan (LaserScan, frame `laser`, from -half to half, range_max) and
    /tf_static (base_link -> laser at `mount`, or the (parent, child, pose) transforms of `chain`) in a ROS 1
    (.bag) or ROS 2 (sqlite3 or mcap `storage`) bag. `swap`: the header stamps of odometry messages swap and
    swap + 1 are exchanged (time going backwards); `odom_stamps`: the odometry's header stamps [ns] (the record
    times stay the scans'); `odom_at`: the scans with an odometry message (default all). `intensities`: beam i's
    intensity is i (else none)."""
    if ros == 1:
        from rosbags.rosbag1 import Writer
        store, writer, ser = get_typestore(Stores.ROS1_NOETIC), Writer(path), "serialize_ros1"
        # Noetic's store lacks tf2_msgs (/tf_static's type), defined here as ROS 1 defines it
        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        store, writer, ser = (get_typestore(Stores.ROS2_HUMBLE), Writer(path, version=9, storage_plugin=plugin),
                              "serialize_cdr")
    T = store.types
    ns = [nanoseconds(v) for v in t]  # the header stamps; the bag's own record times stay in order
    stamps = list(ns)
    if swap is not None:
        stamps[swap], stamps[swap + 1] = ns[swap + 1], ns[swap]
    stamps = odom_stamps or stamps

    def header(n: int, frame: str):
        time = T["builtin_interfaces/msg/Time"](sec=n // 10**9, nanosec=n % 10**9)
        extra = {"seq": 0} if ros == 1 else {}
        return T["std_msgs/msg/Header"](stamp=time, frame_id=frame, **extra)

    def quat(yaw: float):
        return T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=float(np.sin(yaw / 2)), w=float(np.cos(yaw / 2)))

    vec = T["geometry_msgs/msg/Vector3"]
    zero6 = np.zeros(36)
    with writer:
        msgtype = {"Odometry": "nav_msgs/msg/Odometry", "Imu": "sensor_msgs/msg/Imu",
                   "TwistStamped": "geometry_msgs/msg/TwistStamped"}[odom_type]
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
            if odom_type == "TwistStamped":
                msg = T[msgtype](header=header(stamps[k], "base_footprint"), twist=T["geometry_msgs/msg/Twist"](
                    linear=vec(x=0.0, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=0.0)))
            elif odom_type == "Odometry":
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
            if odom_at is None or k in odom_at:
                writer.write(c_odom, ns[k], getattr(store, ser)(msg, msgtype))
            scan = T["sensor_msgs/msg/LaserScan"](
                header=header(ns[k] if scan_stamps is None else scan_stamps[k], "laser"), angle_min=-half,
                angle_max=half,
                angle_increment=2 * half / (len(r) - 1), time_increment=0.0, scan_time=0.0, range_min=0.0,
                range_max=range_max, ranges=r.astype(np.float32),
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
    line = (r"^reading ROS bags needs the rosbags package: pip install 'slamcore\[ros\]' "
            r"\(in a clone: pip install -e '\.\[ros\]'\)$")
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
    # `--set steps=N` imports the first N steps, as a run takes them
    r = cli("import", "rosbag", str(bag), "-o", str(tmp_path / "first.mcap"), "--config", "configs/intel.yaml",
            "--set", "steps=7")
    assert r.returncode == 0 and ": 7 steps from rosbag" in r.stdout, (r.stdout, r.stderr)
    r = cli("replay", str(tmp_path / "first.mcap"), "--config", "configs/intel.yaml", "--out", str(tmp_path / "7"),
            *args)
    assert r.returncode == 0, r.stderr
    first = (tmp_path / "bag" / "trajectory.tum").read_bytes().splitlines()[:7]
    assert (tmp_path / "7" / "trajectory.tum").read_bytes().splitlines() == first


def run_yaml(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.mark.parametrize(("odom_type", "chain", "base"), [
    ("Odometry", [("base_footprint", "base_link", (0.1, 0.0, 0.0)), ("base_link", "laser", (0.2, 0.0, 0.0))],
     "base_link"),  # the odometry's child frame reaches the laser: it
    ("Odometry", [("base_footprint", "laser", (0.2, 0.0, 0.0))], "base_footprint"),  # base_link does not: the root
    ("TwistStamped", [("base_footprint", "laser", (0.2, 0.0, 0.0))], "base_footprint"),  # the twist's frame
])
def test_infos_config_runs_from_anywhere_on_the_frame_the_tf_tree_gives(cli, tmp_path, odom_type, chain, base):
    """`slamcore info BAG --config-only`, run in the bag's folder with a relative path, prints an absolute
    source.path and a base_frame with a transform to the scans' frame; the config, saved elsewhere, runs."""
    odo, t, ranges = carmen_span()
    write_bag(tmp_path / "span", 2, odo[:20], t[:20], ranges[:20], odom_type=odom_type, chain=chain)
    r = cli("info", "span", "--config-only", cwd=tmp_path)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    import yaml

    cfg = yaml.safe_load(r.stdout)
    assert cfg["source"]["path"] == str(tmp_path / "span") and cfg["source"]["base_frame"] == base
    (tmp_path / "configs").mkdir()
    r = cli("run", str(run_yaml(tmp_path / "configs" / "bag.yaml", r.stdout)), "--out", str(tmp_path / "out"),
            "--set", "output.sinks.plot=false", "--set", "output.sinks.mcap=false")
    assert r.returncode == 0, r.stderr
    assert len((tmp_path / "out" / "trajectory.tum").read_text().splitlines()) == 20


def test_info_takes_the_scans_field_of_view_and_range_and_scores_the_best_path(tmp_path):
    """A 270 deg scanner whose range_max is 8 m: fov_deg 270 and every range 8 m (below configs/intel.yaml's 15 m
    corners); a 180 deg one of 50 m: 180 and 15 m; best_path on, as configs/intel.yaml sets it."""
    from slamcore.sources.rosbag import bag_info

    odo, t, ranges = carmen_span()
    wide = write_bag(tmp_path / "wide", 2, odo[:3], t[:3], ranges[:3], half=3 * np.pi / 4, range_max=8.0)
    cfg = bag_info(wide)["config"]
    assert cfg["measurement"]["fov_deg"] == 270 and cfg["measurement"]["max_range"] == 8.0
    assert cfg["sensor"]["max_range_m"] == 8.0 and cfg["sensor"]["extractor"]["max_return_m"] == 8.0
    assert cfg["output"] == {"best_path": True}
    cfg = bag_info(write_bag(tmp_path / "half", 2, odo[:3], t[:3], ranges[:3]))["config"]
    assert cfg["measurement"]["fov_deg"] == 180 and cfg["measurement"]["max_range"] == 15.0


def test_a_laser_runs_recorded_config_holds_the_mount_read_from_tf(cli, tmp_path):
    """The run records the laser mount it read from /tf_static as source.laser_mount; the recorded config runs the
    same trajectory byte for byte."""
    import yaml

    odo, t, ranges = carmen_span()
    bag = write_bag(tmp_path / "span", 2, odo[:30], t[:30], ranges[:30], mount=(0.25, -0.1, 0.05))
    args = ("--set", "output.sinks.plot=false", "--set", "output.sinks.mcap=false")
    r = cli("run", "configs/intel.yaml", "--out", str(tmp_path / "a"), "--set", "source.kind=rosbag",
            "--set", f"source.path={bag}", *args)
    assert r.returncode == 0, r.stderr
    recorded = yaml.safe_load((tmp_path / "a" / "config.yaml").read_text())
    assert recorded["source"]["laser_mount"] == pytest.approx([0.25, -0.1, 0.05], abs=1e-12)
    # the filter's sensor sits at the mount: its x, y as the measurement's offset (the yaw is in the bearings)
    assert recorded["measurement"]["offset"] == pytest.approx([0.25, -0.1, 0.0], abs=1e-12)
    r = cli("run", str(tmp_path / "a" / "config.yaml"), "--out", str(tmp_path / "b"), *args)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "a" / "trajectory.tum").read_bytes() == (tmp_path / "b" / "trajectory.tum").read_bytes()
    r = cli("run", "configs/intel.yaml", "--set", "source.kind=rosbag", "--set", f"source.path={bag}",
            "--set", "measurement.offset=[0.3,0,0]", *args)
    assert r.returncode == 2 and "measurement.offset is [0.3, 0.0, 0.0] but the laser's mount" in r.stderr, r.stderr


def test_scans_within_an_odometry_interval_of_its_ends_are_dropped_without_a_warning(tmp_path, capsys):
    """Scans 1..7 of Intel with odometry at the middle five: the first scan is 0.193 s before the odometry's
    first message, the last 0.158 s after its last, each within its median interval (0.198 s): dropped, no
    warning. With odometry at the last three only (median interval 0.201 s), the first scan lies 0.553 s out: the
    drop is said."""
    odo, t, ranges = carmen_span()
    odo, t, ranges = odo[1:8], t[1:8], ranges[1:8]
    bag = write_bag(tmp_path / "ends", 2, odo, t, ranges, odom_at=range(1, 6))
    src = RosbagSource(RosbagOptions(path=str(bag)), None)
    assert [len(s.raw["laser"]) for s in src.steps()] == [1] * 5
    assert "dropped" not in capsys.readouterr().err
    bag = write_bag(tmp_path / "late", 2, odo, t, ranges, odom_at=range(3, 6))
    RosbagSource(RosbagOptions(path=str(bag)), None)
    assert "dropped 4 of 7 scans on /scan (outside the odometry's span)" in capsys.readouterr().err


def test_unstamped_or_jumping_header_stamps_say_to_take_the_record_times(tmp_path):
    """header.stamp 0 throughout, or going back while the bag recorded in order: one line naming
    source.stamps: record (never "sort the file"); with it the steps are at the bag's record times."""
    odo, t, ranges = carmen_span()
    zero = write_bag(tmp_path / "zero", 2, odo[:5], t[:5], ranges[:5], odom_stamps=[0] * 5)
    with pytest.raises(ConfigError, match=r"every message on /odom has header\.stamp 0: its publisher never "
                                          r"stamped them; set source\.stamps: record") as err:
        RosbagSource(RosbagOptions(path=str(zero)), None)
    assert "sort" not in str(err.value)
    back = write_bag(tmp_path / "back", 2, odo[:5], t[:5], ranges[:5], swap=2)
    with pytest.raises(ConfigError, match=r"though the bag recorded them in order: .*set source\.stamps: "
                                          r"record") as err:
        RosbagSource(RosbagOptions(path=str(back)), None)
    assert "sort" not in str(err.value)
    for bag in (zero, back):
        src = RosbagSource(RosbagOptions(path=str(bag), stamps="record"), None)
        assert [s.t for s in src.steps()] == [nanoseconds(v) / 1e9 for v in t[:5]]


def test_info_of_an_unstamped_bag_prints_a_config_with_record_stamps(cli, tmp_path):
    odo, t, ranges = carmen_span()
    write_bag(tmp_path / "zero", 2, odo[:5], t[:5], ranges[:5], odom_stamps=[0] * 5)
    r = cli("info", str(tmp_path / "zero"), "--config-only")
    assert r.returncode == 0 and "stamps: record" in r.stdout, r.stderr
    assert r.stderr.startswith("slamcore: warning: ") and "header.stamp 0" in r.stderr


def test_info_of_a_bag_whose_scans_alone_are_unstamped_prints_record_stamps(cli, tmp_path):
    """Every topic the run times is checked, not only the odometry: the printed config runs."""
    odo, t, ranges = carmen_span()
    write_bag(tmp_path / "zs", 2, odo[:8], t[:8], ranges[:8], scan_stamps=[0] * 8)
    r = cli("info", str(tmp_path / "zs"), "--config-only")
    assert r.returncode == 0 and "stamps: record" in r.stdout and "/scan has header.stamp 0" in r.stderr, r.stderr
    r = cli("run", str(run_yaml(tmp_path / "zs.yaml", r.stdout)), "--set", "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr


def test_info_without_a_transform_to_the_laser_prints_a_config_that_runs_and_says_so(cli, tmp_path):
    """No TF: the printed config puts the laser at the base frame (laser_mount [0, 0, 0]), the warning says to
    measure it; a path given with `..` is printed normalised."""
    odo, t, ranges = carmen_span()
    write_bag(tmp_path / "notf", 2, odo[:8], t[:8], ranges[:8], tf=False)
    (tmp_path / "elsewhere").mkdir()
    r = cli("info", "../notf", "--config-only", cwd=tmp_path / "elsewhere")
    import yaml

    cfg = yaml.safe_load(r.stdout)
    assert r.returncode == 0 and "measure it and set it" in r.stderr, r.stderr
    assert cfg["source"]["laser_mount"] == [0.0, 0.0, 0.0] and cfg["source"]["path"] == str(tmp_path / "notf")
    r = cli("run", str(run_yaml(tmp_path / "notf.yaml", r.stdout)), "--set", "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr


def test_a_cut_or_unindexed_bag_and_a_bags_own_files_are_one_line_saying_what_to_do(cli, tmp_path):
    """A ROS 2 MCAP bag cut short, its folder without metadata.yaml, no source.path, a missing path; the .mcap or
    .db3 inside a bag's folder is the bag."""
    odo, t, ranges = carmen_span()
    bag = write_bag(tmp_path / "m", 2, odo[:5], t[:5], ranges[:5], storage="mcap")
    (mcap,) = bag.glob("*.mcap")
    r = cli("info", str(mcap), "--config-only")
    assert r.returncode == 0 and f"path: {bag}\n" in r.stdout, r.stderr
    sqlite = write_bag(tmp_path / "s", 2, odo[:5], t[:5], ranges[:5])
    r = cli("info", str(next(sqlite.glob("*.db3"))), "--config-only")
    assert r.returncode == 0 and f"path: {sqlite}\n" in r.stdout, r.stderr
    mcap.write_bytes(mcap.read_bytes()[:-100])
    with pytest.raises(ConfigError, match=r"not a readable ROS bag \(.*\): the file is cut short or damaged .*"
                                          r"`mcap recover .*` .*`ros2 bag reindex`"):
        RosbagSource(RosbagOptions(path=str(bag)), None)
    (bag / "metadata.yaml").unlink()
    with pytest.raises(ConfigError, match=r"a folder without metadata\.yaml, which a ROS 2 bag needs \(it holds "
                                          r"m\.mcap\); write it with `ros2 bag reindex "):
        RosbagSource(RosbagOptions(path=str(bag)), None)
    r = cli("info", str(mcap), "--config-only")
    assert r.returncode == 2 and "without its metadata.yaml beside it" in r.stderr, r.stderr
    with pytest.raises(ConfigError, match=r"^source\.path: give the bag's path"):
        RosbagSource(RosbagOptions(), None)
    r = cli("info", str(tmp_path / "nothing"))
    assert r.returncode == 2 and r.stderr.strip().endswith("check the path of an MCAP log or a ROS bag"), r.stderr


def test_no_transform_to_the_laser_names_the_frames_that_reach_it(tmp_path):
    odo, t, ranges = carmen_span()
    chain = [("odom", "base_footprint", (0.0, 0.0, 0.0)), ("base_footprint", "laser", (0.2, 0.0, 0.0)),
             ("base_footprint", "wheel", (0.0, 0.1, 0.0))]
    bag = write_bag(tmp_path / "tf", 2, odo[:3], t[:3], ranges[:3], chain=chain)
    with pytest.raises(ConfigError, match=r"no transform from base_link to the scans' frame laser on /tf_static or "
                                          r"/tf; give source\.laser_mount: \[x, y, yaw\] or source\.base_frame "
                                          r"\(the frames with a transform to it: base_footprint, odom; the tree's "
                                          r"other frames: wheel\)$"):
        RosbagSource(RosbagOptions(path=str(bag)), None)


def test_infos_base_frame_stops_below_the_fixed_frames(tmp_path):
    """The tree map -> odom -> base_footprint -> laser (on /tf_static here) with Odometry's child base_link, which
    does not reach the laser: base_frame is base_footprint, the root below the odometry's fixed frames."""
    from slamcore.sources.rosbag import bag_info

    odo, t, ranges = carmen_span()
    chain = [("map", "odom", (0.0, 0.0, 0.0)), ("odom", "base_footprint", (1.0, 2.0, 0.3)),
             ("base_footprint", "laser", (0.2, 0.0, 0.0))]
    bag = write_bag(tmp_path / "fixed", 2, odo[:3], t[:3], ranges[:3], chain=chain)
    assert bag_info(bag)["config"]["source"]["base_frame"] == "base_footprint"
