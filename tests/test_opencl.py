"""The OpenCL backend on PoCL: the conformance suite, the generator on the device, FB5's reductions at 2^20
particles, every single-block swap in lockstep with the reference, whole runs, and a missing device."""

import os

import numpy as np
import pytest

from conftest import dataset, lockstep, need  # noqa: E402
from slamcore import rng
from slamcore.backend import FilterSpec
from slamcore.blocks import BLOCK_NAMES, StepInputs
from slamcore.config import load_config
from slamcore.conformance import assert_conforms
from slamcore.errors import ConfigError
from slamcore.models import DiffDrive, RangeBearing
from slamcore.state import PERSISTENT, ParticleSet

pytest.importorskip("pyopencl")
from slamcore_opencl import device as cldevice  # noqa: E402
from slamcore_opencl.backend import OpenCLBackend  # noqa: E402

UTIAS = dataset("utias-mrclam", "MRCLAM_Dataset6")


@pytest.fixture(scope="module", autouse=True)
def device_present():
    if not cldevice.availability().ok:
        if os.environ.get("CI"):
            pytest.fail(f"no OpenCL device in CI: {cldevice.availability().reason}")
        pytest.skip(cldevice.availability().reason)


def bound(M: int, L: int = 4, **kw) -> tuple[OpenCLBackend, ParticleSet]:
    spec = FilterSpec(particles=M, capacity=L, motion=DiffDrive(), measurement=RangeBearing(), **kw)
    st = ParticleSet(M, L)
    b = OpenCLBackend({})
    b.bind(spec, st)
    return b, st


def test_conformance_on_pocl():
    assert_conforms("opencl")


def test_the_generator_on_the_device_is_the_reference_bit_for_bit():
    import pyopencl as cl

    b, _ = bound(8)
    r = np.random.default_rng(3)
    counters = r.integers(0, 2**32, (100_000, 4), dtype=np.uint64).astype(np.uint32)
    counters[:4] = [[0, 0, 0, 0], [2**32 - 1] * 4, [5, 0, 5, 7], [1, 2, 3, 4]]
    key = rng.seed_key(0x123456789ABCDEF)
    out = np.empty_like(counters)
    dc = cl.Buffer(b.ctx, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR, hostbuf=counters)
    do = cl.Buffer(b.ctx, cl.mem_flags.WRITE_ONLY, out.nbytes)
    b.k["rng_words"](b.queue, (len(counters),), None, dc, do, np.uint32(key[0]), np.uint32(key[1]),
                     np.int32(len(counters)))
    cl.enqueue_copy(b.queue, out, do)
    assert np.array_equal(out, rng.philox4x32_10(counters, key))


def test_weights_neff_and_resampling_at_2_to_the_20_particles():
    """Log weights spread over 40 nats: the float32 reductions against float64 sums of the same float32 inputs."""
    from slamcore.reference.resample import ancestors, effective_sample_size, normalize

    M = 2**20
    b, st = bound(M, L=1, resampling_threshold=1.0)
    lw = np.random.default_rng(1).normal(0, 8, M).astype(np.float32).astype(np.float64)
    st["log_weight"] = lw
    b.upload("log_weight", lw)
    b.begin_step(StepInputs(3, 0.0, np.zeros((0, 3)), np.zeros((0, 2))))
    out = b.compute("FB5", StepInputs(3, 0.0, np.zeros((0, 3)), np.zeros((0, 2))))
    want = normalize(lw)
    w = np.exp(want)
    assert out["resampled"]
    assert abs(out["neff"] - effective_sample_size(w)) / effective_sample_size(w) < 1e-4
    u = rng.uniforms(0, 3, "FB5", np.zeros(1, np.uint32))[:, 0]
    same = np.mean(b.download("ancestor") == ancestors("systematic", w, u))
    assert same > 0.999, same  # a position within float32 rounding of a cumulative sum may go either way
    assert np.allclose(b.download("log_weight"), -np.log(M))


