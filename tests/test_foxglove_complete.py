"""Foxglove, complete (issue 29, item 5), read back from run.mcap: the pose covariance is the particles' weighted
covariance, the odom frame's transforms compose to the estimate and carry the dead reckoning, the observations are
drawn to their landmarks, the ground truth and GPS leave trails, the mounts are sent again, no channel goes back
in time, a blown-up landmark is not drawn kilometres wide, and the shipped layout names only topics a run writes."""

import json

import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from test_datasets import VP, need
from test_foxglove import messages

from conftest import ROOT
from slamcore.config import load_config
from slamcore.metrics import quaternion_yaw, read_tum
from slamcore.record.foxglove import CAPPED_ALPHA, MAX_ELLIPSE_M, compose, landmark_scene
from slamcore.run import run_session
from slamcore.session import Session
from slamcore.sinks.base import Sink

NO_PLOT = ("--set", "output.sinks.plot=false")


def _yaw(q) -> float:
    return float(quaternion_yaw(np.array([[q.x, q.y, q.z, q.w]]))[0])


def _planar(position, q) -> np.ndarray:
    return np.array([position.x, position.y, _yaw(q)])


def _t(stamp) -> float:
    return stamp.seconds + 1e-9 * stamp.nanos


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    """A short demo run (known association, 60 steps, every map logged) and its folder."""
    from conftest import run_cli

    out = tmp_path_factory.mktemp("fx") / "sim"
    r = run_cli("run", "configs/sim.yaml", "-o", str(out), "--set", "steps=60", "--set",
                "output.sinks.mcap.landmarks_every=1", *NO_PLOT)
    assert r.returncode == 0, r.stderr
    return out, messages(out / "run.mcap")[1]


@pytest.fixture(scope="module")
def victoria_park(tmp_path_factory):
    """A short Victoria Park run (GPS, unknown association, the laser's scans) and its folder."""
    from conftest import run_cli

    out = tmp_path_factory.mktemp("fx") / "vp"
    r = run_cli("run", "configs/victoria_park.yaml", "-o", str(out), "--set", f"source.path={need(VP)}",
                "--set", "source.duration_s=40", "--set", "source.scans=true", *NO_PLOT)
    assert r.returncode == 0, r.stderr
    return out, messages(out / "run.mcap")[1]


class _Particles(Sink):
    """Keeps every step's particle poses and log weights (the truth the logged covariance is checked against)."""

    name = "test_particles"

    def __init__(self, cfg) -> None:
        super().__init__(cfg, None)
        self.kept: list[dict[str, np.ndarray]] = []

    def on_step(self, record) -> None:
        self.kept.append({k: np.array(v) for k, v in record.particles.fetch("pose", "log_weight").items()})


