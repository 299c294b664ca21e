"""Issue 20's faults, as regression tests: two runs into one folder, a finite outlier that makes the filter
non-finite, SIGTERM, and plugins that exit at import or fail in availability()."""

import fcntl
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fuzz import wait_for_steps
from test_datasets import UTIAS, need

from slamcore.outdir import write_mark


def one_line(r) -> str:
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


def test_a_second_run_into_a_locked_folder_is_refused(cli, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "config.yaml").write_text("seed: 7\n")
    (out / "summary.json").write_text('{"mine": true}\n')
    write_mark(out)  # an earlier run's folder: slamcore marked it (slamcore.outdir)
    (tmp_path / "out.partial").mkdir()
    with open(tmp_path / "out.partial" / ".slamcore.lock", "a+") as held:  # what a running slamcore holds
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        held.write("12345")
        held.flush()
        r = cli("run", "configs/sim.yaml", "-o", str(out), "--set", "steps=5")
    assert r.returncode == 2 and "another slamcore run (pid 12345) is writing into this folder" in one_line(r)
    assert json.loads((out / "summary.json").read_text()) == {"mine": True}  # untouched
    r = cli("run", "configs/sim.yaml", "-o", str(out), "--set", "steps=5", "--set", "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr  # the lock went with its holder
    assert json.loads((out / "summary.json").read_text())["steps"] == 5  # the earlier run replaced as a whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_folder_holds_one_run_or_none(cli, tmp_path):
    """A run writes into OUT.partial and renames it into place at its end, replacing an earlier run whole; a
    killed run's folder is kept (its log recoverable) and blocks the next run; a folder of other files is never
    replaced."""
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("a user's file\n")
    r = cli("run", "configs/sim.yaml", "-o", str(mine), "--set", "steps=3")
    assert r.returncode == 2 and "holds files that are not a slamcore run's (such as 'notes.txt')" in one_line(r)
    assert [p.name for p in mine.iterdir()] == ["notes.txt"] and not (tmp_path / "mine.partial").exists()

    out = tmp_path / "run"
    first = cli("run", "configs/sim.yaml", "-o", str(out), "--set", "steps=20", "--set", "output.sinks.plot=true")
    assert first.returncode == 0 and (out / "trajectory.png").exists()
    r = cli("run", "configs/sim.yaml", "-o", str(out), "--set", "steps=10", "--set", "output.sinks.plot=false",
            "--set", "seed=5")
    assert r.returncode == 0, r.stderr
    assert not (out / "trajectory.png").exists()  # nothing of the first run is left to mix with the second
    assert json.loads((out / "summary.json").read_text())["seed"] == 5

    p = subprocess.Popen([sys.executable, "-m", "slamcore.cli", "run", "configs/sim.yaml", "-o", str(out), "--set",
                          "output.sinks.mcap.chunk_kib=16", "--set", "output.sinks.plot=false"], stderr=subprocess.PIPE)
    partial = tmp_path / "run.partial"
    deadline = time.time() + 60
    while time.time() < deadline and (not (partial / "run.mcap").exists()
                                      or (partial / "run.mcap").stat().st_size < 100_000):
        time.sleep(0.05)
    p.kill()
    p.wait()
    assert json.loads((out / "summary.json").read_text())["seed"] == 5  # the finished run is untouched
    r = cli("run", "configs/sim.yaml", "-o", str(out), "--set", "steps=3")
    line = one_line(r)
    assert r.returncode == 2 and "an unfinished run" in line and f"slamcore recover {partial / 'run.mcap'}" in line
    fixed = tmp_path / "fixed.mcap"
    assert cli("recover", str(partial / "run.mcap"), "-o", str(fixed)).returncode == 0
    v = json.loads(cli("info", "--verify", "--json", str(fixed)).stdout)["verify"]
    assert v["messages"] > 100 and v["digest"]


def test_a_finite_outlier_that_overflows_the_filter_stops_the_run_naming_the_step(cli, tmp_path):
    """One UTIAS range of 1e308 (finite, so the input check passes) used to turn 53 of 62 poses into NaN with exit
    0; now the run stops at that step with exit 1 and keeps the steps before it."""
    data = tmp_path / "MRCLAM_Dataset6"
    data.mkdir()
    for f in need(UTIAS).iterdir():
        (data / f.name).symlink_to(f)
    meas = (need(UTIAS) / "Robot1_Measurement.dat").read_text().splitlines()
    rows = [i for i, ln in enumerate(meas) if ln.strip() and not ln.startswith("#")]
    parts = meas[rows[30]].split()
    parts[2] = "1e308"
    meas[rows[30]] = "\t".join(parts)
    (data / "Robot1_Measurement.dat").unlink()
    (data / "Robot1_Measurement.dat").write_text("\n".join(meas) + "\n")
    out = tmp_path / "run"
    r = cli("run", "configs/utias.yaml", "-o", str(out), "--set", f"source.path={data}", "--set",
            "source.duration_s=120", "--set", "output.sinks.plot=false", env={"SLAMCORE_DATA": None})
    line = one_line(r)  # (--set source.path: the file's ${SLAMCORE_DATA} is not needed)
    assert r.returncode == 1 and "the estimate is not finite" in line and "1e+308" in line
    assert "non-finite: " in line and "lm_mean (written by FB3/FB4)" in line  # the field, and the blocks that write it
    assert "log_weight (written by FB2/FB3)" in line  # stopped going into FB5, which would reset the NaN weights
    s = json.loads((out / "summary.json").read_text())
    assert s["error"] and s["steps"] > 0 and s["ate_rmse_m"] is not None and s["ate_rmse_m"] < 10  # no NaN


@pytest.mark.parametrize(("signals", "backend"), [([signal.SIGTERM], "numpy"),
                                                  ([signal.SIGINT, signal.SIGINT], "numpy"),
                                                  ([signal.SIGINT], "cpu_mp"), ([signal.SIGTERM], "cpu_mp")],
                         ids=["sigterm", "ctrl-c-twice", "ctrl-c-cpu_mp", "sigterm-cpu_mp"])
def test_signals_end_a_run_with_its_outputs_whole(tmp_path, signals, backend):
    """SIGTERM as Ctrl-C; a second Ctrl-C 50 ms later (during the shutdown) loses nothing; Ctrl-C reaches the
    whole process group, as from a terminal, and cpu_mp's workers leave it to the parent (no worker traceback)."""
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "slamcore.cli", "run", "configs/sim.yaml", "-o", str(out),
                          "--set", "source.steps=100000", "--set", "output.sinks.plot=false", "--set",
                          f"backends.default={backend}"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    wait_for_steps(out)
    for i, sig in enumerate(signals):
        if i:
            time.sleep(0.05)
        os.killpg(p.pid, sig)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130 and "Traceback" not in err, err
    s = json.loads((out / "summary.json").read_text())
    assert s["interrupted"] and s["steps"] >= 20
    from slamcore.record.reader import read_log

    assert sum(1 for _ in read_log(out / "run.mcap").steps()) == s["steps"]  # the log is whole, every step in it


@pytest.fixture
def bad_plugins(tmp_path):
    """Installed-looking plugins: one calls sys.exit(3) at import, one backend's availability() raises, one takes
    0.8 s to import."""
    pkg = tmp_path / "site"
    pkg.mkdir()
    (pkg / "slamcore_exits.py").write_text("import sys\nsys.exit(3)\n")
    (pkg / "slamcore_slow.py").write_text("import time\ntime.sleep(0.8)\n")
    (pkg / "slamcore_raises.py").write_text(
        "from slamcore import Backend, hookimpl\n"
        "class Raises(Backend):\n    name = 'raises'\n    blocks = frozenset({'FB5'})\n"
        "    description = 'a backend whose availability() raises'\n"
        "    @classmethod\n    def availability(cls):\n        raise RuntimeError('no driver')\n"
        "@hookimpl\ndef register_backends(register):\n    register(Raises)\n")
    dist = pkg / "slamcore_bad-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: slamcore-bad\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[slamcore]\nexits = slamcore_exits\nraises = slamcore_raises\n"
                                           "slow = slamcore_slow\n")
    return {"PYTHONPATH": f"{pkg}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}


def test_a_plugin_that_hangs_at_import_stalls_nothing(cli, tmp_path):
    pkg = tmp_path / "site"
    pkg.mkdir()
    (pkg / "slamcore_hangs.py").write_text("import time\ntime.sleep(3600)\n")
    dist = pkg / "slamcore_hangs-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: slamcore-hangs\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[slamcore]\nhangs = slamcore_hangs\n")
    env = {"PYTHONPATH": f"{pkg}{os.pathsep}{os.environ.get('PYTHONPATH', '')}", "SLAMCORE_PLUGIN_TIMEOUT": "1"}
    t0 = time.time()
    r = cli("plugins", "--json", env=env)
    listed = {p["plugin"]: p for p in json.loads(r.stdout)}
    assert r.returncode == 0 and not listed["hangs"]["loaded"]
    assert "its import did not finish in 1 s" in listed["hangs"]["reason"]
    r = cli("run", "configs/sim.yaml", "--set", "steps=3", env=env)
    assert r.returncode == 0 and time.time() - t0 < 60, r.stderr  # the process does not wait for the thread