@pytest.mark.parametrize("block", BLOCK_NAMES)
@pytest.mark.parametrize("where", ["block on opencl", "the others on opencl"])
def test_every_single_block_swap_matches_the_reference_step_by_step(block, where):
    cfg = load_config("configs/sim.yaml", ["source.steps=40"])
    others = [b for b in BLOCK_NAMES if b != block]
    mixed = {block: "opencl"} if where == "block on opencl" else {b: "opencl" for b in others}
    worst, flipped = lockstep(cfg, mixed, 40)
    # float32 against float64: poses, log weights and landmarks within 2e-3 (metres, nats) on every particle
    # whose FB5 ancestor agrees; a near-tie in the cumulative weights may pick another ancestor for a few
    assert worst < 2e-3 and flipped < 0.01, (worst, flipped)


def test_a_whole_simulator_run_on_opencl_beats_dead_reckoning(cli, tmp_path):
    r = cli("run", "configs/sim.yaml", "--out", str(tmp_path), "--set", "backends.default=opencl",
            "--set", "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr
    import json

    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["backends"]["FB3"] == "opencl"
    assert s["ate_rmse_m"] < 0.25 * s["dead_reckoning_ate_rmse_m"]


def test_utias_robot1_on_opencl_as_on_numpy(cli, tmp_path):
    need(UTIAS)
    import json

    ate = {}
    for b in ("numpy", "opencl"):
        r = cli("run", "configs/utias.yaml", "--out", str(tmp_path / b), "--set", f"source.path={UTIAS}",
                "--set", "source.duration_s=120", "--set", f"backends.default={b}", "--set", "output.sinks.plot=false")
        assert r.returncode == 0, r.stderr
        s = json.loads((tmp_path / b / "summary.json").read_text())
        ate[b] = (s["ate_se2_aligned_rmse_m"], s["ate_rmse_m"], s["dead_reckoning_ate_rmse_m"])
    # the first 120 s, seed 1 (2026-12-17): aligned 0.111 m on both, unaligned 0.431 m, dead reckoning 0.605 m. The
    # float32 run may part from the float64 one at a near-tie, so this is the accuracy of another draw, not a copy
    assert ate["opencl"][0] < 0.25 and ate["opencl"][1] < ate["opencl"][2]
    assert ate["opencl"][0] < 1.25 * ate["numpy"][0] + 0.05, ate


def test_a_device_that_is_not_there_is_named(cli):
    with pytest.raises(ConfigError, match="no device matches platform 'nosuch'"):
        cldevice.choose(platform="nosuch")
    r = cli("run", "configs/sim.yaml", "--set", "backends.default=opencl", "--set",
            "backends.options.opencl.platform=nosuch", "--set", "source.steps=5")
    assert r.returncode == 2 and "no device matches platform 'nosuch'" in r.stderr
    assert "Traceback" not in r.stderr


def test_no_opencl_platform_makes_the_backend_unavailable(monkeypatch):
    """With no platform (pyopencl finds none), `available` is false with the reason, and a config that asks for
    opencl fails with it: one line, exit 2."""
    import subprocess
    import sys

    from conftest import ROOT

    monkeypatch.setattr(cldevice, "devices", lambda: [])
    a = cldevice.availability()
    assert not a.ok and "no OpenCL platform" in a.reason
    code = ("import sys; from slamcore_opencl import device; device.devices = lambda: []; "
            "from slamcore.cli import main; sys.exit(main(['run', 'configs/sim.yaml', "
            "'--set', 'backends.default=opencl', '--set', 'source.steps=5']))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 2, r.stderr
    assert "backend 'opencl' cannot run here: no OpenCL platform or device found" in r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("config", ["configs/sim_camera_points.yaml", "configs/sim_camera.yaml"])
def test_the_camera_model_on_opencl_matches_the_reference_step_by_step(config):
    """Inverse-depth landmarks (known ids on the point world; the rendered world's adapter matches against the
    best particle's map, read back one particle at a time): every block on opencl, 30 steps in lockstep."""
    cfg = load_config(config, ["source.steps=30", "filter.particles=64"])
    worst, flipped = lockstep(cfg, {b: "opencl" for b in BLOCK_NAMES}, 30)
    assert worst < 2e-3 and flipped < 0.01, (worst, flipped)


def test_a_camera_run_on_opencl_is_as_accurate_as_on_numpy(cli, tmp_path):
    import json

    ate = {"numpy": [], "opencl": []}
    for b in ate:
        for seed in (1, 2, 3):
            out = tmp_path / f"{b}-{seed}"
            r = cli("run", "configs/sim_camera_points.yaml", "--out", str(out), "--set", "source.steps=200",
                    "--set", f"backends.default={b}", "--set", f"seed={seed}", "--set", "output.sinks.plot=false",
                    "--set", "output.sinks.mcap=false")
            assert r.returncode == 0, r.stderr
            s = json.loads((out / "summary.json").read_text())
            assert s["backends"]["FB3"] == b
            assert s["ate_rmse_m"] < 0.25 * s["dead_reckoning_ate_rmse_m"], (b, seed, s["ate_rmse_m"])
            ate[b].append(s["ate_rmse_m"])
    # other draws of the same filter (the float32 run leaves the float64 one at a near-tie, and one seed's ATE
    # varies 2.5x between such draws): as good over three seeds, within 25%
    assert np.mean(ate["opencl"]) < 1.25 * np.mean(ate["numpy"]) + 0.02, ate


def _run(sync: str, steps: int, extra: tuple[str, ...] = (), keep=PERSISTENT):
    from slamcore.run import run

    cfg = load_config("configs/sim.yaml", [f"source.steps={steps}", "backends.default=opencl", f"backends.sync={sync}",
                                           "output.sinks.plot=false", "output.sinks.mcap=false", *extra])
    return run(cfg, out=None, progress=False, keep=keep)


def test_a_pipelined_step_is_the_same_filter_in_one_fused_launch():
    """backends.sync: step holds FB1-FB4 and launches them as one fused_step, decides FB5 on the device and reads
    its outputs back at the step's end: the same trajectory, maps and outputs as finishing every block."""
    a, b = _run("block", 120), _run("step", 120)
    assert np.array_equal(a.estimate, b.estimate)
    assert np.array_equal(a.particles["lm_mean"], b.particles["lm_mean"])
    assert a.summary.resamples == b.summary.resamples > 0
    stats = b.stats
    # one fused launch a step, but the first: the map's first upload comes between FB1 and association
    assert len(stats["FB1-FB4"].device_s) == 119 and len(stats["FB2"].device_s) == 1
    assert b.summary.map_drops == a.summary.map_drops


def test_a_full_map_stops_a_pipelined_run_as_a_synchronised_one(cli, tmp_path):
    for sync in ("block", "step"):
        r = cli("run", "configs/sim.yaml", "--out", str(tmp_path / sync), "--set", "backends.default=opencl",
                "--set", f"backends.sync={sync}", "--set", "filter.map_capacity=4", "--set", "filter.map_full=error",
                "--set", "output.sinks.plot=false", "--set", "source.steps=50")
        assert r.returncode == 1 and "map" in r.stderr and "Traceback" not in r.stderr, (sync, r.stderr)


def test_the_end_of_a_run_reads_back_the_best_map_and_the_poses_not_every_map():
    """A device run's end keeps the poses, the log weights and the best particle's map (what the outputs hold):
    the bytes its last read moves are those, not every particle's map; the best map is the one the whole final
    set holds, and another field of every particle is one line saying how to keep it."""
    from slamcore.errors import RunError
    from slamcore.run import FINAL

    whole, lean = _run("block", 30), _run("block", 30, keep=FINAL)
    assert np.array_equal(whole.estimate, lean.estimate)
    M, C = lean.particles.spec.particles, lean.particles.spec.capacity
    end = lean.stats["readback"].transfer_bytes[-2:]  # keep_final: pose + log_weight, then the best map's rows
    assert 0 < sum(end) <= M * (3 + 1) * 4 + C * (2 + 4 + 1 + 1 + 8 + 4) * 4, end
    assert sum(whole.stats["readback"].transfer_bytes[-2:]) > M * C * 4  # every map, as before
    for a, b in zip(whole.particles.best_map(), lean.particles.best_map(), strict=True):
        assert np.array_equal(a, b)
    with pytest.raises(RunError, match=r"^'lm_mean' of every particle was not kept after the run .*keep="):
        lean.particles.fetch("lm_mean")
