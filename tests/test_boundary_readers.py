"""Issue 27, rules 4 and 7: readers validate what they read and say what they changed; resources stay bounded.

Each rule is tried through several doors (the CARMEN, UTIAS, vehicle and simulator sources; `run`, `replay`,
`info`, `export`, `recover`, `eval`, `sweep`), against truth made by hand here: the exit code, the one line, the
count a warning says, what the run's outputs hold.
"""

from __future__ import annotations

import os
import resource
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from fuzz import invoke

ROOT = Path(__file__).resolve().parents[1]
DATA = os.environ.get("SLAMCORE_DATA")


@pytest.fixture(autouse=True)
def fresh_warnings():
    """warn_once says a line once a process: each test starts with none said."""
    from slamcore import errors

    errors._WARNED.clear()
    yield
    errors._WARNED.clear()


def lines(stderr: str, kind: str = "error") -> list[str]:
    return [ln for ln in stderr.splitlines() if ln.startswith(f"slamcore: {kind}:")]


def one_error(code: int | None, stderr: str, phrase: str, exit_code: int = 2) -> str:
    """The command ended with `exit_code` and one error line holding `phrase`, and no traceback."""
    assert "Traceback" not in stderr, stderr
    errors = [ln for ln in stderr.splitlines() if ln.strip() and not ln.startswith("slamcore: warning:")]
    assert code == exit_code and len(errors) == 1 and phrase in errors[0], (code, stderr)
    return errors[0]


def tum_times(out: Path) -> np.ndarray:
    rows = [ln.split() for ln in (out / "trajectory.tum").read_text().splitlines() if ln and ln[0] != "#"]
    return np.array([float(r[0]) for r in rows])


# --- CARMEN -------------------------------------------------------------------------------------------------------

def carmen_log(path: Path, times, logger=None, beams=None, ranges=None) -> Path:
    """FLASER lines of a robot driving 0.1 m a scan along x; `beams` (a count per scan), `ranges` (a value for every
    beam of every scan) and `logger` (the logger_timestamps) where given."""
    out = []
    for k, t in enumerate(times):
        n = 4 if beams is None else beams[k]
        r = [2.0] * n if ranges is None else ranges[k]
        lt = t if logger is None else logger[k]
        x = 0.1 * k
        out.append(f"FLASER {n} {' '.join(str(v) for v in r)} {x} 0 0 {x} 0 0 {t} host {lt}")
    path.write_text("\n".join(out) + "\n")
    return path


def run_carmen(log: Path, out: Path, *sets: str) -> tuple[int | None, str]:
    return invoke(["run", "configs/intel.yaml", "--set", f"source.path={log}", "--set", "output.plot=false",
                   "--set", "output.mcap=false", *(a for s in sets for a in ("--set", s)), "-o", str(out)])


@pytest.mark.skipif(not DATA, reason="SLAMCORE_DATA is not set (the shipped csail log)")
def test_shipped_csail_log_with_coarse_times_is_refused(tmp_path):
    log = Path(DATA) / "laser-logs" / "csail-corrected.log.gz"
    code, err = run_carmen(log, tmp_path / "o", "steps=120")
    line = one_error(code, err, "too coarse")
    assert "404 of 406 FLASER scans" in line and str(log) in line
    assert not (tmp_path / "o").exists()


def test_carmen_times_too_coarse_in_both_fields_are_refused(tmp_path):
    log = carmen_log(tmp_path / "q.log", [1.13486e9] * 5 + [1.13487e9])
    code, err = run_carmen(log, tmp_path / "o")
    line = one_error(code, err, "too coarse")
    assert "4 of 6 FLASER scans" in line and "2 distinct" in line


def test_carmen_reads_the_logger_timestamp_where_the_timestamp_is_coarse(tmp_path):
    logger = [1134863807.5 + 0.2 * k for k in range(6)]
    log = carmen_log(tmp_path / "l.log", [1.13486e9] * 6, logger=logger)
    code, err = run_carmen(log, tmp_path / "o")
    assert code == 0, err
    assert len(lines(err, "warning")) == 1 and "logger_timestamp" in lines(err, "warning")[0]
    assert np.allclose(tum_times(tmp_path / "o"), logger, atol=1e-4)  # every pose its own scan's time


