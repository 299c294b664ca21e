"""MCAP logs: Foxglove schemas, exact replay, info, and one-line errors for damaged or foreign files."""

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame
from mcap.reader import NonSeekingReader, make_reader
from mcap.writer import Writer

from conftest import ROOT
from slamcore.record.foxglove import poses_in_frame

SHORT = ("--set", "source.steps=120", "--set", "output.sinks.plot=false")
FOXGLOVE = {"/slam/pose": "foxglove.PoseInFrame", "/slam/particles": "foxglove.PosesInFrame",
            "/slam/landmarks": "foxglove.SceneUpdate", "/slam/path": "foxglove.PosesInFrame",
            "/ground_truth/pose": "foxglove.PoseInFrame", "/tf": "foxglove.FrameTransform"}


def test_numpy_encoded_particles_decode_with_protobuf(rng):
    poses = rng.normal(0, 5, (300, 3))
    msg = PosesInFrame.FromString(poses_in_frame(1234.5678, poses, "map"))
    assert msg.frame_id == "map" and msg.timestamp.seconds == 1234 and abs(msg.timestamp.nanos - 567800000) < 2
    got = np.array([[p.position.x, p.position.y, 2 * np.arctan2(p.orientation.z, p.orientation.w)]
                    for p in msg.poses])
    assert np.array_equal(got[:, :2], poses[:, :2])
    assert np.allclose(np.cos(got[:, 2] - poses[:, 2]), 1.0)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    from conftest import run_cli

    out = tmp_path_factory.mktemp("rec") / "run"
    r = run_cli("run", "configs/sim.yaml", "--out", str(out), *SHORT)
    assert r.returncode == 0, r.stderr
    return out


def test_every_run_logs_foxglove_channels_and_its_config(recorded):
    with open(recorded / "run.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = [a.name for a in reader.iter_attachments()]
    for topic, schema in FOXGLOVE.items():
        assert topics[topic] == schema
    assert counts["/slam/pose"] == counts["/odometry"] == counts["/slam/particles"] == 120
    assert meta["slamcore.run"]["config"] == (recorded / "config.yaml").read_text()
    assert "config.yaml" in attachments
    assert json.loads(meta["slamcore.summary"]["summary"]) == json.loads((recorded / "summary.json").read_text())


def test_replay_reproduces_the_trajectory_byte_for_byte(cli, recorded, tmp_path):
    r = cli("replay", str(recorded / "run.mcap"), "--out", str(tmp_path / "replay"))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "replay" / "trajectory.tum").read_bytes() == (recorded / "trajectory.tum").read_bytes()
    # a replay of the replay too, and another config changes the result
    r = cli("replay", str(tmp_path / "replay" / "run.mcap"), "--out", str(tmp_path / "again"))
    assert (tmp_path / "again" / "trajectory.tum").read_bytes() == (recorded / "trajectory.tum").read_bytes()
    r = cli("replay", str(recorded / "run.mcap"), "--out", str(tmp_path / "other"), "--set", "seed=9")
    assert r.returncode == 0
    assert (tmp_path / "other" / "trajectory.tum").read_bytes() != (recorded / "trajectory.tum").read_bytes()


def test_info_lists_topics_span_and_config(cli, recorded):
    r = cli("info", str(recorded / "run.mcap"))
    assert r.returncode == 0, r.stderr
    assert "/slam/particles" in r.stdout and "foxglove.PosesInFrame" in r.stdout
    assert "12.000 s" in r.stdout  # 120 steps of 0.1 s
    assert "recorded config:" in r.stdout and "particles: 100" in r.stdout


def damaged(recorded, tmp_path, kind):
    data = (recorded / "run.mcap").read_bytes()
    p = tmp_path / f"{kind}.mcap"
    if kind == "truncated":
        p.write_bytes(data[: len(data) // 2])
    elif kind == "corrupted":
        mid = len(data) // 3
        p.write_bytes(data[:mid] + bytes(b ^ 0xFF for b in data[mid : mid + 64]) + data[mid + 64 :])
    elif kind == "not_mcap":
        p.write_text("t x y z qx qy qz qw\n")
    elif kind == "foreign":
        with open(p, "wb") as f:
            w = Writer(f)
            w.start()
            sid = w.register_schema("x", "jsonschema", b"{}")
            cid = w.register_channel("/chatter", "json", sid)
            w.add_message(cid, log_time=1, data=b"{}", publish_time=1)
            w.finish()
    return p


@pytest.mark.parametrize("kind,message", [
    ("truncated", "truncated or corrupted MCAP"), ("corrupted", "corrupt"),
    ("not_mcap", "not an MCAP file"), ("foreign", "not a slamcore log"),
])
def test_damaged_or_foreign_logs_give_one_line_and_exit_2(cli, recorded, tmp_path, kind, message):
    p = damaged(recorded, tmp_path, kind)
    for args in (("replay", str(p), "--out", str(tmp_path / "o")),
                 ("run", "/dev/null", "--set", "source.kind=mcap", "--set", f"source.path={p}")):
        r = cli(*args)
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and message in lines[0].lower() + lines[0], r.stderr
        assert str(p) in lines[0] and "Traceback" not in r.stderr


def test_a_killed_run_leaves_its_complete_chunks(tmp_path):
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "slamcore.cli", "run", "configs/sim.yaml", "--out", str(out),
                             "--set", "source.steps=100000", "--set", "output.sinks.plot=false",
                             "--set", "output.sinks.mcap.chunk_kib=64"], cwd=ROOT)
    log = tmp_path / "killed.partial" / "run.mcap"  # where a run writes until it ends (slamcore.outdir)
    deadline = time.time() + 60
    while time.time() < deadline and (not log.exists() or log.stat().st_size < 400_000):
        time.sleep(0.1)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    topics, ended = [], None
    with open(log, "rb") as f:
        try:
            for _schema, channel, _message in NonSeekingReader(f).iter_messages(log_time_order=False):
                topics.append(channel.topic)
        except Exception as exc:  # the file ends inside a record: the reader stops there
            ended = exc
    assert ended is not None
    steps = [t for t in topics if t == "/slam/pose"]
    assert len(steps) > 20  # the complete chunks read back, in order
    r = subprocess.run([sys.executable, "-m", "slamcore.cli", "info", str(log)], cwd=ROOT, capture_output=True,
                       text=True)
    assert r.returncode == 2 and "messages are readable up to the last complete chunk" in r.stderr