def test_a_plugin_that_exits_or_raises_ends_only_itself(cli, tmp_path, bad_plugins):
    r = cli("plugins", "--json", env=bad_plugins)
    assert r.returncode == 0, r.stderr
    listed = {p["plugin"]: p for p in json.loads(r.stdout)}
    assert not listed["exits"]["loaded"] and listed["exits"]["reason"] == "SystemExit: 3"
    assert listed["slow"]["loaded"] and 0.8 <= listed["slow"]["import_s"] < 5
    r = cli("plugins", env=bad_plugins)
    assert "slow (slamcore_slow, slamcore-bad): loaded; slow: its import takes 0.8" in r.stdout
    raises = listed["raises"]["backends"][0]
    assert not raises["available"] and raises["reason"] == "its availability() raised RuntimeError: no driver"
    r = cli("run", "configs/sim.yaml", "--set", "steps=5", "-o", str(tmp_path / "a"), env=bad_plugins)
    assert r.returncode == 0, r.stderr  # every other command still works
    r = cli("run", "configs/sim.yaml", "--set", "backends.FB5=raises", env=bad_plugins)
    assert r.returncode == 2 and "cannot run here: its availability() raised RuntimeError: no driver" in one_line(r)


@pytest.mark.parametrize(("sets", "word"), [
    (["filter.particles=true"], "particles: True is a yes/no value, not a number"),
    (["measurement.offset=[.nan,0,0]"], "measurement.offset.0: Input should be a finite number"),
    (["motion.noise_abs=[.inf,0.0005]"], "motion.noise_abs.0: Input should be a finite number"),
    (["motion.track_width=.nan"], "motion.track_width: Input should be a finite number"),
    (["seed=18446744073709551616"], "seed: Input should be less than 18446744073709551616"),
    (["source.dt=.inf"], "source.dt"),
    (["source.speed=.inf"], "source.speed: Input should be a finite number"),
    (["source.dt=1e308"], "source.dt: Input should be less than or equal to 60"),
    (["source.loop=[-30,-20]"], "source.loop.0: Input should be greater than 0"),
    (["source.corner_radius=15"], "corner_radius 15.0 does not fit the loop"),
    (["source.readings_per_step=100000000"], "source.readings_per_step: Input should be less than or equal to 1000"),
    (["sensor.x=1"], "'x' is an option of a sensor adapter, but sensor.kind is none"),
    (["filter.particles=10000000"], "filter.particles=10000000 with filter.map_capacity=128 needs about 234 GB"),
    (["filter.map_capacity=1000000000"], "needs about 18 TB"),
])
def test_config_values_that_used_to_validate_but_were_wrong(cli, sets, word):
    args = [a for s in sets for a in ("--set", s)]
    r = cli("run", "configs/sim.yaml", *args)
    assert r.returncode == 2 and word in one_line(r)