def test_carmen_drops_and_changes_are_said_once_with_their_counts(tmp_path):
    times = [10.0, 10.2, 10.2, 10.4, 10.6, 10.8]  # scan 2 repeats scan 1's time: the later is kept
    beams = [4, 4, 4, 0, 4, 4]  # scan 3 has no beams
    ranges = [[2.0, -1.0, 2.0, 2.0], [2.0] * 4, [2.0] * 4, [], [-3.0, -3.0, 2.0, 2.0], [2.0] * 4]
    log = carmen_log(tmp_path / "d.log", times, beams=beams, ranges=ranges)
    code, err = run_carmen(log, tmp_path / "o")
    assert code == 0, err
    warned = "\n".join(lines(err, "warning"))
    assert "dropped 1 of 6 FLASER scans (no beams)" in warned
    assert "dropped 1 of 5 FLASER scans (their time repeats" in warned
    assert "dropped 3 of 16 FLASER beams (a negative or NaN range)" in warned
    assert len(lines(err, "warning")) == 3
    assert np.allclose(tum_times(tmp_path / "o"), [10.0, 10.2, 10.6, 10.8])


def test_carmen_scans_out_of_order_are_sorted_and_said(tmp_path):
    log = carmen_log(tmp_path / "s.log", [10.0, 10.4, 10.2, 10.6])
    code, err = run_carmen(log, tmp_path / "o")
    assert code == 0 and "sorted its FLASER scans by time (1 of 4" in err, err
    assert np.allclose(tum_times(tmp_path / "o"), [10.0, 10.2, 10.4, 10.6])


# --- UTIAS --------------------------------------------------------------------------------------------------------

HEADER = "# a\n# b\n# c\n# d\n"


def mrclam(root: Path, barcodes=None, meas=None, odo=None) -> Path:
    """A 2 s MRCLAM folder for robot 1: two landmarks (subjects 6, 7; barcodes 60, 70), three sightings."""
    root.mkdir()
    t = np.arange(0, 2.01, 0.05)
    odo = odo if odo is not None else [(ti, 0.1, 0.0) for ti in t]
    files = {
        "Robot1_Odometry.dat": odo,
        "Robot1_Groundtruth.dat": [(ti, 0.1 * ti, 0.0, 0.0) for ti in t],
        "Robot1_Measurement.dat": meas if meas is not None else [(0.5, 60, 2.0, 0.1), (1.0, 70, 3.0, -0.1),
                                                                 (1.5, 60, 1.9, 0.1)],
        "Barcodes.dat": barcodes if barcodes is not None else [(1, 5), (6, 60), (7, 70)],
        "Landmark_Groundtruth.dat": [(6, 2.0, 0.2, 0.01, 0.01), (7, 3.0, -0.3, 0.01, 0.01)],
    }
    for name, rows in files.items():
        (root / name).write_text(HEADER + "\n".join(" ".join(str(v) for v in r) for r in rows) + "\n")
    return root


def run_utias(root: Path, out: Path) -> tuple[int | None, str]:
    return invoke(["run", "configs/utias.yaml", "--set", f"source.path={root}", "--set", "output.plot=false",
                   "--set", "output.mcap=false", "-o", str(out)])


def test_utias_barcode_listed_twice_is_refused(tmp_path):
    root = mrclam(tmp_path / "m", barcodes=[(1, 5), (6, 60), (7, 60)])
    line = one_error(*run_utias(root, tmp_path / "o"), "barcode 60 is listed 2 times")
    assert "Barcodes.dat" in line


