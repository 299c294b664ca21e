"""Issue 27, rules 5 and 6: signals and terminals, and every command meeting damaged input with one line.

Rule 6 is table-driven: each command (export, info, plot, recover, replay, eval, bench --from-json) x each kind of
damage (a flipped chunk byte, a bad chunk CRC, a FIFO, a broken summary, a TUM file with a zero quaternion, inf or
NaN, damaged bench records) gives its documented exit code and one line holding a phrase of its own, no traceback,
no hang (a FIFO that a regressed reader blocks on is unblocked by a watchdog and the case fails) and no output
written. Rule 5 runs the command as a user's terminal would: a pty closed under a run, SIGHUP, Ctrl-Z for longer
than cpu_mp's stall limit, and Ctrl-C during the imports and to a sweep.
"""

from __future__ import annotations

import contextlib
import json
import os
import pty
import re
import select
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from fuzz import invoke, wait_for_steps

ROOT = Path(__file__).resolve().parents[1]
SIM = str(ROOT / "configs" / "sim.yaml")
TUM_LINE = "{t:.6f} {x:.9f} 0.0 0.0 0.0 0.0 {qz:.9f} {qw:.9f}"


# --- fixtures: one healthy run, then copies of it damaged one way each -------------------------------------------
@pytest.fixture(scope="module")
def healthy(tmp_path_factory) -> Path:
    """A 6-step run's folder (run.mcap, summary.json, trajectory.tum, groundtruth.tum, ...)."""
    out = tmp_path_factory.mktemp("healthy") / "run"
    code, err = invoke(["run", SIM, "-o", str(out), "--set", "steps=6", "--set", "output.sinks.plot=false"])
    assert code == 0, err
    return out


def _chunk_start(path: Path) -> int:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return make_reader(f).get_summary().chunk_indexes[0].chunk_start_offset


def _flip(path: Path, offset_in_chunk: int) -> None:
    data = bytearray(path.read_bytes())
    data[_chunk_start(path) + offset_in_chunk] ^= 0xFF
    path.write_bytes(bytes(data))


# a chunk record: opcode (1), length (8), start and end times (16), uncompressed size (8), CRC (4), compression
# ("lz4": 4 + 3), records' length (8), then the compressed records
CHUNK_CRC, CHUNK_DATA = 1 + 8 + 16 + 8, 1 + 8 + 16 + 8 + 4 + 7 + 8


def _rewrite(src: Path, dst: Path, summary: str | None = None, poses: list[tuple] | None = None) -> None:
    """A copy of a log with its recorded summary replaced, or a log of one /slam/pose channel holding `poses`
    (x, y, qz, qw): what a damaged, but CRC-valid, file holds."""
    from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
    from mcap.reader import make_reader
    from mcap.writer import Writer

    with open(dst, "wb") as out:
        w = Writer(out)
        w.start()
        if poses is not None:
            sid = w.register_schema("foxglove.PoseInFrame", "protobuf", b"")
            cid = w.register_channel("/slam/pose", "protobuf", sid)
            for k, (x, y, qz, qw) in enumerate(poses):
                m = PoseInFrame()
                m.timestamp.seconds = k
                m.pose.position.x, m.pose.position.y = x, y
                m.pose.orientation.z, m.pose.orientation.w = qz, qw
                w.add_message(cid, k * 10**9, m.SerializeToString(), k * 10**9)
        else:
            with open(src, "rb") as f:
                r = make_reader(f)
                s = r.get_summary()
                sids = {i: w.register_schema(x.name, x.encoding, x.data) for i, x in s.schemas.items()}
                cids = {i: w.register_channel(c.topic, c.message_encoding, sids.get(c.schema_id, 0))
                        for i, c in s.channels.items()}
                for _, c, m in r.iter_messages():
                    w.add_message(cids[c.id], m.log_time, m.data, m.publish_time)
                for md in r.iter_metadata():
                    meta = dict(md.metadata)
                    if md.name == "slamcore.summary":
                        meta["summary"] = summary
                    w.add_metadata(md.name, meta)
        w.finish()