def test_an_empty_out_and_a_start_beyond_the_log_are_refused(cli, tmp_path):
    r = cli("run", "configs/sim.yaml", "--out", "", cwd=tmp_path)
    assert r.returncode == 2 and "--out: an empty name" in one_line(r) and not list(tmp_path.iterdir())
    r = cli("run", "configs/utias.yaml", "--set", f"source.path={need(UTIAS)}", "--set", "source.start_s=1e6")
    assert r.returncode == 2 and "source.start_s: 1e+06 s is at or beyond the end of robot 1's log" in one_line(r)


@pytest.mark.parametrize(("args", "word"), [
    (["conformance", "numpy", "--rtol", "nan"], "argument --rtol: expected a positive, finite number, got 'nan'"),
    (["conformance", "numpy", "--rtol", "-1"], "argument --rtol: expected a positive, finite number"),
    (["conformance", "numpy", "--particles", "0"], "argument --particles: expected a positive integer, got '0'"),
    (["eval", "a.tum", "b.tum", "--delta", "0"], "argument --delta: expected a positive integer"),
    (["eval", "a.tum", "b.tum", "--delta", "-5"], "argument --delta: expected a positive integer"),
    (["bench", "--from-json", "missing.json"],
     "missing.json: cannot read (No such file or directory); check the path of --from-json"),
    (["run"], "give a YAML config"),
])
def test_command_line_values_are_refused_in_one_line(cli, tmp_path, args, word):
    r = cli(*args, cwd=tmp_path)
    assert r.returncode == 2 and word in one_line(r)


