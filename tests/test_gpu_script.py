"""benchmarks/gpu.py, the GPU run of issue 9, works end to end before a GPU is at hand: it refuses a machine without
NVIDIA's OpenCL platform and renderer, and with --any-device times what is here, saving every part."""

import json
import subprocess
import sys

import pytest

from tests.conftest import ROOT


def gpu_py(*args: str, out) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "benchmarks/gpu.py", "--out", str(out), *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=600)


def test_it_refuses_a_machine_without_an_nvidia_gpu(tmp_path):
    pytest.importorskip("pyopencl")
    from slamcore_opencl.device import devices  # names the pip-installed CPU runtime first: the test alone passes

    if any("NVIDIA" in p.name for p, _ in devices()):
        pytest.skip("this machine has NVIDIA's OpenCL platform")
    r = gpu_py("--parts", "check", out=tmp_path)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines()[-1].startswith("gpu.py: the OpenCL platform or the GL renderer is not NVIDIA")


def test_every_part_saves_its_records_table_and_figures(tmp_path):
    pytest.importorskip("pyopencl")
    r = gpu_py("--any-device", "--parts", "sim,sim-step,camera", "--sizes", "16", "--steps", "3", "--repeats", "1",
               "--backends", "numpy,opencl,opengl-fragment", out=tmp_path)
    assert r.returncode == 0, r.stderr
    every, device = {"numpy", "opencl", "opengl-fragment"}, {"opencl", "opengl-fragment"}
    want = {"sim": (every, "block"), "sim-step": (device, "step"), "camera": (every, "block")}
    for part, (backends, sync) in want.items():
        recs = json.loads((tmp_path / f"{part}.json").read_text())
        assert {r["backend"] for r in recs} == backends and {r["sync"] for r in recs} == {sync}
        assert {r["particles"] for r in recs} == {16} and (tmp_path / f"{part}.txt").read_text().startswith("FastSLAM")
        assert (tmp_path / f"{part}.png").read_bytes()[:4] == b"\x89PNG"


def test_the_whole_run_part_runs_victoria_park_as_a_user_does(tmp_path):
    """vp-run: `slamcore run configs/victoria_park.yaml` with its default outputs, a record of its wall time, the
    bytes it moved (summary.json's) and its ATE, per backend and particle count."""
    pytest.importorskip("pyopencl")
    from tests.conftest import dataset, need

    need(dataset("victoria-park"))
    r = gpu_py("--any-device", "--parts", "vp-run", "--vp-particles", "16,32", "--vp-steps", "40",
               "--vp-backends", "opencl", out=tmp_path)
    assert r.returncode == 0, r.stderr
    recs = json.loads((tmp_path / "vp-run.json").read_text())
    assert [(x["backend"], x["particles"], x["steps"]) for x in recs] == [("opencl", 16, 40), ("opencl", 32, 40)]
    for x in recs:
        summary = json.loads((tmp_path / f"vp-opencl-{x['particles']}" / "summary.json").read_text())
        assert x["transfer_bytes"] == summary["transfer_bytes"] > 0 and x["command_wall_s"] > x["run_wall_s"] > 0
        assert (tmp_path / f"vp-opencl-{x['particles']}" / "run.mcap").stat().st_size > 0
    assert (tmp_path / "vp-run.txt").read_text().startswith("Victoria Park, whole runs")