def _tum(path: Path, bad: str | None = None, n: int = 6) -> Path:
    """A TUM file of n poses along x (t = 0.1 k, matching the sim's steps), its 4th line damaged by `bad`."""
    lines = [TUM_LINE.format(t=0.1 * (k + 1), x=float(k), qz=0.0, qw=1.0) for k in range(n)]
    if bad == "zero-quaternion":
        lines[3] = TUM_LINE.format(t=0.4, x=3.0, qz=0.0, qw=0.0)
    elif bad in ("inf", "nan"):
        lines[3] = lines[3].replace(" 3.000000000 ", f" {bad} ")
    path.write_text("\n".join(lines) + "\n")
    return path


@contextlib.contextmanager
def fifo_watchdog(fifo: Path, after_s: float = 15.0) -> Iterator[list[bool]]:
    """While the block runs: after `after_s`, a reader blocked on the FIFO is let go (a writer opens and closes
    it), and the flag says the command hung."""
    hung = [False]
    done = threading.Event()

    def release() -> None:
        if done.wait(after_s):
            return
        with contextlib.suppress(OSError):
            fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)  # succeeds only when a reader waits on it
            hung[0] = True
            os.close(fd)

    t = threading.Thread(target=release, daemon=True)
    t.start()
    try:
        yield hung
    finally:
        done.set()
        t.join()


def _one_line(code: int | None, err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("slamcore: warning:")]
    assert "Traceback" not in err, err
    assert len(lines) == 1, err
    return lines[0]


# --- rule 6: each command x each kind of damage ------------------------------------------------------------------
Damage = Callable[[Path, Path], list[str]]  # (healthy run folder, scratch folder) -> argv


def _run_copy(healthy: Path, tmp: Path, fn: Callable[[Path], None]) -> Path:
    d = tmp / "run"
    shutil.copytree(healthy, d)
    fn(d)
    return d


def _mcap(kind: str) -> Callable[[Path, Path], Path]:
    """The run folder copied, its run.mcap damaged by `kind`: flip (a byte of the compressed messages), crc (the
    chunk's CRC), fifo (a named pipe in its place), summary (the recorded summary cut short, CRCs valid)."""
    def make(healthy: Path, tmp: Path) -> Path:
        def damage(d: Path) -> None:
            log = d / "run.mcap"
            if kind == "flip":
                _flip(log, CHUNK_DATA + 200)
            elif kind == "crc":
                _flip(log, CHUNK_CRC)
            elif kind == "fifo":
                log.unlink()
                os.mkfifo(log)
            elif kind == "summary":
                _rewrite(healthy / "run.mcap", log, summary='{"steps": 6, "parti')
            elif kind == "index":  # a byte of the summary section (counts, time span, chunk index): the footer's CRC
                data = bytearray(log.read_bytes())
                start = int.from_bytes(data[-8 - 20:-8 - 12], "little")  # the footer's summary start
                data[start + 30] ^= 0x01
                log.write_bytes(bytes(data))
        return _run_copy(healthy, tmp, damage)
    return make


LOG_DAMAGE = {"flip": (_mcap("flip"), "damaged"), "crc": (_mcap("crc"), "crc validation failed"),
              "fifo": (_mcap("fifo"), "a FIFO (named pipe)"),
              "index": (_mcap("index"), "its summary section is damaged (the footer's CRC does not match)")}

# command -> (argv from the damaged run folder and the scratch folder, exit code, output that must not appear)
LOG_COMMANDS: dict[str, tuple[Callable[[Path, Path], list[str]], int]] = {
    "export": (lambda d, t: ["export", str(d / "run.mcap"), "-o", str(t / "out.tum")], 2),
    "info": (lambda d, t: ["info", str(d / "run.mcap")], 2),
    "info --verify": (lambda d, t: ["info", "--verify", str(d / "run.mcap")], 2),
    "info --json": (lambda d, t: ["info", "--json", str(d / "run.mcap")], 2),
    "plot": (lambda d, t: ["plot", str(d), "-o", str(t / "figures")], 2),
    "replay": (lambda d, t: ["replay", str(d / "run.mcap")], 2),
}


@pytest.mark.parametrize("damage", sorted(LOG_DAMAGE))
@pytest.mark.parametrize("command", sorted(LOG_COMMANDS))
def test_a_damaged_log_is_one_line_from_every_command(healthy, tmp_path, command, damage):
    make, phrase = LOG_DAMAGE[damage]
    folder = make(healthy, tmp_path)
    argv_of, expected = LOG_COMMANDS[command]
    if damage in ("flip", "crc") and command == "replay":
        phrase = "corrupted MCAP while reading messages"  # replay reads the messages as it steps
    with fifo_watchdog(folder / "run.mcap") as hung:
        code, err = invoke(argv_of(folder, tmp_path))
    assert not hung[0], f"{command} hung on a FIFO"
    line = _one_line(code, err)
    assert code == expected, err
    assert phrase.lower() in line.lower(), line
    assert not (tmp_path / "out.tum").exists() and not (tmp_path / "figures").exists()  # nothing drawn or written