def test_utias_non_integer_barcode_is_refused(tmp_path):
    root = mrclam(tmp_path / "m", meas=[(0.5, 60, 2.0, 0.1), (1.0, 60.5, 3.0, -0.1)])
    line = one_error(*run_utias(root, tmp_path / "o"), "must be whole numbers")
    assert "Robot1_Measurement.dat" in line and "60.5" in line


def test_utias_time_going_back_is_refused_and_negative_ranges_dropped(tmp_path):
    t = list(np.arange(0, 2.01, 0.05))
    t[10], t[11] = t[11], t[10]
    root = mrclam(tmp_path / "m", odo=[(ti, 0.1, 0.0) for ti in t])
    one_error(*run_utias(root, tmp_path / "o"), "time goes backwards at record 12 of its rows (0.5 after 0.55)")
    root = mrclam(tmp_path / "n", meas=[(0.5, 60, 2.0, 0.1), (1.0, 70, -3.0, -0.1), (1.2, 99, 1.0, 0.0)])
    code, err = run_utias(root, tmp_path / "p")
    assert code == 0, err
    assert len(lines(err, "warning")) == 1  # the unlisted barcode 99 is no landmark, as the other robots are not
    assert "dropped 1 of 2 sightings of landmarks (a negative or NaN range)" in err


# --- the vehicle source -------------------------------------------------------------------------------------------

def test_vehicle_log_drops_said_and_beamless_laser_refused(tmp_path):
    root = tmp_path / "v"
    root.mkdir()
    t = np.arange(0, 3.01, 0.1)
    odo = [(ti, 1.0, 0.0) for ti in t]
    odo.insert(5, odo[5])  # a reading twice: dropped
    (root / "odometry.txt").write_text("\n".join(f"{a} {b} {c}" for a, b, c in odo))
    (root / "detections.txt").write_text("1.0 5.0 0.1\n1.0 -2.0 0.0\n2.0 4.0 -0.1\n")
    cfg = tmp_path / "v.yaml"
    cfg.write_text(f"source: {{kind: vehicle, path: {root}}}\nmotion: {{model: unicycle}}\n"
                   "filter: {particles: 10, association: {method: ml}}\noutput: {plot: false, mcap: false}\n")
    code, err = invoke(["run", str(cfg), "-o", str(tmp_path / "o")])
    assert code == 0, err
    assert "dropped 1 of 32 rows (their time repeats" in err and "dropped 1 of 3 detections" in err, err
    assert np.allclose(tum_times(tmp_path / "o"), [1.0, 2.0, 3.0])  # the detection times and the log's end
    (root / "laser.txt").write_text("".join(f"{ti}\n" for ti in t))
    one_error(*invoke(["run", str(cfg), "-o", str(tmp_path / "p")]), "no beams")


# --- the simulator and the measurement model ---------------------------------------------------------------------

def sim_source(*sets: str):
    from slamcore.config import load_config
    from slamcore.session import open_source

    return open_source(load_config("configs/sim.yaml", list(sets)))


def test_sim_refuses_fewer_landmarks_than_asked(tmp_path):
    for sets in (["source.landmarks=800"], ["source.landmarks=100000"]):  # run out of tries; cannot fit at all
        t0 = time.perf_counter()
        code, err = invoke(["run", "configs/sim.yaml", *(a for s in sets for a in ("--set", s)), "--set", "steps=3",
                            "-o", str(tmp_path / "o")])
        one_error(code, err, f"{sets[0].split('=')[1]} asked")
        assert time.perf_counter() - t0 < 10


def test_sim_landmark_placement_is_fast_and_keeps_its_separation():
    t0 = time.perf_counter()
    src = sim_source("source.landmarks=100000", "source.min_separation=0")
    assert len(src.landmarks()) == 100000 and time.perf_counter() - t0 < 5
    lm = sim_source("source.landmarks=400").landmarks()  # all pairs, by brute force
    d = np.hypot(*(lm[:, None, :] - lm[None, :, :]).transpose(2, 0, 1))
    assert len(lm) == 400 and d[np.triu_indices(len(lm), 1)].min() >= 1.5


