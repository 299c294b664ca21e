"""The multi-core CPU backend: conformance for 1, 2 and 3 workers, whole runs equal to numpy's to float64
rounding, mixes with numpy both ways, shards crossing in FB5's gather, and a worker that dies."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from slamcore_cpu_mp.backend import CpuMpBackend, pool

from conftest import ROOT
from slamcore.backend import FilterSpec
from slamcore.blocks import BLOCK_NAMES, StepInputs
from slamcore.config import load_config
from slamcore.conformance import assert_conforms
from slamcore.errors import RunError
from slamcore.models import DiffDrive, RangeBearing
from slamcore.run import run
from slamcore.state import PERSISTENT, ParticleSet


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_conformance_for_every_worker_count(workers):
    assert_conforms("cpu_mp", options={"workers": workers})


def whole_run(config: str, assignment: dict[str, str], workers: int = 2, steps: int = 300):
    sets = [f"source.steps={steps}", "output.sinks.plot=false", "output.sinks.mcap=false",
            f"backends.options.cpu_mp.workers={workers}", *(f"backends.{b}={n}" for b, n in assignment.items())]
    return run(load_config(config, sets), progress=False, keep=PERSISTENT)


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_a_whole_simulator_run_equals_numpys_to_rounding(workers):
    ref = whole_run("configs/sim.yaml", {})
    got = whole_run("configs/sim.yaml", {b: "cpu_mp" for b in BLOCK_NAMES}, workers)
    assert got.summary.resamples == ref.summary.resamples > 0  # FB5 gathered across the shards
    np.testing.assert_allclose(got.estimate, ref.estimate, rtol=0, atol=1e-9)
    final = got.particles.fetch("pose", "log_weight", "lm_mean", "lm_cov", "lm_id")
    for name in ("pose", "log_weight", "lm_mean", "lm_cov"):
        np.testing.assert_allclose(final[name], ref.particles[name], rtol=0, atol=1e-9, err_msg=name)
    assert np.array_equal(final["lm_id"], ref.particles["lm_id"])


@pytest.mark.parametrize("mix", ["FB3 on cpu_mp", "all but FB3 on cpu_mp"])
def test_mixes_with_numpy_equal_all_numpy(mix):
    assignment = {"FB3": "cpu_mp"} if mix == "FB3 on cpu_mp" else {b: "cpu_mp" for b in BLOCK_NAMES if b != "FB3"}
    ref = whole_run("configs/sim.yaml", {}, steps=200)
    got = whole_run("configs/sim.yaml", assignment, steps=200)
    np.testing.assert_allclose(got.estimate, ref.estimate, rtol=0, atol=1e-9)


def test_the_camera_model_runs_on_cpu_mp_as_on_numpy():
    ref = whole_run("configs/sim_camera_points.yaml", {}, steps=60)
    got = whole_run("configs/sim_camera_points.yaml", {b: "cpu_mp" for b in BLOCK_NAMES}, steps=60)
    np.testing.assert_allclose(got.estimate, ref.estimate, rtol=0, atol=1e-9)


def test_a_worker_that_dies_stops_the_block_at_once():
    M = 64
    spec = FilterSpec(particles=M, capacity=4, motion=DiffDrive(), measurement=RangeBearing())
    b = CpuMpBackend({"workers": 2})
    b.bind(spec, ParticleSet(M, 4))
    inp = StepInputs(0, 0.1, np.array([[0.1, 0.1, 0.1]]), np.zeros((0, 2)), None)
    b.begin_step(inp)
    b.compute("FB1", inp)
    victim = pool(1).procs[0]  # shard 1's worker (shard 0 runs in this process)
    os.kill(victim.pid, signal.SIGKILL)
    victim.join(5)
    t0 = time.perf_counter()
    with pytest.raises(RunError, match=r"cpu_mp: worker 1 \(pid \d+\) died during FB1"):
        b.compute("FB1", inp)
    assert time.perf_counter() - t0 < 5
    b.close()
    assert pool(1).alive()  # the next run gets a new pool


def test_a_run_whose_worker_is_killed_fails_with_one_line_and_keeps_its_log(tmp_path):
    code = f"""
import os, signal, sys, threading, time
from slamcore_cpu_mp import backend
from slamcore.cli import main

def kill():
    while not backend._POOLS:
        time.sleep(0.05)
    time.sleep(2.0)
    os.kill(next(iter(backend._POOLS.values())).procs[0].pid, signal.SIGKILL)

threading.Thread(target=kill, daemon=True).start()
sys.exit(main(["run", "configs/sim.yaml", "--out", {str(tmp_path)!r}, "--set", "backends.default=cpu_mp",
               "--set", "filter.particles=2000", "--set", "output.sinks.plot=false"]))
"""
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 1, r.stderr
    assert time.perf_counter() - t0 < 120
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "cpu_mp: worker 1" in lines[0] and "died" in lines[0], r.stderr
    from slamcore.record.reader import read_log

    assert sum(1 for _ in read_log(tmp_path / "run.mcap").steps()) > 0  # the steps before it are in the log


@pytest.mark.parametrize("option,message", [
    ("workers=0", "backends.options.cpu_mp.workers: Input should be greater than or equal to 1 (got 0)"),
    ("workers=two", "backends.options.cpu_mp.workers: Input should be a valid integer (got 'two')"),
    ("workrs=2", "unknown key 'backends.options.cpu_mp.workrs' (allowed here: workers, force_workers, stall_s)")])
def test_a_bad_worker_option_is_one_line(cli, option, message):
    r = cli("run", "configs/sim.yaml", "--set", "backends.default=cpu_mp", "--set", f"backends.options.cpu_mp.{option}",
            "--set", "source.steps=3")
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr, r.stderr
