"""The live view (`slamcore run --live`): a real WebSocket client speaks Foxglove's protocol to a run."""

from __future__ import annotations

import asyncio
import base64
import json
import os
import signal
import socket
import struct
import subprocess
import sys
import time
from argparse import ArgumentParser
from pathlib import Path

import numpy as np
import pytest
import websockets
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from mcap.reader import make_reader

from slamcore.commands.run import run_options
from slamcore.live import DEFAULT_HOST, DEFAULT_PORT, LiveServer, parse_address
from slamcore.sinks.mcap import LiveOptions

ROOT = Path(__file__).resolve().parents[1]
SIM = str(ROOT / "configs" / "sim.yaml")
SUBPROTOCOL = "foxglove.sdk.v1"  # Foxglove's WebSocket protocol as the sdk's server speaks it
STEPS = 20  # 2 s of the simulator's log at 10 Hz


def start_run(*args: str) -> tuple[subprocess.Popen, str]:
    """`slamcore run ... --live 127.0.0.1:0` in a subprocess, and the URL it prints on stderr."""
    p = subprocess.Popen([sys.executable, "-m", "slamcore.cli", "run", *args], cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    line = p.stderr.readline()
    assert line.startswith("slamcore: live view on ws://127.0.0.1:"), line + p.stderr.read()
    return p, line.split()[4]


async def frames(url: str, topics: list[str], late: dict[str, str] | None = None, drop_after: int | None = None):
    """Connect, read the advertise op, subscribe to `topics`, and gather each binary message-data frame (op 1:
    subscription id, log time in ns, payload) until the server closes. `late`: once a message of the key's topic
    has come, subscribe to the value's. `drop_after`: disconnect after so many frames. Returns (advertised
    channels by topic, frames by topic as (log time, payload, arrival)."""
    ws = await websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None)
    assert ws.subprotocol == SUBPROTOCOL
    channels, by_sub, got, n = {}, {}, {}, 0

    async def subscribe(topic: str) -> None:
        sub = len(by_sub) + 1
        by_sub[sub] = topic
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": sub, "channelId":
                                                                        channels[topic]["id"]}]}))
    try:
        async for msg in ws:
            if isinstance(msg, str):
                op = json.loads(msg)
                if op["op"] == "advertise" and not channels:
                    channels = {c["topic"]: c for c in op["channels"]}
                    for topic in topics:
                        await subscribe(topic)
                continue
            assert msg[0] == 1, msg[0]
            sub, log_time = struct.unpack_from("<IQ", msg, 1)
            topic = by_sub[sub]
            got.setdefault(topic, []).append((log_time, msg[13:], time.monotonic()))
            if late and topic in late:
                await subscribe(late.pop(topic))
            n += 1
            if drop_after is not None and n >= drop_after:
                break
    except websockets.ConnectionClosed:
        pass
    finally:
        await ws.close()
    return channels, got


