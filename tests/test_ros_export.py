"""`slamcore export --format ros2|ros1`: a run's answer as a ROS bag, read back by rosbags and by evo."""

import json
import os
import subprocess

import numpy as np
import pytest

pytest.importorskip("rosbags")

from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from slamcore.record.foxglove import compose  # noqa: E402


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A short run of the demo config with its folder (run.mcap, trajectory.tum, summary.json)."""
    from tests.conftest import run_cli

    out = tmp_path_factory.mktemp("ros") / "run"
    r = run_cli("run", "configs/sim.yaml", "--set", "source.steps=60", "--set", "output.sinks.plot=false",
                "-o", str(out))
    assert r.returncode == 0, r.stderr
    return out


def _tum(run):
    rows = np.loadtxt(run / "trajectory.tum", comments="#")
    return {round(t, 6): row[1:] for t, row in zip(rows[:, 0], rows, strict=True)}


def _read(bag):
    """topic -> [(log time, message)] of a bag, every message deserialized."""
    out = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype), conn.msgtype))
    return out


def _stamp(header):
    return round(header.stamp.sec + 1e-9 * header.stamp.nanosec, 6)


def _log_covariances(run):
    """The log's /slam/pose_covariance by time: 3 x 3 over x, y, yaw."""
    from mcap.reader import make_reader

    with open(run / "run.mcap", "rb") as f:
        return {round(d["t"], 6): np.reshape(d["covariance"], (3, 3)) for d in
                (json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/slam/pose_covariance"]))}


def _tf_row(tf):
    tr, q = tf.transform.translation, tf.transform.rotation
    return np.array([tr.x, tr.y, tr.z, q.x, q.y, q.z, q.w])


def _planar(row):
    return np.array([row[0], row[1], 2 * np.arctan2(row[5], row[6])])


def _row(pose):
    p, q = pose.position, pose.orientation
    return np.array([p.x, p.y, p.z, q.x, q.y, q.z, q.w])


@pytest.mark.parametrize("fmt", ["ros2", "ros1"])
def test_the_bag_holds_the_runs_estimate_path_tf_and_map(cli, run, tmp_path, fmt):
    out = tmp_path / ("bag" if fmt == "ros2" else "run.bag")
    r = cli("export", str(run / "run.mcap"), "--format", fmt, "-o", str(out))
    assert r.returncode == 0, r.stderr
    if fmt == "ros2":  # MCAP storage
        assert sorted(p.name for p in out.iterdir()) == [".slamcore-export", "bag.mcap", "metadata.yaml"]
    msgs = _read(out)
    tum = _tum(run)
    summary = json.loads((run / "summary.json").read_text())

    poses = msgs["/slam/pose"]
    assert len(poses) == len(tum) == summary["steps"]
    assert {m[2] for m in poses} == {"geometry_msgs/msg/PoseWithCovarianceStamped"}
    covs = _log_covariances(run)
    xyyaw = np.array([0, 1, 5])
    for _, m, _ in poses:  # TUM prints 9 decimals: the same pose to half a nanometre
        assert m.header.frame_id == "map"
        np.testing.assert_allclose(_row(m.pose.pose), tum[_stamp(m.header)], rtol=0, atol=6e-10)
        c = m.pose.covariance.reshape(6, 6)  # x, y, yaw the log's; z, roll, pitch not estimated
        np.testing.assert_array_equal(c[np.ix_(xyyaw, xyyaw)], covs[_stamp(m.header)])
        assert list(np.diag(c)[2:5]) == [1e6] * 3 and np.count_nonzero(c) == 12

    (_, path, kind), = msgs["/slam/path"]
    assert kind == "nav_msgs/msg/Path" and len(path.poses) == len(tum)
    times = sorted(tum)
    for ps, t in zip(path.poses[-5:], times[-5:], strict=True):
        assert _stamp(ps.header) == t
        np.testing.assert_allclose(_row(ps.pose), tum[t], rtol=0, atol=6e-10)

    tfs = msgs["/tf"]
    assert len(tfs) == len(tum)
    dr = np.loadtxt(run / "dead_reckoning.tum", comments="#")
    dr = {round(row[0], 6): row[1:] for row in dr}
    for _, m, _ in tfs:  # map -> odom -> base_link: odom -> base_link the dead reckoning, the two the estimate
        a, b = m.transforms
        assert (a.header.frame_id, a.child_frame_id, b.header.frame_id, b.child_frame_id) == \
            ("map", "odom", "odom", "base_link")
        t = _stamp(b.header)
        np.testing.assert_allclose(_tf_row(b), dr[t], rtol=0, atol=6e-10)
        est = compose(_planar(_tf_row(a)), _planar(_tf_row(b)))
        want = _planar(tum[t])
        assert np.abs(est[:2] - want[:2]).max() < 2e-9 and abs(np.angle(np.exp(1j * (est[2] - want[2])))) < 2e-9
    (_, static, _), = msgs["/tf_static"]  # the mount, sent again and again in the log, once
    assert [(s.header.frame_id, s.child_frame_id) for s in static.transforms] == [("base_link", "sensor")]

    arrays = msgs["/slam/landmarks"]
    assert len(arrays) > 1
    for _, arr, _ in arrays:  # DELETEALL first (a shrinking map leaves no stale markers), then one ADD a landmark
        assert arr.markers[0].action == 3 and arr.markers[0].ns == "landmarks"
        assert {mk.action for mk in arr.markers[1:]} == {0}
    *_, (_, last, kind) = arrays
    assert kind == "visualization_msgs/msg/MarkerArray"
    last.markers = last.markers[1:]
    assert len(last.markers) == summary["map_landmarks"] > 0
    assert [mk.id for mk in last.markers] == list(range(summary["map_landmarks"]))
    assert all(mk.header.frame_id == "map" and mk.type == 3 and mk.scale.x >= mk.scale.y > 0 for mk in last.markers)
    # each cylinder is the log's 2-sigma ellipse of the landmark (its axes and heading), capped as the log caps it
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    from mcap.reader import make_reader

    with open(run / "run.mcap", "rb") as f:
        *_, (_, _, final) = make_reader(f).iter_messages(topics=["/slam/landmarks"], log_time_order=True)
    spheres = SceneUpdate.FromString(final.data).entities[0].spheres
    assert [(mk.scale.x, mk.scale.y, mk.pose.orientation.z, mk.pose.orientation.w) for mk in last.markers] == \
        [(s.size.x, s.size.y, s.pose.orientation.z, s.pose.orientation.w) for s in spheres]

    # the ground truth: the log's /ground_truth/pose, each message as a PoseStamped of the same stamp and pose
    from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

    with open(run / "run.mcap", "rb") as f:
        truth = [PoseInFrame.FromString(m.data) for _, _, m in
                 make_reader(f).iter_messages(topics=["/ground_truth/pose"], log_time_order=True)]
    gts = msgs["/ground_truth/pose"]
    assert len(gts) == len(truth) == summary["steps"]
    for (_, got, kind), want in zip(gts, truth, strict=True):
        assert kind == "geometry_msgs/msg/PoseStamped" and got.header.frame_id == want.frame_id == "map"
        assert (got.header.stamp.sec, got.header.stamp.nanosec) == (want.timestamp.seconds, want.timestamp.nanos)
        assert list(_row(got.pose)) == list(_row(want.pose))
    assert _latched(out) == {"/tf_static"}  # sent once, for a late subscriber: transient_local / latched


def _latched(bag):
    """The topics of a bag offered as latched: a ROS 2 bag's transient_local, reliable, keep-last-1 QoS (its
    metadata.yaml; every other topic none), a ROS 1 bag's `latching: 1` connections (every other one unlatched)."""
    if bag.is_dir():
        import yaml

        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        topics = [t["topic_metadata"] for t in info["topics_with_message_count"]]
        latched = {t["name"] for t in topics if t["offered_qos_profiles"]}
        for t in topics:
            if t["name"] in latched:
                (q,) = t["offered_qos_profiles"]
                assert (q["durability"], q["reliability"], q["history"], q["depth"]) == \
                    ("transient_local", "reliable", "keep_last", 1)
        return latched
    from rosbags.rosbag1 import Reader

    with Reader(bag) as reader:
        assert {c.ext.latching for c in reader.connections} <= {1, None}
        return {c.topic for c in reader.connections if c.ext.latching == 1}


def test_evo_reads_the_ros2_bag(cli, run, tmp_path):
    bag = tmp_path / "bag"
    assert cli("export", str(run / "run.mcap"), "--format", "ros2", "-o", str(bag)).returncode == 0
    r = subprocess.run(["evo_traj", "bag2", str(bag), "/slam/pose"], capture_output=True, text=True, cwd=tmp_path,
                       env={**os.environ, "MPLBACKEND": "Agg"}, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"{len(_tum(run))} poses" in r.stdout
    # the bag's ground truth against its estimate: the run's own ATE (evo prints 6 decimals)
    from test_evo import evo

    summary = json.loads((run / "summary.json").read_text())
    assert evo("evo_ape", "bag2", str(bag), "/ground_truth/pose", "/slam/pose") == \
        pytest.approx(summary["ate_rmse_m"], abs=2e-6)


def test_topic_is_refused_for_a_bag(cli, run, tmp_path):
    for fmt in ("ros2", "ros1"):
        r = cli("export", str(run / "run.mcap"), "--format", fmt, "--topic", "/ground_truth/pose",
                "-o", str(tmp_path / "bag"))
        assert r.returncode == 2 and r.stderr.strip().count("\n") == 0
        assert "--topic is for --format tum" in r.stderr and "holds every topic" in r.stderr
        assert not (tmp_path / "bag").exists()
    r = cli("export", "--help")
    assert r.returncode == 0 and all(t in " ".join(r.stdout.split()) for t in ("/map", "/ground_truth/pose"))


def _one_channel_mcap(path, topic, schema, encoding, messages):
    """An MCAP of one channel, as a user or another tool writes one: `messages` (bytes) a second apart."""
    from mcap.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema(schema, "protobuf" if encoding == "protobuf" else "jsonschema", b"{}")
        cid = w.register_channel(topic, encoding, sid)
        for i, data in enumerate(messages):
            w.add_message(cid, log_time=i * 10**9, publish_time=i * 10**9, data=data)
        w.finish()
    return path


def _ros2_bags_own_mcap(tmp_path):
    """A ROS 2 bag (MCAP storage) of /slam/pose as PoseWithCovarianceStamped (CDR): its own .mcap file."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = get_typestore(Stores.ROS2_HUMBLE)
    kind = "geometry_msgs/msg/PoseWithCovarianceStamped"
    T = {name.split("/")[-1]: ts.types[name] for name in (  # noqa: N806 - message classes
        "builtin_interfaces/msg/Time", "std_msgs/msg/Header", "geometry_msgs/msg/Point", "geometry_msgs/msg/Quaternion",
        "geometry_msgs/msg/Pose", "geometry_msgs/msg/PoseWithCovariance", kind)}
    bag = tmp_path / "theirs"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/slam/pose", kind, typestore=ts)
        for i in range(3):
            pose = T["Pose"](T["Point"](float(i), 0.0, 0.0), T["Quaternion"](0.0, 0.0, 0.0, 1.0))
            msg = T["PoseWithCovarianceStamped"](T["Header"](T["Time"](i, 0), "map"),
                                                 T["PoseWithCovariance"](pose, np.zeros(36)))
            w.write(conn, i * 10**9, ts.serialize_cdr(msg, kind))
    return bag / "theirs.mcap"


def test_an_mcap_slamcore_did_not_write_is_refused_in_one_line(cli, tmp_path):
    """A ROS 2 bag's own .mcap (CDR /slam/pose), a hand-made JSON /slam/pose and a PoseInFrame channel whose bytes
    are no PoseInFrame: one line each (exit 2), for a bag as for TUM, and nothing written."""
    cases = {
        "cdr": (_ros2_bags_own_mcap(tmp_path), "geometry_msgs/msg/PoseWithCovarianceStamped (cdr)"),
        "json": (_one_channel_mcap(tmp_path / "json.mcap", "/slam/pose", "mypose", "json", [b'{"x": 1}']),
                 "mypose (json)"),
    }
    for name, (log, what) in cases.items():
        for fmt in ("ros2", "tum") if name == "cdr" else ("ros1", "tum"):
            out = tmp_path / f"out-{fmt}"
            r = cli("export", str(log), "--format", fmt, "-o", str(out))
            assert r.returncode == 2 and r.stderr.strip().count("\n") == 0, r.stderr
            assert "not a slamcore run's log" in r.stderr and "this is a bug" not in r.stderr
            assert not out.exists()
            if fmt != "tum":
                assert f"/slam/pose holds {what}, not foxglove.PoseInFrame (protobuf)" in r.stderr
                assert ("a ROS 2 bag's own .mcap is a bag already" in r.stderr) == (name == "cdr")
            else:  # none to choose from: no "choose one with --topic"
                assert "it has no pose topic slamcore can export" in r.stderr and "--topic" not in r.stderr
    bad = _one_channel_mcap(tmp_path / "bad.mcap", "/slam/pose", "foxglove.PoseInFrame", "protobuf", [b"\xff" * 8])
    for fmt in ("ros2", "tum"):
        r = cli("export", str(bad), "--format", fmt, "-o", str(tmp_path / f"bad-{fmt}"))
        assert r.returncode == 2 and r.stderr.strip().count("\n") == 0, r.stderr
        assert "/slam/pose at log time 0 ns: not a foxglove.PoseInFrame message" in r.stderr
        assert not (tmp_path / f"bad-{fmt}").exists()


def test_a_foxglove_pose_without_covariance_exports_as_covariance_unknown(cli, tmp_path):
    """A plain Foxglove MCAP of /slam/pose (no /slam/pose_covariance): the bag's poses are its poses, each with an
    all-zero covariance, ROS's "covariance unknown" (not -1 in element 0: "no estimate, disregard it")."""
    from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
    from mcap_protobuf.writer import Writer

    log = tmp_path / "plain.mcap"
    with open(log, "wb") as f, Writer(f) as w:
        for i in range(4):
            msg = PoseInFrame(frame_id="map")
            msg.timestamp.seconds, msg.pose.position.x, msg.pose.position.y = i, 0.5 * i, -1.0
            msg.pose.orientation.z, msg.pose.orientation.w = np.sin(0.1 * i), np.cos(0.1 * i)
            w.write_message("/slam/pose", msg, log_time=i * 10**9, publish_time=i * 10**9)
    r = cli("export", str(log), "--format", "ros2", "-o", str(tmp_path / "bag"))
    assert r.returncode == 0, r.stderr
    poses = _read(tmp_path / "bag")["/slam/pose"]
    assert [(_stamp(m.header), m.pose.pose.position.x, m.pose.pose.orientation.z) for _, m, _ in poses] == \
        [(float(i), 0.5 * i, np.sin(0.1 * i)) for i in range(4)]
    assert all(not m.pose.covariance.any() for _, m, _ in poses)


def test_an_export_replaces_only_its_own_bag(cli, run, tmp_path):
    log = str(run / "run.mcap")
    bag = tmp_path / "bag"
    assert cli("export", log, "--format", "ros2", "-o", str(bag)).returncode == 0
    r = cli("export", log, "--format", "ros2", "-o", str(bag))  # slamcore's own export: replaced
    assert r.returncode == 0, r.stderr
    (bag / "notes.md").write_text("mine")
    r = cli("export", log, "--format", "ros2", "-o", str(bag))
    assert r.returncode == 2 and "'notes.md'" in r.stderr and (bag / "notes.md").read_text() == "mine"
    user = tmp_path / "user"
    user.mkdir()
    (user / "data.txt").write_text("mine")
    r = cli("export", log, "--format", "ros2", "-o", str(user))
    assert r.returncode == 2 and "not a slamcore export's" in r.stderr and sorted(os.listdir(user)) == ["data.txt"]
    mine = tmp_path / "mine.bag"
    mine.write_text("not a bag")
    r = cli("export", log, "--format", "ros1", "-o", str(mine))
    assert r.returncode == 2 and "not a ROS 1 bag slamcore exported" in r.stderr and mine.read_text() == "not a bag"
    r = cli("export", log, "--format", "ros1", "-o", str(tmp_path / "a.bag"))
    assert r.returncode == 0, r.stderr
    assert cli("export", log, "--format", "ros1", "-o", str(tmp_path / "a.bag")).returncode == 0  # its own: replaced


def test_without_rosbags_one_line_names_the_extra(cli, run, tmp_path):
    block = tmp_path / "block" / "rosbags"
    block.mkdir(parents=True)
    (block / "__init__.py").write_text("raise ImportError('rosbags is not installed')\n")
    r = cli("export", str(run / "run.mcap"), "--format", "ros2", "-o", str(tmp_path / "bag"),
            env={"PYTHONPATH": str(block.parent)})
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "pip install 'slamcore[ros]'" in r.stderr
    assert not (tmp_path / "bag").exists()


@pytest.mark.parametrize("fmt", ["ros2", "ros1"])
def test_a_laser_runs_scans_are_in_the_bag(cli, tmp_path, fmt):
    """ACES for 20 s: every scan the run logged (decoded by the laser plugin's own reader) is a LaserScan in frame
    `laser`, whose mounting on /tf_static is the scan's."""
    from sensors.laser.modality import SCAN, LaserScans
    from slamcore.record.reader import log_messages, open_log
    from tests.conftest import dataset, need

    clf = need(dataset("radish-raw", "aces.clf.bz2"))
    run = tmp_path / "run"
    r = cli("run", "configs/aces.yaml", "--set", f"source.path={clf}", "--set", "source.duration_s=20",
            "--set", "output.sinks.plot=false", "-o", str(run))
    assert r.returncode == 0, r.stderr
    f, reader, _ = open_log(run / "run.mcap")
    try:
        logged = [LaserScans().decode(m.data) for _, m in log_messages(reader, run / "run.mcap", [SCAN])]
    finally:
        f.close()
    out = tmp_path / ("bag" if fmt == "ros2" else "run.bag")
    assert cli("export", str(run / "run.mcap"), "--format", fmt, "-o", str(out)).returncode == 0
    msgs = _read(out)
    scans = [m for _, m, _ in msgs[SCAN]]
    assert len(scans) == len(logged) > 100
    for got, want in zip(scans, logged, strict=True):
        assert got.header.frame_id == "laser" and _stamp(got.header) == round(want.t, 6)
        np.testing.assert_array_equal(got.ranges, np.asarray(want.ranges, np.float32))
        assert got.angle_min == np.float32(want.angle_min) and got.angle_max == np.float32(want.angle_max)
        assert got.angle_increment == pytest.approx((want.angle_max - want.angle_min) / (len(want.ranges) - 1))
        finite = got.ranges[np.isfinite(got.ranges)]  # REP 117: a range at range_max or beyond is no return
        assert finite.max() < got.range_max == np.nextafter(finite.max(), np.float32(np.inf))
    (_, static, _), = msgs["/tf_static"]
    assert len(msgs["/map"]) == 1 and _latched(out) == {"/tf_static", "/map"}  # sent once: latched
    mount, = [s for s in static.transforms if s.child_frame_id == "laser"]
    tr, q = mount.transform.translation, mount.transform.rotation
    x, y, yaw = logged[0].mount
    assert mount.header.frame_id == "base_link"
    np.testing.assert_allclose([tr.x, tr.y, 2 * np.arctan2(q.z, q.w)], [x, y, yaw], rtol=0, atol=1e-12)