@pytest.mark.parametrize("estimate", ["mean", "cluster"])
def test_the_pose_covariance_is_the_particles_weighted_covariance(tmp_path, estimate):
    """numpy's weighted covariance of the step's particles (heading differences wrapped about the circular mean)
    is what /slam/pose_covariance holds; under `cluster` the demo's particles form one cloud, so the dominant
    cluster is all of them. The 2-sigma ellipse on /slam/pose_ellipse is that covariance's."""
    cfg = load_config("configs/sim.yaml", ["steps=30", "filter.particles=40", f"filter.estimate={estimate}",
                                           "output.sinks.plot=false"])
    session = Session(cfg)
    keep = _Particles(cfg)
    try:
        run_session(session, [*session.sinks(tmp_path / "o", False), keep])
    finally:
        session.close()
    _, msgs = messages(tmp_path / "o" / "run.mcap")
    logged = [json.loads(m.data) for t, m in msgs if t == "/slam/pose_covariance"]
    ellipses = [SceneUpdate.FromString(m.data).entities[0].spheres[0] for t, m in msgs if t == "/slam/pose_ellipse"]
    assert len(logged) == len(ellipses) == len(keep.kept) == 30
    truths = []
    for step, (got, ell, p) in enumerate(zip(logged, ellipses, keep.kept, strict=True)):
        w = np.exp(p["log_weight"] - p["log_weight"].max())
        w /= w.sum()
        pose = p["pose"].copy()
        mean_yaw = np.arctan2(w @ np.sin(pose[:, 2]), w @ np.cos(pose[:, 2]))
        pose[:, 2] = mean_yaw + np.angle(np.exp(1j * (pose[:, 2] - mean_yaw)))  # unwrapped about the mean
        truth = np.cov(pose.T, aweights=w, bias=True)
        assert got["step"] == step and got["frame_id"] == "map"
        np.testing.assert_allclose(np.reshape(got["covariance"], (3, 3)), truth, rtol=1e-9, atol=1e-15)
        major = 2 * 2 * np.sqrt(np.linalg.eigvalsh(truth[:2, :2])[1])
        assert ell.size.x == pytest.approx(major, rel=1e-9)
        truths.append(truth)
    if estimate == "mean":  # and the ROS 2 export carries it, read back by rosbags: x, y, yaw of the 6 x 6
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        from slamcore.ros_export import export_ros

        export_ros(tmp_path / "o" / "run.mcap", tmp_path / "bag")
        with AnyReader([tmp_path / "bag"], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            got = [reader.deserialize(raw, c.msgtype).pose.covariance.reshape(6, 6)
                   for c, _, raw in reader.messages() if c.topic == "/slam/pose"]
        assert len(got) == len(truths)
        for c, truth in zip(got, truths, strict=True):
            np.testing.assert_allclose(c[np.ix_([0, 1, 5], [0, 1, 5])], truth, rtol=1e-9, atol=1e-15)


def test_map_odom_base_link_composes_to_the_estimate_and_odom_is_dead_reckoning(sim):
    """/tf holds map -> odom and odom -> base_link a step, never map -> base_link; composed they are the estimate
    to 1e-9, and odom -> base_link (and /odometry/dead_reckoning, in frame odom) is dead_reckoning.tum."""
    out, msgs = sim
    tf = [FrameTransform.FromString(m.data) for t, m in msgs if t == "/tf"]
    assert not [f for f in tf if (f.parent_frame_id, f.child_frame_id) == ("map", "base_link")]
    above = {_t(f.timestamp): _planar(f.translation, f.rotation) for f in tf if f.child_frame_id == "odom"}
    below = {_t(f.timestamp): _planar(f.translation, f.rotation) for f in tf if f.child_frame_id == "base_link"}
    poses = [PoseInFrame.FromString(m.data) for t, m in msgs if t == "/slam/pose"]
    dr = [PoseInFrame.FromString(m.data) for t, m in msgs if t == "/odometry/dead_reckoning"]
    t_dr, tum_dr = read_tum(out / "dead_reckoning.tum")
    assert len(above) == len(below) == len(poses) == len(dr) == len(t_dr) == 60
    for p, d, t, row in zip(poses, dr, t_dr, tum_dr, strict=True):
        at = _t(p.timestamp)
        assert at == pytest.approx(t, abs=1e-6) and d.frame_id == "odom"
        est = _planar(p.pose.position, p.pose.orientation)
        got = compose(above[at], below[at])
        assert np.abs(got[:2] - est[:2]).max() < 1e-9 and abs(np.angle(np.exp(1j * (got[2] - est[2])))) < 1e-9
        np.testing.assert_allclose(below[at][:2], row[:2], atol=1e-8)  # TUM prints 9 decimals
        assert abs(np.angle(np.exp(1j * (below[at][2] - row[2])))) < 1e-8
        np.testing.assert_allclose(_planar(d.pose.position, d.pose.orientation), below[at], rtol=0, atol=1e-12)


def _labelled(scene) -> dict[int, np.ndarray]:
    e = scene.entities[0]
    return {int(tx.text): np.array([s.pose.position.x, s.pose.position.y]) for tx, s in
            zip(e.texts, e.spheres, strict=True)}


def test_each_observation_is_a_line_from_the_pose_to_its_landmark(sim):
    """Known association (the demo): each step's observation k is a line from the estimate (the sensor sits on
    the vehicle's origin in configs/sim.yaml) to the best particle's landmark with the observation's id, as
    /slam/landmarks of the same step labels it: green for a landmark seen before, blue for one started now."""
    _, msgs = sim
    obs = [json.loads(m.data) for t, m in msgs if t == "/observations"]
    lines = [SceneUpdate.FromString(m.data).entities[0] for t, m in msgs if t == "/slam/associations"]
    maps = [_labelled(SceneUpdate.FromString(m.data)) for t, m in msgs if t == "/slam/landmarks"]
    poses = [PoseInFrame.FromString(m.data).pose.position for t, m in msgs if t == "/slam/pose"]
    assert len(obs) == len(lines) == len(poses) == 60 and len(maps) == 61  # every step, and the last map again
    seen: set[int] = set()
    colours = {"new": set(), "matched": set()}
    total = 0
    for o, e, lm, p in zip(obs, lines, maps, poses, strict=False):
        assert e.frame_id == "map"
        ends = {}
        for line in e.lines:
            pts = np.array([(q.x, q.y, q.z) for q in line.points]).reshape(-1, 2, 3)
            np.testing.assert_allclose(pts[:, 0, :2], np.tile([p.x, p.y], (len(pts), 1)), atol=1e-12)
            for end in pts[:, 1, :2]:
                ends[tuple(np.round(end, 9))] = (line.color.r, line.color.g, line.color.b)
        expected = {tuple(np.round(lm[i], 9)) for i in o["ids"]}
        assert set(ends) == expected and len(ends) == len(set(o["ids"]))
        for i in o["ids"]:
            colours["matched" if i in seen else "new"].add(ends[tuple(np.round(lm[i], 9))])
        seen |= set(o["ids"])
        total += len(o["ids"])
    assert total > 100 and all(len(c) == 1 for c in colours.values()) and colours["new"] != colours["matched"]


def test_ground_truth_and_gps_leave_trails_and_mounts_are_sent_again(sim, victoria_park):
    """/ground_truth/path ends with every ground-truth pose; /ground_truth/gps_path with every GPS fix, in the GPS
    frame; the sensor's mount is on /tf again at least every second of log time (a viewer that seeks keeps it)."""
    _, msgs = sim
    truth = [_planar(PoseInFrame.FromString(m.data).pose.position, PoseInFrame.FromString(m.data).pose.orientation)
             for t, m in msgs if t == "/ground_truth/pose"]
    trail = PosesInFrame.FromString([m.data for t, m in msgs if t == "/ground_truth/path"][-1])
    np.testing.assert_allclose([_planar(q.position, q.orientation) for q in trail.poses], truth, atol=1e-12)
    out, msgs = victoria_park
    fixes = [SceneUpdate.FromString(m.data).entities[0].spheres[0].pose.position for t, m in msgs
             if t == "/ground_truth/gps"]
    gps = PosesInFrame.FromString([m.data for t, m in msgs if t == "/ground_truth/gps_path"][-1])
    assert gps.frame_id == "gps" and len(gps.poses) == len(fixes) > 10
    np.testing.assert_allclose([(q.position.x, q.position.y) for q in gps.poses], [(f.x, f.y) for f in fixes])
    mounts = [m.log_time * 1e-9 for t, m in msgs if t == "/tf" and FrameTransform.FromString(m.data).child_frame_id
              == "sensor"]
    steps = [m.log_time * 1e-9 for t, m in msgs if t == "/slam/pose"]
    assert mounts[0] == steps[0] and len(mounts) >= 30
    assert np.diff(mounts + [steps[-1]]).max() < 1.0 + np.diff(steps).max()


def test_victoria_parks_lines_start_at_the_laser(victoria_park):
    """Victoria Park's laser sits 3.78 m ahead and 0.5 m left of the rear axle (measurement.offset): each
    association line starts there on the estimate; unknown association draws matched and new landmarks."""
    _, msgs = victoria_park
    poses = {m.log_time: PoseInFrame.FromString(m.data).pose for t, m in msgs if t == "/slam/pose"}
    kinds, n = set(), 0
    for t, m in msgs:
        if t == "/slam/associations":
            pose = poses[m.log_time]
            laser = compose(_planar(pose.position, pose.orientation), np.array([3.78, 0.50, 0.0]))
            for line in SceneUpdate.FromString(m.data).entities[0].lines:
                kinds.add((line.color.r, line.color.g, line.color.b))
                starts = np.array([(q.x, q.y) for q in line.points])[::2]
                np.testing.assert_allclose(starts, np.tile(laser[:2], (len(starts), 1)), atol=1e-9)
                n += len(starts)
    assert n > 50 and len(kinds) >= 2


@pytest.mark.parametrize("which", ["sim", "victoria_park"])
def test_no_channel_goes_back_in_time(which, request):
    """Log times never decrease on any channel, map -> gps (known only at the end) included, which comes last."""
    _, msgs = request.getfixturevalue(which)
    last: dict[str, int] = {}
    for topic, m in msgs:
        assert m.log_time >= last.get(topic, 0), topic
        assert m.publish_time == m.log_time
        last[topic] = m.log_time
    if which == "victoria_park":
        (gps_tf,) = [m for t, m in msgs if t == "/tf" and FrameTransform.FromString(m.data).child_frame_id == "gps"]
        assert gps_tf.log_time == max(m.log_time for _, m in msgs if _ == "/slam/pose")


def test_a_blown_up_landmark_is_drawn_no_wider_than_the_cap():
    """A landmark of covariance diag(1e12, 1e6) m^2 (2-sigma axes 4000 km and 4 km) is drawn MAX_ELLIPSE_M wide, its
    shape kept, fainter; an ordinary one (diag(4, 1): axes 8 m and 4 m) as it is."""
    covs = np.array([np.diag([1e12, 1e6]), np.diag([4.0, 1.0])])
    scene = SceneUpdate.FromString(landmark_scene(0.0, np.zeros((2, 2)), covs, "m", (1, 0, 0, 0.8)))
    big, small = scene.entities[0].spheres
    assert (big.size.x, big.size.y) == pytest.approx((MAX_ELLIPSE_M, MAX_ELLIPSE_M * 1e-3))
    assert big.color.a == pytest.approx(0.8 * CAPPED_ALPHA)
    assert (small.size.x, small.size.y, small.color.a) == pytest.approx((8.0, 4.0, 0.8))


def _layout_topics(node) -> set[str]:
    """Every ROS-style topic name a Foxglove layout names (a string value or key starting with '/')."""
    found = set()
    if isinstance(node, dict):
        for k, v in node.items():
            if isinstance(k, str) and k.startswith("/"):
                found.add(k)
            found |= _layout_topics(v)
    elif isinstance(node, list):
        for v in node:
            found |= _layout_topics(v)
    elif isinstance(node, str) and node.startswith("/"):
        found.add(node.split(".")[0])  # a plot's path: /slamcore/timing.block_ms.FB2
    return found


def test_the_shipped_layout_names_only_topics_a_run_writes(sim, victoria_park, tmp_path, cli):
    layout = json.loads((ROOT / "docs" / "foxglove-layout.json").read_text())
    r = cli("run", "configs/sim_camera.yaml", "-o", str(tmp_path / "c"), "--set", "steps=3", *NO_PLOT)
    assert r.returncode == 0, r.stderr
    written = {t for t, _ in sim[1]} | {t for t, _ in victoria_park[1]} | \
        {t for t, _ in messages(tmp_path / "c" / "run.mcap")[1]}
    named = _layout_topics(layout)
    assert {"/slam/pose", "/slam/associations", "/slamcore/timing", "/map", "/camera/image"} <= named
    assert named <= written, sorted(named - written)