def test_sim_default_world_is_unchanged_by_the_grid():
    """The 70-landmark default world, placed one candidate at a time and checked against every point before it
    (the placement as it was), is the grid's, and so is the random stream after it."""
    src = sim_source()
    o = src.options
    rng = np.random.default_rng([src.seed, 0x51A])
    w, h = o.loop
    lo = np.array([-w / 2 - o.margin, -h / 2 - o.margin])
    pts: list[np.ndarray] = []
    while len(pts) < o.landmarks:
        p = rng.uniform(lo, -lo)
        if abs(abs(p[0]) - w / 2) < 1.0 and abs(p[1]) < h / 2 or abs(abs(p[1]) - h / 2) < 1.0 and abs(p[0]) < w / 2:
            continue
        if all(np.hypot(*(p - q)) >= o.min_separation for q in pts):
            pts.append(p)
    assert np.array_equal(np.array(pts), src.landmarks())
    assert rng.standard_normal() == sim_source().rng.standard_normal()


def test_min_range_beyond_max_range_is_one_line(tmp_path):
    code, err = invoke(["run", "configs/sim.yaml", "--set", "measurement.min_range=20", "--set", "steps=3",
                        "-o", str(tmp_path / "o")])
    one_error(code, err, "min_range 20 m is beyond max_range 12 m")


# --- rule 7: FIFOs and devices -----------------------------------------------------------------------------------

