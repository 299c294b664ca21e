"""Raw data as plugins: a third-party sensor's modality logs its data to MCAP, Foxglove reads its channel, replay
gives its run byte for byte; and the recorder names no sensor of its own."""

import ast
import importlib
import json
import subprocess
import sys

import numpy as np
import pytest
from mcap.reader import make_reader
from test_plugins import installed

from conftest import ROOT

EXAMPLE = ROOT / "docs" / "examples" / "slamcore-example-sensor"
BEACONS = ("--set", "source.kind=beacon_sim", "--set", "sensor.kind=beacons")
SHORT = ("--set", "source.steps=150", "--set", "output.sinks.plot=false")
PINGS = "/beacons/pings"
#: summary.json's keys that measure this machine's clock, not the run
CLOCK = {"wall_s", "block_ms", "step_ms", "transfer_ms"}


@pytest.fixture(scope="module")
def example_sensor():
    yield from installed(EXAMPLE, "slamcore-example-sensor")


@pytest.fixture(scope="module")
def beacon_run(example_sensor, tmp_path_factory):
    from conftest import run_cli

    out = tmp_path_factory.mktemp("beacons")
    r = run_cli("run", "configs/sim.yaml", "-o", str(out / "a"), *BEACONS, *SHORT)
    assert r.returncode == 0, r.stderr
    r = run_cli("replay", str(out / "a" / "run.mcap"), "-o", str(out / "b"), "--set", "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr
    return out


def _log(path):
    """(topic -> (schema name, schema encoding, schema data, message encoding), [(topic, log time, data)])."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        channels = {c.topic: (summary.schemas[c.schema_id].name, summary.schemas[c.schema_id].encoding,
                              summary.schemas[c.schema_id].data, c.message_encoding)
                    for c in summary.channels.values()}
        messages = [(c.topic, m.log_time, m.data) for _, c, m in reader.iter_messages(log_time_order=False)]
    return channels, messages


def _source_pings(config: str, tmp_path) -> list[np.ndarray]:
    """The raw arrays the example's source yields for a config, step by step (read in a process of its own,
    which finds the installed plugin; saved as .npy, bit for bit)."""
    out = tmp_path / "pings.npz"
    code = ("import sys, numpy as np\n"
            "from slamcore.config import load_config\n"
            "from slamcore.session import open_source\n"
            "src = open_source(load_config(sys.argv[1]))\n"
            "np.savez(sys.argv[2], *[s.raw['beacons'] for s in src.steps()])\n")
    r = subprocess.run([sys.executable, "-c", code, config, str(out)], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    with np.load(out) as z:
        return [z[f"arr_{i}"] for i in range(len(z.files))]


def test_the_example_registers_its_modality_beside_the_camera_and_laser(example_sensor):
    code = ("from slamcore.plugins import get_registry\n"
            "r = get_registry()\n"
            "print(sorted(r.modalities), [p.name for p in r.plugins if p.modalities])")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["['beacons',", "'camera',", "'laser']", "['camera',", "'laser',", "'example_sensor']"]


def test_its_channel_holds_the_source_raw_arrays_exactly(beacon_run, tmp_path):
    channels, messages = _log(beacon_run / "a" / "run.mcap")
    pings = [(t, data) for topic, t, data in messages if topic == PINGS]
    truth = _source_pings(str(beacon_run / "a" / "config.yaml"), tmp_path)
    assert len(pings) == len(truth) == 150
    assert sum(len(a) for a in truth) > 500  # the world's beacons are heard
    importlib.invalidate_caches()  # the package was installed after this process started
    from slamcore_example_sensor import BeaconPings

    modality = BeaconPings()
    for (_, data), expected in zip(sorted(pings), truth, strict=True):
        assert np.array_equal(modality.decode(data), expected)  # the modality's own decode
        assert np.array_equal(np.array(json.loads(data)["pings"]).reshape(-1, 4), expected)  # plain JSON, too


def test_foxglove_reads_its_channel_as_json_with_its_schema(beacon_run):
    """Foxglove shows a JSON channel whose schema is a `jsonschema`: every message's fields have its types."""
    channels, messages = _log(beacon_run / "a" / "run.mcap")
    name, schema_encoding, schema_data, encoding = channels[PINGS]
    assert (name, schema_encoding, encoding) == ("slamcore_example.BeaconPings", "jsonschema", "json")
    props = json.loads(schema_data)["properties"]
    assert props["t"]["type"] == "number" and props["pings"]["items"]["items"]["type"] == "number"
    for topic, log_time, data in messages:
        if topic == PINGS:
            obj = json.loads(data)
            assert set(obj) == set(props) and obj["t"] * 1e9 == pytest.approx(log_time, abs=1)
            assert all(isinstance(v, float) for row in obj["pings"] for v in row)