def logged(path: Path, topic: str) -> tuple[list[tuple[int, bytes]], object]:
    """A topic's messages in run.mcap (log time, bytes) and its schema record."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        messages = [(m.log_time, m.data) for _, _, m in reader.iter_messages(topics=[topic])]
        summary = reader.get_summary()
    channel = next(c for c in summary.channels.values() if c.topic == topic)
    return messages, summary.schemas[channel.schema_id]


def test_a_client_receives_the_runs_poses_as_trajectory_tum_holds_them(tmp_path):
    out = tmp_path / "run"
    p, url = start_run(SIM, "-o", str(out), "--set", f"source.steps={STEPS}", "--set", "output.sinks.plot=false",
                       "--no-progress", "--live", "127.0.0.1:0", "--realtime", "--wait-for-viewer")

    async def clients():  # one that leaves mid-run, one that stays: the run goes on for the second
        return await asyncio.gather(
            frames(url, ["/slam/pose"], late={"/slam/pose": "/ground_truth/landmarks"}),
            frames(url, ["/slam/pose"], drop_after=3))

    (channels, got), (_, dropped) = asyncio.run(asyncio.wait_for(clients(), 60))
    stdout, err = p.communicate(timeout=60)
    assert p.returncode == 0, err
    assert len(dropped["/slam/pose"]) == 3

    poses_logged, schema = logged(out / "run.mcap", "/slam/pose")
    pose = channels["/slam/pose"]  # advertised as run.mcap declares it: schema, encodings
    assert (pose["schemaName"], pose["encoding"], pose["schemaEncoding"]) == (schema.name, "protobuf", "protobuf")
    assert base64.b64decode(pose["schema"]) == schema.data
    received = got["/slam/pose"]
    assert [(t, data) for t, data, _ in received] == poses_logged  # every step's frame, byte for byte

    tum = np.loadtxt(out / "trajectory.tum")
    assert len(received) == len(tum) == STEPS
    for (log_time, data, _), row in zip(received, tum, strict=True):
        msg = PoseInFrame.FromString(data)
        stamp = msg.timestamp.seconds + 1e-9 * msg.timestamp.nanos
        assert log_time == round(stamp * 1e9) and abs(stamp - row[0]) < 1e-9
        p_, q = msg.pose.position, msg.pose.orientation
        assert np.allclose([p_.x, p_.y, p_.z, q.x, q.y, q.z, q.w], row[1:], rtol=0, atol=6e-10)

    # --realtime: the frames came no faster than the log's clock (step k at t_k - t_0 after the first)
    arrival = np.array([a for _, _, a in received])
    log_s = np.array([t for t, _, _ in received]) * 1e-9
    assert np.all(arrival - arrival[0] >= log_s - log_s[0] - 0.05)
    # the true landmarks, sent once at the first step, reach a viewer that subscribes later (latched)
    landmarks, _ = logged(out / "run.mcap", "/ground_truth/landmarks")
    assert [(t, d) for t, d, _ in got["/ground_truth/landmarks"]] == landmarks
    assert_free(url)  # the server was stopped with the run
    from slamcore.record.reader import read_log

    log = read_log(out / "run.mcap")  # the run's choice of a live view is recorded, and a replay leaves it out
    assert "live" in log.config()["output"]["sinks"] and "live" not in log.replay_config()["output"]["sinks"]


def test_the_server_stops_after_a_failed_run(monkeypatch, capsys):
    from slamcore.config import load_config
    from slamcore.record.writer import RunRecorder
    from slamcore.run import run

    def fails(self, record):
        if record.inputs.step == 2:
            raise OSError(28, "No space left on device", "run.mcap")

    monkeypatch.setattr(RunRecorder, "step", fails)
    cfg = load_config(SIM, ["source.steps=5", "output.sinks.live.enabled=true", "output.sinks.live.port=0",
                            "output.sinks.progress=false"])
    with pytest.raises(OSError):
        run(cfg)
    url = capsys.readouterr().err.split()[4]
    assert_free(url)


def assert_free(url: str) -> None:
    """Nothing listens on the URL's port any more: another live view can take it."""
    LiveServer("127.0.0.1", int(url.rsplit(":", 1)[1])).close()


def test_without_run_mcap_the_live_sink_serves_the_same_channels(tmp_path):
    out = tmp_path / "run"
    p, url = start_run(SIM, "-o", str(out), "--set", f"source.steps={STEPS}", "--set", "output.sinks.plot=false",
                       "--set", "output.sinks.mcap=false", "--no-progress", "--live", "127.0.0.1:0",
                       "--wait-for-viewer")
    channels, got = asyncio.run(asyncio.wait_for(frames(url, ["/slam/pose"]), 60))
    stdout, err = p.communicate(timeout=60)
    assert p.returncode == 0, err
    assert not (out / "run.mcap").exists()
    pose = channels["/slam/pose"]
    assert pose["schemaName"] == PoseInFrame.DESCRIPTOR.full_name == "foxglove.PoseInFrame"
    tum = np.loadtxt(out / "trajectory.tum")
    assert len(got["/slam/pose"]) == len(tum) == STEPS
    for (log_time, data, _), row in zip(got["/slam/pose"], tum, strict=True):
        msg = PoseInFrame.FromString(data)
        p_, q = msg.pose.position, msg.pose.orientation
        assert abs(log_time * 1e-9 - row[0]) < 1e-9
        assert np.allclose([p_.x, p_.y, p_.z, q.x, q.y, q.z, q.w], row[1:], rtol=0, atol=6e-10)
    assert_free(url)