@pytest.mark.parametrize(("damage", "code", "phrase"), [
    ("flip", 0, "copied up to the damage"), ("crc", 0, "crc validation failed"),
    ("fifo", 2, "a FIFO (named pipe)")])
def test_recover_keeps_what_is_readable_or_refuses_in_one_line(healthy, tmp_path, damage, code, phrase):
    """recover's purpose is a damaged log: it copies up to the damage and says where it stopped (exit 0); what is
    not a file at all is refused (exit 2). Either way one line, and what it wrote is a whole MCAP."""
    folder = _mcap(damage)(healthy, tmp_path)
    fixed = tmp_path / "fixed.mcap"
    with fifo_watchdog(folder / "run.mcap") as hung:
        got, err = invoke(["recover", str(folder / "run.mcap"), "-o", str(fixed)])
    assert not hung[0]
    assert got == code and "Traceback" not in err, err
    if code == 0:
        assert fixed.exists() and not err.strip()
        info_code, info_err = invoke(["info", str(fixed)])  # whole: every chunk's CRC matches
        assert info_code == 0, info_err
    else:
        assert phrase in _one_line(got, err) and not fixed.exists()


def test_a_broken_recorded_summary_is_one_line_from_info(healthy, tmp_path):
    folder = _mcap("summary")(healthy, tmp_path)
    for argv in (["info", str(folder / "run.mcap")], ["info", "--json", str(folder / "run.mcap")]):
        code, err = invoke(argv)
        assert code == 2 and "the recorded summary: not valid JSON" in _one_line(code, err), err


@pytest.mark.parametrize(("text", "phrase"), [
    ('{"steps": 6, "partic', "not valid JSON"),
    ("[1, 2, 3]", "a summary is a JSON object, this is list"),
    ('{"steps": "six", "particles": 10, "seed": 1}', "'steps' is 'six', not a number"),
    ('{"steps": 6, "particles": 10, "seed": 1, "ate_rmse_m": NaN}', "'ate_rmse_m' is nan, not a finite number"),
    ("\udcff", "not UTF-8"),
    (None, "a FIFO (named pipe)")])
def test_plot_of_a_broken_summary_json_is_one_line(healthy, tmp_path, text, phrase):
    def damage(d: Path) -> None:
        s = d / "summary.json"
        s.unlink()
        if text is None:
            os.mkfifo(s)
        else:
            s.write_bytes(text.encode("utf-8", "surrogateescape"))
    folder = _run_copy(healthy, tmp_path, damage)
    with fifo_watchdog(folder / "summary.json") as hung:
        code, err = invoke(["plot", str(folder), "-o", str(tmp_path / "figures")])
    assert not hung[0]
    assert code == 2 and phrase in _one_line(code, err), err
    assert not (tmp_path / "figures").exists()


TUM_DAMAGE = {"zero-quaternion": (1, "a zero quaternion"), "inf": (1, "NaN or infinite value"),
              "nan": (1, "NaN or infinite value"), "fifo": (2, "a FIFO (named pipe)")}


def _bad_tum(tmp: Path, damage: str, name: str) -> Path:
    p = tmp / name
    if damage == "fifo":
        os.mkfifo(p)
        return p
    return _tum(p, damage)


@pytest.mark.parametrize("damage", sorted(TUM_DAMAGE))
@pytest.mark.parametrize("door", ["eval estimate", "eval ground truth", "plot trajectory.tum",
                                  "plot groundtruth.tum"])
def test_a_damaged_tum_file_is_one_line(healthy, tmp_path, door, damage):
    code_expected, phrase = TUM_DAMAGE[damage]
    good = _tum(tmp_path / "good.tum")
    if door.startswith("eval"):
        bad = _bad_tum(tmp_path, damage, "bad.tum")
        argv = ["eval", str(bad), str(good)] if door == "eval estimate" else ["eval", str(good), str(bad)]
    else:
        name = door.split()[1]
        folder = tmp_path / "run"
        shutil.copytree(healthy, folder)
        (folder / name).unlink()
        bad = _bad_tum(folder, damage, name)
        argv = ["plot", str(folder), "-o", str(tmp_path / "figures")]
    with fifo_watchdog(bad) as hung:
        code, err = invoke(argv)
    assert not hung[0]
    line = _one_line(code, err)
    assert code == code_expected and phrase in line and str(bad) in line, err
    assert not (tmp_path / "figures").exists()


