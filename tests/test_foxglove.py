"""The Foxglove view, read back from the MCAP (issue 18, item 8): every sensor's mount as a transform from the
config, GPS as a topic placed by the alignment the ATE used, a path that grows linearly, no empty channels,
sequence numbers set."""

import json

import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap.reader import make_reader
from test_datasets import VP, need

from slamcore.metrics import read_tum


def messages(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        out = [(c.topic, m) for _, c, m in reader.iter_messages()]
    return summary, out


def transforms(msgs) -> dict[tuple[str, str], FrameTransform]:
    found = {}
    for topic, m in msgs:
        if topic == "/tf":
            tf = FrameTransform.FromString(m.data)
            found.setdefault((tf.parent_frame_id, tf.child_frame_id), tf)
    return found


def rotate(q, v):
    """v rotated by the unit quaternion q (x, y, z, w)."""
    u, w = np.array([q.x, q.y, q.z]), q.w
    return v + 2 * w * np.cross(u, v) + 2 * np.cross(u, np.cross(u, v))


def test_channels_sequences_and_a_linear_path(cli, tmp_path):
    out = tmp_path / "s"
    r = cli("run", "configs/sim.yaml", "-o", str(out), "--set", "steps=400", "--set", "output.sinks.mcap.path_every=10",
            "--set", "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr
    summary, msgs = messages(out / "run.mcap")
    counts = summary.statistics.channel_message_counts
    assert all(counts.get(cid, 0) > 0 for cid in summary.channels), "an empty channel is declared"
    for channel in summary.channels.values():
        seqs = [m.sequence for t, m in msgs if t == channel.topic]
        assert seqs == list(range(len(seqs))), channel.topic
    poses = [len(PosesInFrame.FromString(m.data).poses) for t, m in msgs if t == "/slam/path"]
    # a segment every 10 steps (from the previous one's last pose) and the whole path once at the end
    assert poses[-1] == 400 and sum(poses[:-1]) <= 400 + len(poses)


def test_victoria_park_mounts_and_gps_in_the_aligned_frame(cli, tmp_path):
    out = tmp_path / "vp"
    r = cli("run", "configs/victoria_park.yaml", "-o", str(out), "--set", f"source.path={need(VP)}",
            "--set", "source.duration_s=60", "--set", "source.scans=true", "--set", "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr
    _, msgs = messages(out / "run.mcap")
    tf = transforms(msgs)
    laser = tf[("base_link", "laser")]  # the ACFR car's laser: 3.78 m ahead, 0.5 m left, beams from the right
    assert (laser.translation.x, laser.translation.y) == pytest.approx((3.78, 0.50))
    assert rotate(laser.rotation, np.array([1.0, 0, 0])) == pytest.approx([0, -1, 0], abs=1e-12)
    sensor = tf[("base_link", "sensor")]  # measurement.offset of configs/victoria_park.yaml: [3.78, 0.50, 0.0]
    assert (sensor.translation.x, sensor.translation.y, sensor.rotation.w) == pytest.approx((3.78, 0.50, 1.0))
    # the GPS fixes: one marker each, at their own times, as many as groundtruth.tum scored
    fixes = [SceneUpdate.FromString(m.data).entities[0] for t, m in msgs if t == "/ground_truth/gps"]
    t_gt, gt = read_tum(out / "groundtruth.tum")
    assert len(fixes) >= len(t_gt) and all(e.frame_id == "gps" for e in fixes)
    # map -> gps is the inverse of the alignment: a fix moved into the map lands on the aligned estimate
    g = tf[("map", "gps")]
    t_ref, at_ref = read_tum(out / "trajectory_at_reference.tum")
    err = []
    for e in fixes:
        t = e.timestamp.seconds + 1e-9 * e.timestamp.nanos
        i = int(np.argmin(np.abs(t_ref - t)))
        if abs(t_ref[i] - t) < 1e-5:
            p = e.spheres[0].pose.position
            in_map = rotate(g.rotation, np.array([p.x, p.y, 0.0]))[:2] + [g.translation.x, g.translation.y]
            err.append(np.linalg.norm(in_map - at_ref[i, :2]))
    s = json.loads((out / "summary.json").read_text())
    assert len(err) == len(t_gt) and np.sqrt(np.mean(np.square(err))) == pytest.approx(s["ate_rmse_m"], rel=1e-6)


def test_the_camera_frame_sits_where_the_config_mounts_it(cli, tmp_path):
    out = tmp_path / "c"
    r = cli("run", "configs/sim_camera.yaml", "-o", str(out), "--set", "steps=3", "--set", "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr
    import yaml

    cam = yaml.safe_load((out / "config.yaml").read_text())["measurement"]
    _, msgs = messages(out / "run.mcap")
    tf = transforms(msgs)[("base_link", "camera")]
    assert (tf.translation.x, tf.translation.y, tf.translation.z) == pytest.approx((cam["x"], cam["y"],
                                                                                   cam["height"]))
    # the optical axis (camera z) looks along the robot's heading turned by yaw and tilted down by pitch; image
    # rows (camera y) point down
    yaw, pitch = np.deg2rad(cam["yaw_deg"]), np.deg2rad(cam["pitch_deg"])
    ahead = np.array([np.cos(yaw) * np.cos(pitch), np.sin(yaw) * np.cos(pitch), -np.sin(pitch)])
    assert rotate(tf.rotation, np.array([0, 0, 1.0])) == pytest.approx(ahead, abs=1e-9)
    assert rotate(tf.rotation, np.array([0, 1.0, 0]))[2] < 0


def test_export_writes_a_tum_trajectory_evo_reads(cli, tmp_path):
    from test_evo import evo

    out = tmp_path / "s"
    assert cli("run", "configs/sim.yaml", "-o", str(out), "--set", "steps=50", "--set", "output.sinks.plot=false") \
        .returncode == 0
    for topic, file in (("/slam/pose", "trajectory.tum"), ("/ground_truth/pose", "groundtruth.tum")):
        r = cli("export", str(out / "run.mcap"), "-o", str(tmp_path / "x.tum"), "--topic", topic)
        assert r.returncode == 0, r.stderr
        (t_a, a), (t_b, b) = read_tum(tmp_path / "x.tum"), read_tum(out / file)
        assert np.allclose(t_a, t_b, atol=1e-6) and np.allclose(a, b, atol=1e-6)
        if topic == "/slam/pose":
            s = json.loads((out / "summary.json").read_text())
            assert evo("evo_ape", "tum", str(out / "groundtruth.tum"), str(tmp_path / "x.tum")) == \
                pytest.approx(s["ate_rmse_m"], abs=2e-6)
    r = cli("export", str(out / "run.mcap"), "-o", str(tmp_path / "y.tum"), "--topic", "/nope")
    assert r.returncode == 2 and "no /nope channel; the topics it can export: " in r.stderr and "/slam/pose" in r.stderr


def test_landmarks_carry_their_ids_as_labels(cli, tmp_path):
    """Each landmark of /slam/landmarks has a label with its id above it. With known association (configs/sim.yaml)
    a landmark's id is the true landmark's, so each labelled landmark lies near the true landmark of its label."""
    out = tmp_path / "ids"
    r = cli("run", "configs/sim.yaml", "--out", str(out), "--set", "steps=300", "--set", "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr
    _, msgs = messages(out / "run.mcap")
    entity = SceneUpdate.FromString([m for t, m in msgs if t == "/slam/landmarks"][-1].data).entities[0]
    truth = SceneUpdate.FromString(next(m for t, m in msgs if t == "/ground_truth/landmarks").data).entities[0]
    true_xy = np.array([(s.pose.position.x, s.pose.position.y) for s in truth.spheres])
    assert len(entity.texts) == len(entity.spheres) > 20
    for text, sphere in zip(entity.texts, entity.spheres, strict=True):
        assert (text.pose.position.x, text.pose.position.y) == (sphere.pose.position.x, sphere.pose.position.y)
        assert text.billboard and text.pose.position.z > 0
        i = int(text.text)
        assert np.hypot(*(true_xy[i] - (sphere.pose.position.x, sphere.pose.position.y))) < 1.0, i