def test_cpu_mp_starts_no_more_workers_than_cores_unless_forced(cli, tmp_path):
    from slamcore_cpu_mp.backend import usable_cores

    asked = usable_cores() + 6
    r = cli("run", "configs/sim.yaml", "--set", "steps=3", "--set", "backends.default=cpu_mp",
            "--set", f"backends.options.cpu_mp.workers={asked}")
    warnings = [ln for ln in r.stderr.splitlines() if ln.startswith("slamcore: warning:")]
    assert r.returncode == 0 and len(warnings) == 1, r.stderr
    assert f"workers: {asked} asked, {usable_cores()} usable cores here: running {usable_cores()}" in warnings[0]


def _bomb(levels: int = 6) -> str:
    """A billion-laughs block: each level's list holds the one before nine times (9^6 = 531 441 strings)."""
    lines = ['l0: &l0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    lines += [f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 9)}]" for i in range(1, levels)]
    return "\n".join(lines) + f"\nsensor: {{kind: none, x: *l{levels - 1}}}\n"


@pytest.mark.parametrize(("text", "word"), [
    ("seed: 1\nsteps: 5\nseed: 2\n", "key 'seed' is given twice at line 3, column 1 (first at line 1, column 1)"),
    ("filter: {particles: 10, particles: 20}\n", "key 'particles' is given twice"),
    (_bomb(), "its aliases expand to more than 100000 values"),
    ("sensor: " + "[" * 3000 + "]" * 3000 + "\n", "nested more than 64 levels deep"),
    ("seed: " + "9" * 5000 + "\n", "a number cannot be read (Exceeds the limit (4300 digits)"),
    ("seed: 1\n".encode("utf-16"), "not UTF-8 text (byte 0xff at offset 0); save the file as UTF-8"),
    (bytes(range(256)) * 8, "not UTF-8 text"),
    (b"seed: 1\n" + b"#" * (1 << 20), "more than a config may hold"),
    ("seed: !!python/object:os.system {}\n", "could not determine a constructor for the tag"),
    ("- 1\n- 2\n", "the top level must be a mapping of keys, got list"),
    ("seed: [1\n", "malformed YAML at line 2, column 1"),
], ids=["duplicate", "duplicate-nested", "bomb", "deep", "bigint", "utf16", "binary", "huge", "python-tag", "list",
        "malformed"])
def test_a_config_file_is_read_strictly(cli, tmp_path, text, word):
    """The loader of configs and recorded configs (slamcore.yaml_strict): one line, exit 2, nothing written."""
    cfg = tmp_path / "c.yaml"
    cfg.write_bytes(text if isinstance(text, bytes) else text.encode())
    out = tmp_path / "out"
    r = cli("run", str(cfg), "-o", str(out))
    assert r.returncode == 2 and word in one_line(r)
    assert not out.exists()


def test_anchors_and_merge_keys_still_load(tmp_path):
    from slamcore.config import load_config

    cfg = tmp_path / "c.yaml"
    cfg.write_text("filter: {particles: &n 7, map_capacity: *n}\n"
                   "motion: {<<: {model: diff_drive, track_width: 0.4}, noise_abs: [0.02, 0.001]}\n")
    c = load_config(cfg)
    assert c.filter.particles == c.filter.map_capacity == 7 and c.motion.track_width == 0.4


@pytest.fixture(scope="module")
def logged_run(tmp_path_factory):
    """A 1000-step simulator run logged in 64 KiB chunks (so that half the file holds complete chunks)."""
    out = tmp_path_factory.mktemp("logged") / "run"
    r = subprocess.run([sys.executable, "-m", "slamcore.cli", "run", "configs/sim.yaml", "-o", str(out), "--set",
                        "output.sinks.plot=false", "--set",
                        "output.sinks.mcap.chunk_kib=64"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return out


def test_a_changed_byte_in_what_replay_trusts_is_refused(cli, logged_run, tmp_path):
    data = (logged_run / "run.mcap").read_bytes()
    for old, new in ((b"seed: 1\n", b"seed: 3\n"), (b"particles: 100\n", b"particles: 108\n")):
        assert data.count(old) >= 1
        bad = tmp_path / "bad.mcap"
        bad.write_bytes(data.replace(old, new, 1))  # the first copy: the recorded config's metadata record
        for args in (["replay", str(bad)], ["info", str(bad)]):
            r = cli(*args)
            assert r.returncode == 2 and "its digest does not match" in one_line(r), args
    r = cli("info", "--verify", "--no-config", str(logged_run / "run.mcap"))
    assert r.returncode == 0 and "the chunk and data-section CRCs match; the digest of the recorded config " \
        "matches" in r.stdout
    from slamcore.record.reader import read_log

    x, y, th = read_log(logged_run / "run.mcap").initial_pose
    moved = json.dumps([x - 1.0, y, th])  # the initial pose one metre off, the digest left as it was
    _rewrite(logged_run / "run.mcap", bad, meta={"slamcore.source": {"initial_pose": moved}}, redigest=False)
    r = cli("replay", str(bad))
    assert r.returncode == 2 and "its digest does not match" in one_line(r)


def test_a_flipped_byte_in_a_chunk_fails_verify(cli, logged_run, tmp_path):
    data = bytearray((logged_run / "run.mcap").read_bytes())
    data[len(data) // 3] ^= 0xFF
    bad = tmp_path / "flip.mcap"
    bad.write_bytes(bytes(data))
    r = cli("info", "--verify", str(bad))
    assert r.returncode == 2 and "damaged after" in one_line(r) and "slamcore recover" in one_line(r)


def test_a_truncated_log_is_recovered_and_replays(cli, logged_run, tmp_path):
    data = (logged_run / "run.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    r = cli("replay", str(cut))
    assert r.returncode == 2 and f"slamcore recover {cut} -o FIXED.mcap" in one_line(r)
    fixed = tmp_path / "fixed.mcap"
    r = cli("recover", str(cut), "-o", str(fixed))
    assert r.returncode == 0 and "where the file is cut short" in r.stdout, r.stderr
    r = cli("info", "--verify", "--json", str(fixed))
    v = json.loads(r.stdout)["verify"]
    assert r.returncode == 0 and v["digest"] and v["messages"] > 1000
    out = tmp_path / "re"
    r = cli("replay", str(fixed), "-o", str(out), "--set", "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr
    steps = json.loads((out / "summary.json").read_text())["steps"]
    full = (logged_run / "trajectory.tum").read_text().splitlines()
    got = (out / "trajectory.tum").read_text().splitlines()
    assert 100 < steps < 1000 and got == full[: len(got)]  # the recovered steps replay to the same poses


def _rewrite(src, dst, edit=lambda topic, obj: [obj], meta=None, redigest=True):
    """Copy an MCAP record by record through `edit(topic, obj) -> list of objs` for the JSON inputs, and `meta`
    (name -> key -> new value) over the metadata, with the digest made again to match: what a buggy tool or a hand
    edit (which knows the digest) makes of a log."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    from slamcore.record.integrity import digest

    with open(src, "rb") as f, open(dst, "wb") as g:
        reader = make_reader(f)
        w = Writer(g)
        w.start()
        summary = reader.get_summary()
        schemas = {sid: w.register_schema(sc.name, sc.encoding, sc.data) for sid, sc in summary.schemas.items()}
        chans = {cid: w.register_channel(c.topic, c.message_encoding, schemas.get(c.schema_id, 0), dict(c.metadata))
                 for cid, c in summary.channels.items()}
        records = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        for name, changes in (meta or {}).items():
            records[name].update(changes)
        if meta and redigest:
            records["slamcore.digest"] = {"sha256": digest(records)}
        for name, record in records.items():
            w.add_metadata(name, record)
        for _, c, msg in reader.iter_messages(log_time_order=True):
            objs = [msg.data]
            if c.topic in ("/odometry", "/observations"):
                objs = [json.dumps(o).encode() for o in edit(c.topic, json.loads(msg.data))]
            for data in objs:
                w.add_message(chans[c.id], msg.log_time, data, msg.publish_time)
        w.finish()


def _twice(topic, obj):
    return [obj, obj] if topic == "/odometry" and obj["step"] == 5 else [obj]


def _one_id_short(topic, obj):
    if topic == "/observations" and obj["step"] == 5:
        assert len(obj["ids"]) >= 2
        obj["ids"] = obj["ids"][:1]
    return [obj]


def _says_image(topic, obj):
    if topic == "/observations":
        obj["image"] = True
    return [obj]


@pytest.mark.parametrize(("edit", "code", "word"), [
    (_twice, 2, "step 5 is recorded twice on /odometry"),
    (_one_id_short, 1, "step 5 (t=0.600): 9 observations but 1 landmark ids"),
    (_says_image, 2, "1000 steps (the first: step 0) say they have a camera image that the log does not hold"),
], ids=["step-twice", "ids-short", "images-missing"])
def test_a_log_with_wrong_inputs_is_refused(cli, logged_run, tmp_path, edit, code, word):
    bad = tmp_path / "bad.mcap"
    _rewrite(logged_run / "run.mcap", bad, edit)
    out = tmp_path / "re"
    r = cli("replay", str(bad), "-o", str(out), "--set", "output.sinks.plot=false")
    assert r.returncode == code and word in one_line(r)
    # the steps before it are written; a log refused before its first step (its first steps are read to learn
    # whether they carry ids) leaves no folder at all, never a half-written one
    assert (out / "summary.json").exists() or not (out.exists() or out.with_name("re.partial").exists())


def _carmen(lines: int, nan_at: int | None = None) -> str:
    rows = []
    for i in range(lines):
        t = "nan" if i == nan_at else f"{0.1 * i:.1f}"
        rows.append(f"FLASER 3 1.0 1.0 1.0 {0.1 * i} 0 0 {0.1 * i} 0 0 {t} host {t}")
    return "\n".join(rows) + "\n"


@pytest.mark.parametrize(("name", "body", "word"), [
    ("nan.clf", _carmen(50, nan_at=7).encode(), "line 8: NaN or infinite time or odometry pose"),
    ("cut.clf.gz", None, "the compressed file is cut short or damaged"),
    ("cut.clf.bz2", None, "the compressed file is cut short or damaged"),
], ids=["nan-time", "gz-cut", "bz2-cut"])
def test_a_damaged_carmen_log_is_one_line(cli, tmp_path, name, body, word):
    import bz2
    import gzip

    if body is None:
        whole = (gzip.compress if name.endswith(".gz") else bz2.compress)(_carmen(5000).encode())
        body = whole[: len(whole) // 2]
    path = tmp_path / name
    path.write_bytes(body)
    r = cli("run", "/dev/null", "--set", "source.kind=carmen", "--set", f"source.path={path}")
    assert r.returncode == 2 and word in one_line(r)


@pytest.mark.parametrize(("body", "word"), [
    (b"1 0 0 0 0 0 0 1\n0.5 0 0 0 0 0 0 1\n", "line 2: time 0.5 is before the previous line's 1.0"),
    (bytes(range(256)), "not a text file (byte 0x80 at offset 128)"),
], ids=["out-of-order", "random-bytes"])
def test_eval_refuses_a_tum_file_it_cannot_trust(cli, tmp_path, body, word):
    good = tmp_path / "good.tum"
    good.write_text("0 0 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n")
    bad = tmp_path / "bad.tum"
    bad.write_bytes(body)
    r = cli("eval", str(bad), str(good))
    assert r.returncode == 1 and word in one_line(r)


def test_a_laser_sensor_on_a_source_without_scans_says_so(cli):
    r = cli("run", "configs/sim.yaml", "--set", "sensor.kind=laser", "--set", "steps=30",
            "--set", "filter.association.method=ml")  # a laser's features carry no ids
    warnings = [ln for ln in r.stderr.splitlines() if "warning" in ln]
    assert r.returncode == 0 and len(warnings) == 1
    assert "the first 20 steps of source.kind: sim carry none, so the filter observes nothing" in warnings[0]


def test_a_stalled_cpu_mp_worker_fails_the_run_in_one_line(tmp_path):
    """A worker stopped with SIGSTOP used to hang the run forever; now the wait has a limit (stall_s, and 50 times
    the block's slowest so far), and the run ends with one line, its outputs written, no process left behind."""
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "slamcore.cli", "run", "configs/sim.yaml", "-o", str(out),
                          "--set", "source.steps=100000", "--set", "output.sinks.plot=false", "--set",
                          "backends.default=cpu_mp", "--set", "backends.options.cpu_mp.workers=2", "--set",
                          "backends.options.cpu_mp.force_workers=true", "--set", "backends.options.cpu_mp.stall_s=3"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_for_steps(out)
    children = subprocess.run(["pgrep", "-P", str(p.pid)], capture_output=True, text=True).stdout.split()
    workers = [c for c in children if b"spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes()]
    assert len(workers) == 1, children  # not multiprocessing's resource tracker
    os.kill(int(workers[0]), signal.SIGSTOP)
    t0 = time.time()
    _, err = p.communicate(timeout=120)
    took = time.time() - t0
    line = one_line(subprocess.CompletedProcess([], p.returncode, "", err))
    assert p.returncode == 1 and "has not answered" in line and "it has stalled" in line, err
    assert took < 30
    assert json.loads((out / "summary.json").read_text())["steps"] >= 20
    status = Path(f"/proc/{workers[0]}/status")
    assert not status.exists() or "zombie" in status.read_text()  # the stalled worker was killed


@pytest.mark.parametrize(("meta", "word"), [
    ({"slamcore.run": {"config": "seed: [1\n"}}, "recorded config: malformed YAML"),
    ({"slamcore.run": {"config": "- 1\n- 2\n"}}, "recorded config: the top level must be a mapping of keys, got list"),
    ({"slamcore.run": {"config": "seed: !!python/object/apply:os.system [ls]\n"}},
     "could not determine a constructor for the tag"),
    ({"slamcore.run": {"config": _bomb()}},
     "its aliases expand to more than 100000 values"),
    ({"slamcore.source": {"initial_pose": "[1.0, 2.0"}}, "bad recorded source metadata"),
    ({"slamcore.source": {"initial_pose": "[1.0, 2.0]"}}, "the initial pose must be 3 finite numbers, got [1.0, 2.0]"),
], ids=["malformed-yaml", "list", "python-tag", "bomb", "bad-json", "two-number-pose"])
def test_a_recorded_config_is_read_as_strictly_as_a_file(cli, logged_run, tmp_path, meta, word):
    bad = tmp_path / "bad.mcap"
    _rewrite(logged_run / "run.mcap", bad, meta=meta)
    r = cli("replay", str(bad), "-o", str(tmp_path / "re"))
    assert r.returncode == 2 and word in one_line(r)


def test_a_full_disk_ends_the_run_in_one_line_keeping_what_was_written(tmp_path):
    """A disk that fills (a 2 MB file-size limit, as a full disk answers a write with EFBIG like ENOSPC): exit 1,
    one line saying so, the folder in place with its summary, and the log readable to its last chunk."""
    import resource

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write fails with EFBIG instead of killing
        resource.setrlimit(resource.RLIMIT_FSIZE, (2_000_000, 2_000_000))

    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "slamcore.cli", "run", "configs/sim.yaml", "-o", str(out), "--set",
                        "source.steps=5000", "--set", "output.sinks.plot=false", "--set",
                        "output.sinks.mcap.chunk_kib=64"],
                       preexec_fn=limit, capture_output=True, text=True)
    line = one_line(r)
    assert r.returncode == 1 and "the mcap sink's output: File too large: the disk is full" in line
    s = json.loads((out / "summary.json").read_text())
    assert 50 < s["steps"] < 5000 and s["error"]
    assert len((out / "trajectory.tum").read_text().splitlines()) >= s["steps"]
    fixed = tmp_path / "fixed.mcap"
    r = subprocess.run([sys.executable, "-m", "slamcore.cli", "recover", str(out / "run.mcap"), "-o", str(fixed)],
                       capture_output=True, text=True)
    assert r.returncode == 0 and " 0 messages" not in r.stdout, r.stdout + r.stderr