@pytest.mark.parametrize("scale", [2.0, 1e300, 1e-200])
def test_a_quaternion_not_of_unit_length_gives_the_yaw_of_its_rotation(tmp_path, scale):
    """Hand-derived: (0, 0, s sin 0.3, s cos 0.3) is the rotation by 0.6 rad about z, scaled by s; its yaw is 0.6
    (before, for s = 2 the unnormalised formula gave atan2(4 sin 0.6, 1 - 8 sin^2 0.3) = 1.57; a norm taken
    without scaling overflows at 1e300 and underflows at 1e-200). Through eval's reader and export's."""
    from slamcore.metrics import read_tum

    p = tmp_path / "scaled.tum"
    p.write_text(f"1.0 0 0 0 0 0 {float(scale * np.sin(0.3))!r} {float(scale * np.cos(0.3))!r}\n")
    _, poses = read_tum(p)
    assert poses[0, 2] == pytest.approx(0.6, abs=1e-9)
    log, out = tmp_path / "scaled.mcap", tmp_path / "out.tum"
    _rewrite(log, log, poses=[(0.0, 0.0, scale * np.sin(0.3), scale * np.cos(0.3))])
    code, err = invoke(["export", str(log), "-o", str(out)])
    assert code == 0, err
    assert read_tum(out)[1][0, 2] == pytest.approx(0.6, abs=1e-9)


@pytest.mark.parametrize(("argv_of", "phrase"), [
    (lambda est, gt: ["eval", str(est), str(gt)], "the figures are not finite: the poses reach 1e+308 m"),
    (lambda est, gt: ["eval", str(est), str(gt), "--align"], "the figures are not finite: the poses reach 1e+308 m"),
    (lambda est, gt: ["eval", str(gt), str(gt), "--delta", "6"], "RPE over 6 poses needs more than 6 matched")])
def test_eval_never_prints_a_nan_or_infinite_figure(tmp_path, argv_of, phrase):
    """Finite input whose errors overflow (x = 1e308), or an RPE step longer than the trajectory: one line, exit 1
    (before, 'ATE RMSE: inf m' or 'nan m' with exit 0, and numpy's warnings)."""
    gt = _tum(tmp_path / "gt.tum")
    est = tmp_path / "est.tum"
    est.write_text(gt.read_text().replace(" 3.000000000 ", " 1e308 "))
    code, err = invoke(argv_of(est, gt))
    assert code == 1 and phrase in _one_line(code, err), err


def _far(d: Path, truth: bool) -> None:
    _tum(d / "trajectory.tum").write_text(_tum(d / "t.tum").read_text().replace(" 3.000000000 ", " 1e200 "))
    (d / "t.tum").unlink()
    if not truth:
        (d / "groundtruth.tum").unlink()


PLOT_DAMAGE = {
    "cut trajectory": (lambda d: _tum(d / "trajectory.tum", n=2), "trajectory.tum holds 2 poses and groundtruth.tum 6"),
    "far, with truth": (lambda d: _far(d, True), "the position errors against groundtruth.tum are not finite"),
    "far, no truth": (lambda d: _far(d, False), "the estimate reaches 1e+200 m, beyond the 1e+09 m a figure draws"),
}


@pytest.mark.parametrize("damage", sorted(PLOT_DAMAGE))
def test_plot_of_run_files_that_cannot_be_drawn_is_one_line(healthy, tmp_path, damage):
    """A run's TUM files cut apart (before: a matmul ValueError) or reaching 1e200 m (before: a figure of one point
    and matplotlib's overflow warnings, exit 0)."""
    edit, phrase = PLOT_DAMAGE[damage]
    folder = _run_copy(healthy, tmp_path, edit)
    code, err = invoke(["plot", str(folder), "-o", str(tmp_path / "figures")])
    assert code == 2 and phrase in _one_line(code, err), err
    assert not (tmp_path / "figures").exists()


