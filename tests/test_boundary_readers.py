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
    return invoke(["run", "configs/intel.yaml", "--set", f"source.path={log}", "--set", "output.sinks.plot=false",
                   "--set", "output.sinks.mcap=false", *(a for s in sets for a in ("--set", s)), "-o", str(out)])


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
    return invoke(["run", "configs/utias.yaml", "--set", f"source.path={root}", "--set", "output.sinks.plot=false",
                   "--set", "output.sinks.mcap=false", "-o", str(out)])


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
                   "filter: {particles: 10, association: {method: ml}}\noutput: {sinks: {plot: false, mcap: false}}\n")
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
    code, err = invoke(["run", "configs/sim.yaml", "--set", "steps=5", "--set", "output.sinks.plot=false",
                        "-o", str(out)])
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
    from slamcore.memory import memory_limit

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
    code, err = invoke(["run", "configs/sim.yaml", "--set", "steps=2", "--set", "output.sinks.plot=false", "--set",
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


# --- rules 4 and 7: every text reader goes through slamcore.inputs.open_text ------------------------------------

def victoria_park(root: Path, laser: bytes | None = None) -> Path:
    """A 3 s Victoria Park folder: rfsslam_ascii's inputs, two trees seen at 1 s and 2 s, GPS; `laser` (the bytes
    of acfr_ascii/LASER.txt.gz) where given."""
    (root / "rfsslam_ascii").mkdir(parents=True)
    t = np.arange(0.0, 3.01, 0.025)
    (root / "rfsslam_ascii" / "inputs.dat").write_text("".join(f"{ti:.3f} 1.0 0.0\n" for ti in t))
    (root / "rfsslam_ascii" / "measurements.dat").write_text("1.0 10.0 1.2 0.3\n2.0 9.0 1.3 0.3\n")
    (root / "rfsslam_ascii" / "gps.dat").write_text("".join(f"{ti:.1f} {ti:.1f} 0.0\n" for ti in range(4)))
    if laser is not None:
        (root / "acfr_ascii").mkdir()
        (root / "acfr_ascii" / "LASER.txt.gz").write_bytes(laser)
    return root


def laser_gz(times) -> bytes:
    """Victoria Park's LASER.txt.gz: one line of records of a time and 361 ranges (beam j: j % 97 + 0.125 m),
    tab-separated."""
    import gzip

    return gzip.compress("\t".join(f"{t} " + "\t".join(f"{j % 97 + 0.125}" for j in range(361))
                                   for t in times).encode())


def run_vp(root: Path, out: Path, *sets: str) -> tuple[int | None, str]:
    return invoke(["run", "configs/victoria_park.yaml", "--set", f"source.path={root}", "--set",
                   "output.sinks.plot=false",
                   "--set", "output.sinks.mcap=false", "--set", "filter.particles=10",
                   *(a for s in sets for a in ("--set", s)), "-o", str(out)])


def cut(data: bytes, keep: int) -> bytes:
    assert keep < len(data)
    return data[:keep]


def flipped(data: bytes, at: int) -> bytes:
    b = bytearray(data)
    b[at] ^= 0x55
    return bytes(b)


def test_plain_gz_and_bz2_read_the_same(tmp_path):
    """The one helper reads a log the same whatever its compression: the runs' trajectories are equal to the byte."""
    import bz2
    import gzip

    plain = carmen_log(tmp_path / "a.log", [10.0 + 0.2 * k for k in range(12)])
    (tmp_path / "a.log.gz").write_bytes(gzip.compress(plain.read_bytes()))
    (tmp_path / "a.log.bz2").write_bytes(bz2.compress(plain.read_bytes()))
    tums = []
    for name in ("a.log", "a.log.gz", "a.log.bz2"):
        code, err = run_carmen(tmp_path / name, tmp_path / f"o-{name}")
        assert code == 0, err
        tums.append((tmp_path / f"o-{name}" / "trajectory.tum").read_bytes())
    assert tums[0] == tums[1] == tums[2] and len(tums[0].splitlines()) == 12


def test_a_cut_or_damaged_compressed_file_is_one_line_from_every_reader(tmp_path):
    """A .gz or .bz2 cut short (its end marker or CRC missing) or with a flipped byte is refused in one line, exit 2,
    by every reader that opens compressed files: a CARMEN log, Victoria Park's LASER.txt.gz, a TUM file for eval.
    Never a shorter file read silently (issue 27, #161, #274), and no output folder."""
    import bz2
    import gzip

    times = [10.0 + 0.2 * k for k in range(200)]
    text = carmen_log(tmp_path / "c.log", times).read_bytes()
    gz, bz = gzip.compress(text), bz2.compress(text)
    tum = "".join(f"{0.1 * k:.1f} {0.1 * k} 0 0 0 0 0 1\n" for k in range(400)).encode()
    (tmp_path / "gt.tum").write_bytes(tum)
    cases = {
        "gz, its CRC and size cut": ("c.log.gz", cut(gz, len(gz) - 4)),
        "gz, half of it": ("c.log.gz", cut(gz, len(gz) // 2)),
        "gz, a flipped byte": ("c.log.gz", flipped(gz, len(gz) // 2)),
        "gz, its CRC wrong": ("c.log.gz", flipped(gz, len(gz) - 6)),
        "bz2, half of it": ("c.log.bz2", cut(bz, len(bz) // 2)),
        "bz2, a flipped byte": ("c.log.bz2", flipped(bz, len(bz) // 2)),
        "gz, not gzip": ("c.log.gz", text),
        "gz, empty": ("c.log.gz", b""),
    }
    for name, (file, data) in cases.items():
        log = tmp_path / name.replace(" ", "_").replace(",", "") / file
        log.parent.mkdir()
        log.write_bytes(data)
        code, err = run_carmen(log, log.parent / "o")
        line = one_error(code, err, "the compressed file is cut short or damaged")
        assert str(log) in line, (name, line)
        assert not (log.parent / "o").exists(), name
    laser = laser_gz([0.5, 1.0, 1.5, 2.0])
    vp = victoria_park(tmp_path / "vp", laser=cut(laser, len(laser) - 2))
    line = one_error(*run_vp(vp, tmp_path / "vo"), "the compressed file is cut short or damaged")
    assert "LASER.txt.gz" in line
    est = tmp_path / "est.tum.gz"
    est.write_bytes(cut(gzip.compress(tum), len(gzip.compress(tum)) - 3))
    line = one_error(*invoke(["eval", str(est), str(tmp_path / "gt.tum")]), "cut short or damaged")
    assert str(est) in line
    est.write_bytes(gzip.compress(tum))  # whole, the same file evaluates
    code, err = invoke(["eval", str(est), str(tmp_path / "gt.tum")])
    assert code == 0, err


def test_victoria_parks_laser_log_is_read_as_values_not_lines(tmp_path):
    """LASER.txt.gz is one line (15 MB in the real file): it is read in bounded chunks of values, not as a line,
    so the 1 MiB line limit does not refuse it; a record cut across chunks reads whole."""
    import gzip

    from slamcore.inputs import MAX_LINE
    from slamcore.sources.victoria_park import load_scans

    times = [0.5 + 0.1 * k for k in range(1000)]  # 1000 records of 362 values: about 2.6 MB on one line
    path = tmp_path / "LASER.txt.gz"
    path.write_bytes(laser_gz(times))
    assert len(gzip.decompress(path.read_bytes())) > 2 * MAX_LINE  # values cut across chunks
    a = load_scans(path)
    assert a.shape == (1000, 362) and np.allclose(a[:, 0], times)
    assert np.array_equal(a[:, 1:], np.tile(np.arange(361) % 97 + 0.125, (1000, 1)))
    code, err = run_vp(victoria_park(tmp_path / "vp", laser=path.read_bytes()), tmp_path / "o", "steps=5")
    assert code == 0, err


def _gz_of_one_line(path: Path, inflated: int) -> Path:
    """A .gz of `inflated` '0' bytes and no line break: one gzip member of 16 MiB, repeated (a gzip file may hold
    several members, read as one stream), so that making it takes no time."""
    import gzip

    member = gzip.compress(b"0" * 2**24)
    path.write_bytes(member * (inflated // 2**24))
    return path


def test_a_line_longer_than_the_limit_is_refused_by_every_text_reader(tmp_path):
    """Every text reader takes a line of at most 1 MiB (MAX_LINE), read with a limit: one longer is one line
    naming the file and the line (exit 2), for CARMEN logs plain and compressed, UTIAS, vehicle, Victoria Park and
    KITTI tables, KITTI's calib.txt, and TUM and relations files for eval."""
    from slamcore.inputs import MAX_LINE

    long = "1 " * (MAX_LINE // 2 + 8)  # a valid row of numbers, only too long
    tum = tmp_path / "good.tum"
    tum.write_text("".join(f"{k}.0 {k} 0 0 0 0 0 1\n" for k in range(5)))
    doors = []
    log = carmen_log(tmp_path / "c.log", [10.0, 10.2, 10.4])
    log.write_text(log.read_text() + "FLASER 3 " + long + "\n")
    doors.append((["run", "configs/intel.yaml", "--set", f"source.path={log}"], log, 4))
    gz = _gz_of_one_line(tmp_path / "bomb.log.gz", 2**26)
    doors.append((["run", "configs/intel.yaml", "--set", f"source.path={gz}"], gz, 1))
    m = mrclam(tmp_path / "m")
    (m / "Robot1_Odometry.dat").write_text(HEADER + "0 0.1 0\n" + long + "\n")
    doors.append((["run", "configs/utias.yaml", "--set", f"source.path={m}"], m / "Robot1_Odometry.dat", 6))
    v = tmp_path / "v"
    v.mkdir()
    (v / "odometry.txt").write_text(long)
    cfg = tmp_path / "v.yaml"
    cfg.write_text(f"source: {{kind: vehicle, path: {v}}}\nmotion: {{model: unicycle}}\n")
    doors.append((["run", str(cfg)], v / "odometry.txt", 1))
    vp = victoria_park(tmp_path / "vp")
    (vp / "rfsslam_ascii" / "gps.dat").write_text("0 0 0\n1 1 0\n" + long)
    doors.append((["run", "configs/victoria_park.yaml", "--set", f"source.path={vp}"], vp / "rfsslam_ascii/gps.dat",
                  3))
    k = tmp_path / "k"
    k.mkdir()
    (k / "calib.txt").write_text("P0: " + long)
    doors.append((["run", "configs/kitti.yaml", "--set", f"source.path={k}"], k / "calib.txt", 1))
    (tmp_path / "long.tum").write_text("# a comment\n" + long)
    doors.append((["eval", str(tmp_path / "long.tum"), str(tum)], tmp_path / "long.tum", 2))
    doors.append((["eval", str(tum), str(tmp_path / "long.tum")], tmp_path / "long.tum", 2))
    (tmp_path / "r.relations").write_text("0 1 0 0 0 0 0 0\n" + long)
    doors.append((["eval", str(tum), "--relations", str(tmp_path / "r.relations")], tmp_path / "r.relations", 2))
    for argv, path, lineno in doors:
        t0 = time.perf_counter()
        out = tmp_path / f"o{len(argv)}-{path.name}"
        code, err = invoke([*argv, *(["-o", str(out), "--set", "output.sinks.plot=false"] if argv[0] == "run" else [])])
        line = one_error(code, err, f"line {lineno} is longer than {MAX_LINE} characters")
        assert str(path) in line, line
        assert time.perf_counter() - t0 < 5, argv
        assert not out.exists()


def test_one_line_of_gigabytes_takes_no_memory(tmp_path):
    """#249: a CARMEN .gz of a few MB inflating to one line of 1 GiB, and #250: a vehicle odometry.txt of one
    256 MiB line. The line is refused once it passes 1 MiB: the process's peak memory stays near its own size
    (before: 6.2 GB and an OOM kill)."""
    gz = _gz_of_one_line(tmp_path / "b.log.gz", 2**30)
    assert gz.stat().st_size < 16 * 2**20
    v = tmp_path / "v"
    v.mkdir()
    with open(v / "odometry.txt", "wb") as f:
        block = b"1 " * 2**22
        for _ in range(32):
            f.write(block)
    cfg = tmp_path / "v.yaml"
    cfg.write_text(f"source: {{kind: vehicle, path: {v}}}\nmotion: {{model: unicycle}}\n")
    for argv, path in ((["run", "configs/aces.yaml", "--set", f"source.path={gz}"], gz),
                       (["run", str(cfg)], v / "odometry.txt")):
        t0 = time.perf_counter()
        with open(tmp_path / "stderr", "w+") as err:
            p = subprocess.Popen([sys.executable, "-m", "slamcore.cli", *argv, "-o", str(tmp_path / "o")], cwd=ROOT,
                                 stdout=subprocess.DEVNULL, stderr=err)
            _, status, usage = os.wait4(p.pid, 0)
            p.returncode = os.waitstatus_to_exitcode(status)
            err.seek(0)
            line = one_error(p.returncode, err.read(), "line 1 is longer than")
        assert str(path) in line and time.perf_counter() - t0 < 20
        assert usage.ru_maxrss < 1024 * 1024, usage.ru_maxrss  # KiB: the process itself (~300 MB), not the line


def test_a_file_beyond_its_share_of_memory_is_refused(tmp_path, monkeypatch):
    """A text file may hold at most 1/MEMORY_SHARE of the memory the process may use: a plain file larger than
    that is refused before a line is read, a compressed one once its inflated text passes it, in one line naming
    the file, the limit and what set it (exit 2). Through a vehicle table, a CARMEN .gz and a TUM file."""
    import gzip

    from slamcore import memory
    from slamcore.inputs import MEMORY_SHARE

    monkeypatch.setattr(memory, "memory_limit", lambda *a: (64 * 2**20, "MemAvailable"))  # 4 MiB of text
    budget = 64 * 2**20 // MEMORY_SHARE
    v = tmp_path / "v"
    v.mkdir()
    row = "0.000 1.0 0.0\n"
    (v / "odometry.txt").write_text(row * (budget // len(row) + 1))
    cfg = tmp_path / "v.yaml"
    cfg.write_text(f"source: {{kind: vehicle, path: {v}}}\nmotion: {{model: unicycle}}\n")
    line = one_error(*invoke(["run", str(cfg), "-o", str(tmp_path / "o")]), "of text is more than the 4.19 MB")
    assert str(v / "odometry.txt") in line and "MemAvailable" in line
    log = tmp_path / "c.log.gz"
    log.write_bytes(gzip.compress(("ODOM 0 0 0 0 0 0 1.0 host 1.0\n" * (budget // 30 + 10)).encode()))
    line = one_error(*run_carmen(log, tmp_path / "p"), "the text inflated up to line")
    assert str(log) in line and not (tmp_path / "p").exists()
    tum = tmp_path / "big.tum"
    tum.write_text("".join(f"{k}.0 {k} 0 0 0 0 0 1\n" for k in range(budget // 20)))
    line = one_error(*invoke(["eval", str(tum), str(tum)]), "of text is more than")
    assert str(tum) in line


def test_the_share_of_memory_follows_rlimit_as(tmp_path):
    """The budget is the process's own (slamcore.memory.memory_limit, not only MemAvailable): under a 2 GiB
    address space a 300 MB odometry.txt (sparse: no disk) is refused at once, naming RLIMIT_AS."""
    v = tmp_path / "v"
    v.mkdir()
    with open(v / "odometry.txt", "wb") as f:
        f.truncate(300 * 10**6)
    cfg = tmp_path / "v.yaml"
    cfg.write_text(f"source: {{kind: vehicle, path: {v}}}\nmotion: {{model: unicycle}}\n")
    r = _limited(["run", str(cfg), "-o", str(tmp_path / "o")], 2 * 2**30)
    line = one_error(r.returncode, r.stderr, "300 MB of text is more than")
    assert "RLIMIT_AS" in line and str(v / "odometry.txt") in line


def test_carmen_scans_stamped_far_back_are_refused_naming_the_line(tmp_path):
    """#159: sorting is for jitter (the Intel logs' scans go back by up to 0.9 s): a scan stamped more than
    JITTER_S (2 s) before the latest one above it is refused, naming both lines, whether it is stamped too early or
    the one above it too late. Jitter within it is still sorted and said."""
    from slamcore.sources.carmen import JITTER_S

    assert JITTER_S == 2.0
    times = [1000.0 + 0.2 * k for k in range(8)]
    early = times.copy()
    early[5] -= 100.0  # line 6: 901.0, 99.8 s before line 5's 1000.8
    line = one_error(*run_carmen(carmen_log(tmp_path / "e.log", early), tmp_path / "o"), "line 6 is stamped 99.8 s "
                     "before line 5")
    assert "more than the 2 s of jitter" in line and not (tmp_path / "o").exists()
    late = times.copy()
    late[2] += 100.0  # line 3 is 100 s ahead: line 4 falls 99.8 s behind it
    one_error(*run_carmen(carmen_log(tmp_path / "l.log", late), tmp_path / "o"), "line 4 is stamped 99.8 s before "
              "line 3")
    jitter = times.copy()
    jitter[4] -= 0.9  # line 5 before lines 3 and 4: Intel's worst
    code, err = run_carmen(carmen_log(tmp_path / "j.log", jitter), tmp_path / "j")
    assert code == 0 and "sorted its FLASER scans by time (1 of 8" in err, err
    assert np.allclose(tum_times(tmp_path / "j"), sorted(jitter))
    with_odom = tmp_path / "w.log"  # ODOM lines between the scans: the lines named are the file's own
    with_odom.write_text("".join(f"ODOM 0 0 0 0 0 0 {t} host {t}\n{ln}\n" for t, ln in
                                 zip(early, carmen_log(tmp_path / "x.log", early).read_text().splitlines(),
                                     strict=True)))
    one_error(*run_carmen(with_odom, tmp_path / "o"), "line 12 is stamped 99.8 s before line 10")


def test_ordered_times_refuses_a_step_back_beyond_its_tolerance():
    """The rule itself (slamcore.inputs.ordered_times): within `sort` seconds of the latest time above, sorted;
    beyond, one line; without `sort`, any step back is refused."""
    from slamcore.errors import ConfigError
    from slamcore.inputs import ordered_times

    t = np.array([0.0, 1.0, 0.5, 2.0, 3.0])
    assert list(ordered_times(t, "f", sort=0.5)) == [0, 2, 1, 3, 4]
    with pytest.raises(ConfigError, match=r"record 3 of its records is stamped 0.5 s before record 2 .* more than "
                                          r"the 0.4 s"):
        ordered_times(t, "f", sort=0.4)
    with pytest.raises(ConfigError, match=r"line 30 is stamped 0.5 s before line 20"):
        ordered_times(t, "f", sort=0.4, lines=np.array([10, 20, 30, 40, 50]))
    with pytest.raises(ConfigError, match="time goes backwards at record 3"):
        ordered_times(t, "f")


def test_a_repeated_time_in_a_tum_file_is_refused_for_every_caller(tmp_path):
    """#221: two poses at one time are refused (exit 1) naming both lines, wherever a TUM file is read: eval's
    estimate and ground truth, plot's trajectory.tum and groundtruth.tum. The user's files are not changed."""
    out = tmp_path / "run"
    code, err = invoke(["run", "configs/sim.yaml", "--set", "steps=5", "--set", "output.sinks.plot=false",
                        "--set", "output.sinks.mcap=false", "-o", str(out)])
    assert code == 0, err
    rows = [ln for ln in (out / "trajectory.tum").read_text().splitlines() if not ln.startswith("#")]
    dup = tmp_path / "dup.tum"
    dup.write_text("\n".join(rows[:3] + [rows[2]] + rows[3:]) + "\n")  # line 4 repeats line 3
    gt = tmp_path / "gt.tum"
    gt.write_text("\n".join(ln for ln in (out / "groundtruth.tum").read_text().splitlines()
                            if not ln.startswith("#")) + "\n")
    before = dup.read_bytes()
    t3 = float(rows[2].split()[0])
    for argv in (["eval", str(dup), str(gt)], ["eval", str(gt), str(dup)]):
        line = one_error(*invoke(argv), f"line 4: time {t3!r} repeats the time of line 3", exit_code=1)
        assert str(dup) in line
    for name in ("trajectory.tum", "groundtruth.tum"):
        folder = tmp_path / f"plot-{name}"
        import shutil

        shutil.copytree(out, folder)
        lines_ = (folder / name).read_text().splitlines(True)
        k = next(i for i, ln in enumerate(lines_) if not ln.startswith("#")) + 1
        (folder / name).write_text("".join(lines_[:k + 1] + [lines_[k]] + lines_[k + 1:]))
        line = one_error(*invoke(["plot", str(folder), "-o", str(tmp_path / f"fig-{name}")]), "repeats the time of "
                         f"line {k + 1}", exit_code=1)
        assert name in line and not (tmp_path / f"fig-{name}").exists()
    assert dup.read_bytes() == before
    assert invoke(["eval", str(gt), str(gt)])[0] == 0  # distinct times: as before


def test_a_run_folder_or_a_bags_metadata_given_for_a_log_says_which_file_was_meant(cli, tmp_path):
    """`slamcore export RUN` (the run's folder, not its run.mcap) and `slamcore info BAG/metadata.yaml` (a ROS 2
    bag's metadata, not the bag): one line naming the file or folder to give."""
    run = tmp_path / "run"
    assert cli("run", "configs/sim.yaml", "--set", "steps=5", "--set", "output.sinks.plot=false",
               "-o", str(run)).returncode == 0
    r = cli("export", str(run), "--format", "tum", "-o", str(tmp_path / "t.tum"))
    one_error(r.returncode, r.stderr, f"a run's: its log is {run / 'run.mcap'}")
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    r = cli("info", str(tmp_path / "bag" / "metadata.yaml"))
    one_error(r.returncode, r.stderr, f"a ROS 2 bag's metadata: give the bag's folder, {tmp_path / 'bag'}")