def test_fifo_and_devices_are_refused_by_every_reader(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    tum = tmp_path / "t.tum"
    tum.write_text("0 0 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n")
    doors = [
        (["run", str(fifo)], "FIFO"),
        (["run", "configs/intel.yaml", "--set", f"source.path={fifo}"], "FIFO"),
        (["run", "configs/utias.yaml", "--set", "source.path=/dev/null"], "character device"),
        (["run", "configs/victoria_park.yaml", "--set", f"source.path={fifo}"], "FIFO"),
        (["run", "configs/kitti.yaml", "--set", "source.path=/dev/zero"], "character device"),
        (["info", str(fifo)], "FIFO"),
        (["replay", "/dev/zero", "-o", str(tmp_path / "r")], "character device"),
        (["eval", str(tum), str(fifo)], "FIFO"),
    ]
    env = {**os.environ, "PYTHONPATH": str(ROOT / "tests")}
    for argv, phrase in doors:
        r = subprocess.run([sys.executable, "-m", "slamcore.cli", *argv], capture_output=True, text=True, cwd=ROOT,
                           env=env, timeout=60)  # a reader that opened the FIFO would block here
        one_error(r.returncode, r.stderr, phrase)


def test_inputs_helpers_take_regular_files_and_folders_only(tmp_path):
    from slamcore.errors import ConfigError
    from slamcore.inputs import input_path, open_input

    fifo = tmp_path / "p"
    os.mkfifo(fifo)
    with pytest.raises(ConfigError, match="a FIFO"):
        open_input(fifo, "a log")
    with pytest.raises(ConfigError, match="a folder, but a log must be a regular file"):
        open_input(tmp_path, "a log")
    with pytest.raises(ConfigError, match="a regular file, but a dataset must be a folder"):
        (tmp_path / "f").write_text("x")
        input_path(tmp_path / "f", "a dataset", "folder")
    with open_input(tmp_path / "f", "a log", "r") as f:
        assert f.read() == "x"
    with open_input("/dev/null", "a config") as f:  # the empty file (`slamcore run /dev/null`: the defaults)
        assert f.read() == b""
    with pytest.raises(ConfigError, match="a character device, but a config must be a regular file"):
        open_input("/dev/zero", "a config")


# --- rule 7: MCAP chunks -----------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def run_log(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("log") / "o"
    code, err = invoke(["run", "configs/sim.yaml", "--set", "steps=5", "--set", "output.plot=false", "-o", str(out)])
    assert code == 0, err
    return out / "run.mcap"


def _records(b: bytes):
    i = 8
    while i + 9 <= len(b):
        op, n = b[i], struct.unpack_from("<Q", b, i + 1)[0]
        yield i, op, n
        i += 9 + n


def forged_declared(src: Path, dst: Path, size: int) -> Path:
    """The log with its first chunk's declared uncompressed size (after opcode, length, start and end time)
    changed in place: the file otherwise whole, its summary intact."""
    b = bytearray(src.read_bytes())
    i = next(i for i, op, _ in _records(b) if op == 0x06)
    struct.pack_into("<Q", b, i + 9 + 16, size)
    dst.write_bytes(bytes(b))
    return dst


def bomb(src: Path, dst: Path, inflated: int, declared: int) -> Path:
    """The log's records before its first chunk, then one lz4 chunk of `inflated` zero bytes that declares
    `declared` (streamed into the compressor: the test itself holds a few MB)."""
    import lz4.frame

    b = src.read_bytes()
    i = next(i for i, op, _ in _records(b) if op == 0x06)
    comp = lz4.frame.LZ4FrameCompressor()
    block = bytes(16 * 2**20)
    data = comp.begin() + b"".join(comp.compress(block) for _ in range(inflated // len(block))) + comp.flush()
    body = struct.pack("<QQQI", 0, 1, declared, 0) + struct.pack("<I", 3) + b"lz4" + struct.pack("<Q", len(data))
    dst.write_bytes(b[:i] + bytes([0x06]) + struct.pack("<Q", len(body) + len(data)) + body + data)
    return dst


def test_chunk_declaring_too_much_is_refused_before_inflating(run_log, tmp_path):
    log = forged_declared(run_log, tmp_path / "d.mcap", 2**40)
    for argv in (["replay", str(log), "-o", str(tmp_path / "r")], ["export", str(log), "-o", str(tmp_path / "x.tum")],
                 ["info", "--verify", str(log)]):
        line = one_error(*invoke(argv), "declares 1099511627776 bytes uncompressed")
        assert argv[0] == "export" or str(log) in line, line
    code, err = invoke(["recover", str(log), "-o", str(tmp_path / "fixed.mcap")])  # keeps what comes before it
    assert code == 0 and "Traceback" not in err, err
    assert invoke(["info", str(tmp_path / "fixed.mcap")])[0] == 0  # a whole log


def _limited(argv: list[str], limit: int) -> subprocess.CompletedProcess:
    """`slamcore ARGV` with an address space of `limit` bytes: inflating a GiB would fail there."""
    def cap():
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    return subprocess.run([sys.executable, "-m", "slamcore.cli", *argv], capture_output=True, text=True, cwd=ROOT,
                          timeout=60, preexec_fn=cap)


def test_compression_bomb_is_stopped_in_time_and_memory(run_log, tmp_path):
    honest = bomb(run_log, tmp_path / "b.mcap", 2**30, 2**30)  # 1 GiB of zeros in about 4 MB
    liar = bomb(run_log, tmp_path / "l.mcap", 2**30, 1000)
    assert honest.stat().st_size < 8 * 2**20
    t0 = time.perf_counter()
    r = _limited(["info", str(honest)], 2 * 2**30)
    one_error(r.returncode, r.stderr, "declares 1073741824 bytes uncompressed")
    r = _limited(["recover", str(liar), "-o", str(tmp_path / "f.mcap")], 2 * 2**30)
    assert r.returncode == 0 and "inflates beyond the 1000 bytes it declares" in r.stdout + r.stderr, r.stderr
    r = _limited(["info", "--verify", str(liar)], 2 * 2**30)
    one_error(r.returncode, r.stderr, "inflates beyond the 1000 bytes it declares")
    assert time.perf_counter() - t0 < 30


# --- rule 7: sweep, memory, workers ------------------------------------------------------------------------------

def test_sweep_refuses_to_plan_beyond_its_limit(tmp_path):
    from slamcore.sweep import MAX_JOBS, parse_seeds

    for argv, phrase in ((["--seeds", "1-100000000"], "make 100000000 jobs"),
                         (["--seeds", "1-100", "--grid", "filter.particles=" + ",".join(map(str, range(1, 201)))],
                          "1 configs x 200 grid points x 100 seeds make 20000 jobs")):
        t0 = time.perf_counter()
        code, err = invoke(["sweep", "configs/sim.yaml", *argv, "--out", str(tmp_path / "s")])
        assert "more than a sweep plans (10000)" in one_error(code, err, phrase)
        assert time.perf_counter() - t0 < 5 and not (tmp_path / "s").exists()
    assert len(parse_seeds(f"1-{MAX_JOBS}")) == MAX_JOBS and parse_seeds("3,1-3,2") == [3, 1, 2]


def fake_system(tmp_path: Path, cgroup: str, files: dict[str, str], available_kib: int = 8 * 2**20) -> tuple:
    proc = tmp_path / "proc"
    (proc / "self").mkdir(parents=True)
    (proc / "meminfo").write_text(f"MemTotal: 99999999 kB\nMemAvailable: {available_kib} kB\n")
    (proc / "self" / "cgroup").write_text(cgroup)
    (proc / "self" / "status").write_text("VmSize:\t  100 kB\n")
    root = tmp_path / "cg"
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    return proc, root


def test_memory_limit_reads_cgroup_v2_and_v1(tmp_path):
    from slamcore.session import memory_limit

    proc, root = fake_system(tmp_path / "a", "0::/user/job\n", {"user/job/memory.max": "max\n",
                                                                 "user/memory.max": str(3 * 2**30),
                                                                 "user/memory.current": str(2**30)})
    have, what = memory_limit(proc, root)
    assert have == 2 * 2**30 and "user/memory.max" in what  # the parent's limit, less its use
    proc, root = fake_system(tmp_path / "b", "4:memory:/box\n1:cpu:/\n",
                             {"memory/box/memory.limit_in_bytes": str(2**30),
                              "memory/box/memory.usage_in_bytes": str(2**28),
                              "memory/memory.limit_in_bytes": "9223372036854771712"})
    have, what = memory_limit(proc, root)
    assert have == 2**30 - 2**28 and "memory.limit_in_bytes" in what
    proc, root = fake_system(tmp_path / "c", "0::/\n", {"memory.max": "max\n"}, available_kib=1024)
    assert memory_limit(proc, root) == (2**20, "MemAvailable")


def test_memory_check_respects_rlimit_as(tmp_path):
    r = _limited(["run", "configs/sim.yaml", "--set", "filter.particles=300000", "--set", "steps=3", "-o",
                  str(tmp_path / "o")], 2 * 2**30)
    line = one_error(r.returncode, r.stderr, "RLIMIT_AS")
    assert "filter.particles=300000" in line and not (tmp_path / "o").exists()


def test_replay_caps_recorded_forced_workers_by_the_cores(tmp_path):
    from slamcore_cpu_mp.backend import usable_cores

    from slamcore.record.reader import read_log

    asked, out = usable_cores() + 1, tmp_path / "o"
    code, err = invoke(["run", "configs/sim.yaml", "--set", "steps=2", "--set", "output.plot=false", "--set",
                        "backends.default=cpu_mp", "--set", f"backends.options.cpu_mp.workers={asked}", "--set",
                        "backends.options.cpu_mp.force_workers=true", "-o", str(out)])
    assert code == 0 and not lines(err, "warning"), err  # forced on the recording machine: no cap, no line
    log = read_log(out / "run.mcap")
    assert log.config()["backends"]["options"]["cpu_mp"]["force_workers"] is True
    assert "force_workers" not in log.replay_config()["backends"]["options"]["cpu_mp"]
    code, err = invoke(["replay", str(out / "run.mcap"), "-o", str(tmp_path / "r")])
    assert code == 0, err
    warned = lines(err, "warning")
    assert len(warned) == 1, err
    assert f"{asked} asked, {usable_cores()} usable cores here: running {usable_cores()}" in warned[0]