@pytest.mark.parametrize("content", [b"", b"not an mcap at all", b"\x89MCAP0\r"])
def test_recover_of_a_file_that_is_no_mcap_is_one_line(tmp_path, content):
    src, out = tmp_path / "x.mcap", tmp_path / "fixed.mcap"
    src.write_bytes(content)
    code, err = invoke(["recover", str(src), "-o", str(out)])
    assert code == 2 and "not an MCAP file" in _one_line(code, err) and not out.exists(), err


@pytest.mark.parametrize("command", ["export", "info", "plot"])
def test_a_log_cut_short_is_one_line_naming_recover(healthy, tmp_path, command):
    def cut(d: Path) -> None:
        log = d / "run.mcap"
        log.write_bytes(log.read_bytes()[: log.stat().st_size // 2])
    folder = _run_copy(healthy, tmp_path, cut)
    argv = {"export": ["export", str(folder / "run.mcap"), "-o", str(tmp_path / "out.tum")],
            "info": ["info", str(folder / "run.mcap")],
            "plot": ["plot", str(folder), "-o", str(tmp_path / "figures")]}[command]
    code, err = invoke(argv)
    assert code == 2 and "slamcore recover" in _one_line(code, err), err


def test_relations_with_a_nan_are_one_line(tmp_path):
    est = _tum(tmp_path / "est.tum")
    rel = tmp_path / "nan.relations"
    rel.write_text("0.1 0.5 1 0 0 0 0 nan\n")
    code, err = invoke(["eval", str(est), "--relations", str(rel)])
    assert code == 1 and "relation 1 holds a NaN or infinite value" in _one_line(code, err)


BENCH_DAMAGE = {
    "cut short": ('[{"backend": "numpy", "bl', "not valid JSON"),
    "an object": ('{"backend": "numpy"}', "holds a JSON dict, not a list of records"),
    "numbers": ("[1, 2]", "record 1 is int, not an object"),
    "NaN median": ('[{"backend": "numpy", "block": "total", "particles": 16, "steps": 3, "median_ms": NaN}]',
                   "'median_ms' is nan"),
    "no particles": ('[{"backend": "numpy", "block": "total", "steps": 3, "median_ms": 1.0}]', "'particles' is None"),
    "empty": ("[]", "no records"),
    "FIFO": (None, "a FIFO (named pipe)"),
}


@pytest.mark.parametrize("damage", sorted(BENCH_DAMAGE))
def test_bench_from_json_of_damaged_records_is_one_line_and_draws_nothing(tmp_path, damage):
    text, phrase = BENCH_DAMAGE[damage]
    src = tmp_path / "records.json"
    if text is None:
        os.mkfifo(src)
    else:
        src.write_text(text)
    png = tmp_path / "bench.png"
    with fifo_watchdog(src) as hung:
        code, err = invoke(["bench", "--from-json", str(src), "--plot", str(png)])
    assert not hung[0]
    assert code == 2 and phrase in _one_line(code, err), err
    assert not png.exists()  # no figure of NaN with exit 0


# --- rule 6: export --topic converts every topic it can and refuses the others -----------------------------------
def _topics(log: Path) -> dict[str, str]:
    from mcap.reader import make_reader

    with open(log, "rb") as f:
        s = make_reader(f).get_summary()
        return {c.topic: s.schemas[c.schema_id].name for c in s.channels.values()}


def _rows(path: Path) -> np.ndarray:
    return np.array([[float(v) for v in ln.split()] for ln in path.read_text().splitlines()
                     if ln.strip() and not ln.startswith("#")])


def test_export_converts_every_pose_topic_and_refuses_the_others_in_one_line(healthy, tmp_path):
    log = healthy / "run.mcap"
    topics = _topics(log)
    can = {t for t, schema in topics.items()
           if schema in ("foxglove.PoseInFrame", "foxglove.PosesInFrame", "foxglove.FrameTransform")}
    assert {"/slam/pose", "/ground_truth/pose", "/slam/particles", "/slam/path", "/tf"} <= can
    assert "/odometry" in topics and "/odometry" not in can
    pose = None
    for topic in sorted(topics):
        out = tmp_path / (topic.strip("/").replace("/", "_") + ".tum")
        code, err = invoke(["export", str(log), "-o", str(out), "--topic", topic])
        if topic in can:
            assert code == 0 and not err.strip(), (topic, err)
            rows = _rows(out)
            assert rows.shape[1] == 8 and np.all(np.isfinite(rows)) and np.all(np.diff(rows[:, 0]) >= 0), topic
            if topic == "/slam/pose":
                pose = rows
        else:
            line = _one_line(code, err)
            assert code == 2 and f"{topic} holds no poses export can convert" in line, line
            assert "/slam/pose" in line and "/tf" in line  # it names the topics it can convert
            assert not out.exists()
    # independent truth: /tf's map -> base_link transforms are the estimate; the path's last pose is its end
    assert np.allclose(_rows(tmp_path / "tf.tum"), pose)
    assert np.allclose(_rows(tmp_path / "slam_path.tum")[-1, 1:], pose[-1, 1:])
    assert len(_rows(tmp_path / "slam_particles.tum")) == len(pose)


def test_export_of_particles_writes_the_last_pose_of_each_message(healthy, tmp_path):
    from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame
    from mcap.reader import make_reader

    with open(healthy / "run.mcap", "rb") as f:
        last = [PosesInFrame.FromString(m.data).poses[-1].position.x
                for _, _, m in make_reader(f).iter_messages(topics=["/slam/particles"], log_time_order=True)]
    out = tmp_path / "p.tum"
    code, err = invoke(["export", str(healthy / "run.mcap"), "-o", str(out), "--topic", "/slam/particles"])
    assert code == 0, err
    assert np.allclose(_rows(out)[:, 1], last, atol=1e-8)


@pytest.mark.parametrize(("poses", "phrase"), [
    ([(0.0, 0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0)], "a zero quaternion"),
    ([(0.0, 0.0, 0.0, 1.0), (float("nan"), 0.0, 0.0, 1.0)], "a NaN or infinite pose"),
    ([(float("inf"), 0.0, 0.0, 1.0)], "a NaN or infinite pose")])
def test_export_refuses_a_pose_it_cannot_write(tmp_path, poses, phrase):
    log = tmp_path / "poses.mcap"
    _rewrite(log, log, poses=poses)
    out = tmp_path / "out.tum"
    code, err = invoke(["export", str(log), "-o", str(out)])
    assert code == 2 and phrase in _one_line(code, err) and not out.exists(), err


def test_export_of_a_message_that_does_not_decode_is_one_line(tmp_path):
    from mcap.writer import Writer

    log = tmp_path / "garbage.mcap"
    with open(log, "wb") as f:
        w = Writer(f)
        w.start()
        cid = w.register_channel("/slam/pose", "protobuf", w.register_schema("foxglove.PoseInFrame", "protobuf", b""))
        w.add_message(cid, 0, b"\xff\xff\xff\xff", 0)
        w.finish()
    code, err = invoke(["export", str(log), "-o", str(tmp_path / "out.tum")])
    assert code == 2 and "not a foxglove.PoseInFrame message" in _one_line(code, err), err


# --- rule 5: signals and terminals -------------------------------------------------------------------------------
def _cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "slamcore.cli", *args]


def _hup_default() -> None:
    """In a child before exec: SIGHUP at its default, though the tests run under nohup."""
    signal.signal(signal.SIGHUP, signal.SIG_DFL)


def _wait(pid: int, timeout: float) -> int:
    """The exit status of a child (os.waitstatus_to_exitcode), failing the test after `timeout`."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return os.waitstatus_to_exitcode(status)
        time.sleep(0.05)
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    raise AssertionError("the command did not end")


def _assert_run_whole(out: Path) -> dict:
    assert not out.with_name(out.name + ".partial").exists()  # the next run is not blocked
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["steps"] >= 20
    if (out / "run.mcap").exists():  # (a sweep keeps no logs without --keep-logs)
        code, err = invoke(["info", "--verify", str(out / "run.mcap")])  # the log is whole
        assert code == 0, err
    return summary


def test_closing_the_terminal_stops_a_run_like_sigterm(tmp_path):
    """A pty as the run's controlling terminal, closed under it: the kernel sends SIGHUP. The run stops after its
    step, writes its folder whole (no OUT.partial left) and exits 130, though its terminal is gone."""
    out = tmp_path / "run"
    pid, master = pty.fork()
    if pid == 0:  # the child: a session of its own, the pty its terminal
        _hup_default()
        os.chdir(ROOT)
        os.execv(sys.executable, _cmd("run", SIM, "-o", str(out), "--set", "source.steps=100000", "--set",
                                      "output.sinks.plot=false", "--progress"))
    try:
        wait_for_steps(out)
        with contextlib.suppress(OSError):
            while select.select([master], [], [], 0)[0] and os.read(master, 65536):
                pass
    finally:
        os.close(master)  # hang up
    assert _wait(pid, 60) == 130
    _assert_run_whole(out)


@pytest.mark.parametrize("door", ["run", "sweep"])
def test_sighup_is_handled_like_sigterm(tmp_path, door):
    out = tmp_path / "out"
    if door == "run":
        argv = _cmd("run", SIM, "-o", str(out), "--set", "source.steps=100000", "--set", "output.sinks.plot=false")
    else:
        argv = _cmd("sweep", SIM, "--seeds", "1-3", "--jobs", "1", "-o", str(out), "--set", "source.steps=100000")
    p = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True, preexec_fn=_hup_default)
    try:
        wait_for_steps(out if door == "run" else out / "sim" / "seed-1")
    finally:
        os.kill(p.pid, signal.SIGHUP)
    stdout, err = p.communicate(timeout=60)
    assert p.returncode == 130 and "Traceback" not in err, err
    if door == "run":  # a run says it in its summary (stdout), as after SIGTERM, and writes its folder whole
        assert "(interrupted)" in stdout and not err.strip(), (stdout, err)
        _assert_run_whole(out)
    else:
        assert _one_line(p.returncode, err) == "slamcore: interrupted", err
        _assert_run_whole(out / "sim" / "seed-1")  # the running job stopped after its step, its folder whole


@pytest.mark.parametrize("sig", [signal.SIGHUP, signal.SIGINT])
def test_a_stop_signal_ends_a_benchmark_not_only_its_current_run(sig):
    """bench runs many runs; a signal used to stop only the one in progress (its StopRequests took it) and the
    benchmark went on to print a table of cut-short runs with exit 0. Now: one line, exit 130, no table."""
    p = subprocess.Popen(_cmd("bench", "--particles", "16,256,1024,4096", "--steps", "100", "--repeats", "3"),
                         cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_hup_default)
    time.sleep(3.0)
    p.send_signal(sig)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130 and _one_line(p.returncode, err) == "slamcore: interrupted", err
    assert "particles" not in out  # no table of interrupted runs


def test_a_run_started_with_sighup_ignored_outlives_the_terminal(tmp_path):
    """`nohup slamcore run ...`: SIGHUP was ignored when slamcore started, so it stays ignored (the point of nohup);
    SIGTERM still ends the run as always."""
    out = tmp_path / "run"
    p = subprocess.Popen(_cmd("run", SIM, "-o", str(out), "--set", "source.steps=100000", "--set",
                              "output.sinks.plot=false"), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, preexec_fn=lambda: signal.signal(signal.SIGHUP, signal.SIG_IGN))
    try:
        wait_for_steps(out)
        os.kill(p.pid, signal.SIGHUP)
        time.sleep(1.0)
        assert p.poll() is None  # still running
    finally:
        os.kill(p.pid, signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and not err.strip(), err
    _assert_run_whole(out)


def test_sighup_with_the_output_pipe_gone_too_exits_130(tmp_path):
    """`slamcore run ... | tee log` in a terminal that is closed: tee dies with it, so the summary the run prints
    meets a broken pipe. It used to exit 0 (a broken pipe is `| head`'s normal end); now 130, its folder whole."""
    out = tmp_path / "run"
    p = subprocess.Popen(_cmd("run", SIM, "-o", str(out), "--set", "source.steps=100000", "--set",
                              "output.sinks.plot=false"), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         preexec_fn=_hup_default)
    try:
        wait_for_steps(out)
    finally:
        p.stdout.close()  # the reader is gone
        os.kill(p.pid, signal.SIGHUP)
    err = p.stderr.read().decode()
    assert p.wait(timeout=60) == 130 and "Traceback" not in err and not err.strip(), err
    _assert_run_whole(out)


def test_time_stopped_with_ctrl_z_does_not_count_towards_the_cpu_mp_stall(tmp_path):
    """The whole process group stopped (Ctrl-Z's SIGTSTP; SIGSTOP here) for over twice cpu_mp's stall limit, then
    continued (fg): the run goes on; it used to end with 'has stalled'. It is stopped with SIGTERM after."""
    out = tmp_path / "run"
    p = subprocess.Popen(_cmd("run", SIM, "-o", str(out), "--set", "source.steps=100000", "--set",
                              "output.sinks.plot=false", "--set", "backends.default=cpu_mp", "--set",
                              "backends.options.cpu_mp.workers=2", "--set",
                              "backends.options.cpu_mp.force_workers=true", "--set",
                              "backends.options.cpu_mp.stall_s=2"),
                         cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        wait_for_steps(out)
        os.killpg(p.pid, signal.SIGSTOP)
        time.sleep(4.5)
        os.killpg(p.pid, signal.SIGCONT)
        time.sleep(1.5)
        assert p.poll() is None, p.communicate()[1]  # still running, not stalled
        steps = len((out.with_name("run.partial") / "trajectory.tum").read_text().splitlines())
        wait_for_steps(out, steps + 5, timeout=30)  # and stepping again
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(p.pid, signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and "stalled" not in err, err
    _assert_run_whole(out)


def test_the_stall_clock_leaves_out_the_time_this_process_was_stopped():
    """The stall clock (slamcore.signals.RunningClock: cpu_mp's and the plugin imports'), directly: this
    process is stopped for 3 s (a helper sends SIGSTOP, then SIGCONT) while it waits, with a limit of 2 s, on a
    pipe that a helper writes 0.3 s after the SIGCONT. Counted: at most one slice and its gap (1.25 s) for the
    stop, plus 0.3 s: the reply comes in time. CLOCK_MONOTONIC would have counted 3.3 s and called it stalled."""
    from multiprocessing import Pipe

    from slamcore.signals import RunningClock

    receiver, sender = Pipe(duplex=False)
    me = os.getpid()
    helper = subprocess.Popen(["sh", "-c", f"sleep 0.2; kill -STOP {me}; sleep 3; kill -CONT {me}"])
    t0 = time.monotonic()
    clock = RunningClock()
    writer = threading.Thread(target=lambda: (helper.wait(), time.sleep(0.3), sender.send("reply")))
    writer.start()
    ready = clock.wait([receiver], 2.0)
    writer.join()
    helper.wait()
    assert time.monotonic() - t0 > 3.0  # it was stopped
    assert ready == [receiver], f"counted {clock.elapsed:.2f} s"
    assert clock.elapsed < 2.0


def test_ctrl_c_during_the_imports_is_one_line(tmp_path):
    """SIGINT at moments spread over `import slamcore` and the plugins' loading, counted from when slamcore's first
    module has run (`-X importtime` says when; what comes before is Python's own start): each time one line and
    exit 130 (or, once the command is done, exit 0); never a traceback. On a loaded machine the test may wake only
    after the command is done: the delays are tried again (three rounds at most) until one lands in it."""
    seen = set()
    delays = (0.0, 0.03, 0.08, 0.15, 0.3, 0.6)
    for attempt, delay in enumerate(delays * 3):
        if attempt >= len(delays) and 130 in seen:
            break
        p = subprocess.Popen([sys.executable, "-X", "importtime", "-m", "slamcore.cli", "plugins"], cwd=ROOT,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        head = b""
        while b"slamcore.signals" not in head:
            assert select.select([p.stderr], [], [], 30)[0], "slamcore never started"
            head += os.read(p.stderr.fileno(), 65536)
        time.sleep(delay)
        p.send_signal(signal.SIGINT)
        _, rest = p.communicate(timeout=60)
        # -X importtime's lines come from the plugins' import thread too, so one may land inside another line
        text = re.sub(r"import time:[^\n]*", "", (head + rest).decode())
        err = "\n".join(ln for ln in text.splitlines() if ln.strip())
        assert "Traceback" not in err, (delay, err)
        assert (p.returncode, err.strip()) in ((130, "slamcore: interrupted"), (0, "")), (delay, p.returncode, err)
        seen.add(p.returncode)
    assert 130 in seen


def test_ctrl_c_to_a_sweep_is_one_line_not_a_traceback_from_every_worker(tmp_path):
    out = tmp_path / "sweep"
    p = subprocess.Popen(_cmd("sweep", SIM, "--seeds", "1-4", "--jobs", "2", "-o", str(out), "--set",
                              "source.steps=100000"),
                         cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        wait_for_steps(out / "sim" / "seed-1")
    finally:
        os.killpg(p.pid, signal.SIGINT)  # the terminal's Ctrl-C: every process of the group
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and _one_line(p.returncode, err) == "slamcore: interrupted", err