def test_replay_gives_its_run_byte_for_byte(beacon_run):
    a, b = beacon_run / "a", beacon_run / "b"
    assert (a / "trajectory.tum").read_bytes() == (b / "trajectory.tum").read_bytes()
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    differ = {k for k in sa.keys() | sb.keys() if sa.get(k) != sb.get(k)}
    assert differ <= CLOCK, differ
    (ca, ma), (cb, mb) = _log(a / "run.mcap"), _log(b / "run.mcap")
    assert ca == cb
    timing = "/slamcore/timing"  # the blocks' wall-clock times
    assert [m for m in ma if m[0] != timing] == [m for m in mb if m[0] != timing]
    assert [m[:2] for m in ma if m[0] == timing] == [m[:2] for m in mb if m[0] == timing]


def test_its_import_holds_its_pings_and_replays_as_its_run(cli, beacon_run, tmp_path):
    """`slamcore import` writes the modality's channel too (the importer loops over the modalities as the recorder
    does); the import's replay, running the sensor on the pings read back, is the run."""
    (tmp_path / "data").mkdir()
    r = cli("import", "beacon_sim", str(tmp_path / "data"), "-o", str(tmp_path / "b.mcap"), "--config",
            "configs/sim.yaml", "--set", "source.steps=150", "--set", "sensor.kind=beacons")
    assert r.returncode == 0, r.stderr
    _, imported = _log(tmp_path / "b.mcap")
    _, run = _log(beacon_run / "a" / "run.mcap")
    assert [m for m in imported if m[0] == PINGS] == [m for m in run if m[0] == PINGS]
    r = cli("replay", str(tmp_path / "b.mcap"), "-o", str(tmp_path / "b"), "--set", "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "b" / "trajectory.tum").read_bytes() == (beacon_run / "a" / "trajectory.tum").read_bytes()


def test_with_every_ping_kept_it_is_the_simulated_run(cli, beacon_run, tmp_path):
    """The sensor turns pings into the simulator's own observations: keeping them all gives the built-in run."""
    r = cli("run", "configs/sim.yaml", "-o", str(tmp_path / "all"), *BEACONS, *SHORT,
            "--set", "sensor.min_snr_db=-1000")
    assert r.returncode == 0, r.stderr
    r = cli("run", "configs/sim.yaml", "-o", str(tmp_path / "sim"), *SHORT)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "all" / "trajectory.tum").read_bytes() == (tmp_path / "sim" / "trajectory.tum").read_bytes()
    kept = (beacon_run / "a" / "trajectory.tum").read_bytes()  # the default leaves the weak pings out
    assert kept != (tmp_path / "sim" / "trajectory.tum").read_bytes()


RECORDER = sorted((ROOT / "slamcore" / "record").glob("*.py"))
SENSOR_WORDS = ("camera", "laser", "image", "scan")


def test_the_recorder_imports_no_sensor_and_no_camera_model():
    bundled = ("slamcore_camera", "slamcore_laser", "slamcore_opencl", "slamcore_opengl", "slamcore_cpu_mp")
    for path in RECORDER:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                names = [node.module or ""] + [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            for name in names:
                assert not name.startswith(bundled), f"{path.name} imports {name}"
                assert not name.startswith("slamcore.models.camera"), f"{path.name} imports {name}"
                assert name not in ("slamcore.sources.CAMERA", "slamcore.sources.LASER", "slamcore.sources.Scan"), \
                    f"{path.name} imports {name}"


def test_the_recorder_names_no_camera_or_laser_and_declares_none_of_their_topics():
    """No identifier of slamcore/record says camera, laser, image or scan, and no string there is a camera or
    laser topic (docstrings may say whose modalities there are)."""
    for path in RECORDER:
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Name):
                names = [node.id]
            elif isinstance(node, ast.Attribute):
                names = [node.attr]
            elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
                names = [node.name]
            elif isinstance(node, ast.arg):
                names = [node.arg]
            elif isinstance(node, ast.Constant) and isinstance(node.value, str):
                assert "/camera" not in node.value and "/laser" not in node.value, f"{path.name}: {node.value!r}"
            for name in names:
                assert not any(w in name.lower() for w in SENSOR_WORDS), f"{path.name} names {name}"


def test_a_channel_declared_with_another_schema_is_one_line_and_leaves_no_file(tmp_path):
    """A sensor (or modality) that takes one of the recorder's topics with a schema of its own would write its
    messages into a channel that says otherwise: refused before the file is made."""
    from slamcore.config import parse_config
    from slamcore.errors import ConfigError
    from slamcore.record.writer import RunRecorder
    from slamcore.sensor import Sensor
    from slamcore.sinks.mcap import McapSink

    class Clash(Sensor):
        kind = "clash"
        channels = {"/slam/pose": "example.Pose"}

    cfg = parse_config({})
    with pytest.raises(ConfigError, match="^sensor 'clash' declares the log channel /slam/pose as example.Pose, but "
                                          "it is PoseInFrame; give it a topic of its own$"):
        RunRecorder(tmp_path / "run.mcap", "", McapSink.options_in(cfg), {}, "0", sensor=Clash(cfg.sensor, cfg))
    assert not (tmp_path / "run.mcap").exists()