def test_the_live_view_listens_on_loopback_unless_told(tmp_path):
    args = ArgumentParser()
    run_options(args)
    assert args.parse_args(["--live"]).live == f"{DEFAULT_HOST}:{DEFAULT_PORT}" == "127.0.0.1:8765"
    assert LiveOptions().host == DEFAULT_HOST and parse_address("9000") == ("127.0.0.1", 9000)
    assert parse_address("0.0.0.0:9000") == ("0.0.0.0", 9000) and parse_address("[::1]:0") == ("::1", 0)
    server = LiveServer(LiveOptions().host, 0)
    try:  # the bound address, from the kernel's table of listening sockets
        listening = [line.split() for line in Path("/proc/net/tcp").read_text().splitlines()[1:]]
        bound = {a for a, state in ((f[1], f[3]) for f in listening) if state == "0A"
                 and int(a.split(":")[1], 16) == server.port}
        assert bound == {f"0100007F:{server.port:04X}"}  # 127.0.0.1, little-endian
    finally:
        server.close()


def run_main(capsys, *args: str) -> tuple[int, list[str]]:
    """`slamcore run SIM ...` in this process: its exit code and its stderr's lines."""
    from slamcore.cli import main

    code = main(["run", SIM, "--set", "source.steps=3", "--no-progress", *args])
    return code, capsys.readouterr().err.strip().splitlines()


@pytest.mark.parametrize(("address", "says"), [
    ("host:", "HOST:PORT"), ("a:b:c", "HOST:PORT"), ("127.0.0.1:80x", "HOST:PORT"),
    ("nohost:99999", "port 99999 is out of range"), ("no-such-host.invalid:8765", "does not resolve"),
    ("configs/sim.yaml", "put --live after the config")])
def test_a_bad_address_is_one_line(capsys, address, says):
    code, err = run_main(capsys, "--live", address)
    assert code == 2 and len(err) == 1 and says in err[0] and address in err[0], err


def test_a_port_in_use_is_one_line_before_the_output_folder_is_touched(capsys, tmp_path):
    """A live view that cannot start is refused before the run: a previous run in the same folder stays."""
    out = tmp_path / "run"
    assert run_main(capsys, "-o", str(out))[0] == 0
    before = (out / "trajectory.tum").read_bytes()
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        code, err = run_main(capsys, "-o", str(out), "--live", f"127.0.0.1:{port}")
    assert code == 2 and len(err) == 1 and f"127.0.0.1:{port}" in err[0] and "in use" in err[0], err
    assert (out / "trajectory.tum").read_bytes() == before and len(before.splitlines()) == 3


def test_without_the_extra_live_is_one_line(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "foxglove", None)  # import fails as if foxglove-sdk were not installed
    code, err = run_main(capsys, "--live")
    assert code == 2 and len(err) == 1 and "pip install 'slamcore[live]'" in err[0], err


def test_realtime_without_live_is_refused(capsys):
    code, err = run_main(capsys, "--realtime")
    assert code == 2 and len(err) == 1 and "--live" in err[0], err


def test_ctrl_c_while_waiting_for_a_viewer_ends_the_run_and_frees_the_port(tmp_path):
    out = tmp_path / "run"
    p, url = start_run(SIM, "-o", str(out), "--set", f"source.steps={STEPS}", "--set", "output.sinks.plot=false",
                       "--no-progress", "--live", "127.0.0.1:0", "--wait-for-viewer")
    assert "waiting for a viewer" in p.stderr.readline()
    os.kill(p.pid, signal.SIGINT)
    stdout, err = p.communicate(timeout=60)
    assert p.returncode == 130 and "(interrupted)" in stdout and "Traceback" not in err, err
    assert len(np.loadtxt(out / "trajectory.tum", ndmin=2)) == 1  # the step it was in is written, whole
    assert_free(url)


def test_live_before_the_config_does_not_take_it_as_its_address():
    """`slamcore run --live configs/sim.yaml`: argparse gives the file to --live (its address is optional); the
    command takes it back as the config and serves the default address."""
    from argparse import Namespace

    from slamcore.commands.run import positional
    from slamcore.errors import ConfigError
    from slamcore.live import DEFAULT_HOST, DEFAULT_PORT

    args = Namespace(config=None, live=SIM)
    assert positional(args, "config", "a YAML config") == SIM and args.live == f"{DEFAULT_HOST}:{DEFAULT_PORT}"
    args = Namespace(config=None, live="127.0.0.1:0")
    with pytest.raises(ConfigError, match="give a YAML config"):
        positional(args, "config", "a YAML config")
