"""A sensor adapter that matches on the best particle (the camera's) reads one particle's fields: every backend
that holds its own copy sends that particle's entries (`Backend.download_particle`), not the whole map."""

import json
import os

import numpy as np
import pytest

from slamcore.backend import FilterSpec
from slamcore.models import Camera, DiffDrive
from slamcore.plugins import get_registry
from slamcore.state import ParticleSet

BACKENDS = [("opencl", {}), ("opengl", {}), ("opengl", {"mode": "fragment"}),
            ("opengl", {"mode": "fragment", "max_texture_size": 20}), ("cpu_mp", {})]
IDS = ["opencl", "opengl-compute", "opengl-fragment", "opengl-fragment-wrapped", "cpu_mp"]


def available(name: str):
    if name == "opencl":
        pytest.importorskip("pyopencl")
    cls = get_registry().backend(name)
    a = cls.availability()
    if not a.ok:
        if os.environ.get("CI"):
            pytest.fail(f"{name} unavailable in CI: {a.reason}")
        pytest.skip(a.reason)
    return cls


@pytest.mark.parametrize("name,options", BACKENDS, ids=IDS)
def test_one_particles_entries_come_back_alone(name, options):
    M = 37
    spec = FilterSpec(particles=M, capacity=5, motion=DiffDrive(), measurement=Camera())
    b = available(name)(options)
    b.bind(spec, ParticleSet(M, 5, 3, anchor_dim=3))
    gen = np.random.default_rng(0)
    for field in ("lm_cov", "lm_id", "pose", "pose_cov", "log_weight", "lm_anchor", "lm_mean", "lm_count"):
        shape, dtype = b.state[field].shape, b.state[field].dtype
        v = (gen.normal(size=shape) if dtype.kind == "f" else gen.integers(-1, 100, shape)).astype(dtype)
        b.upload(field, v)
        for m in (0, 5, M - 1):
            row = b.download_particle(field, m)
            assert row.shape == v.shape[1:] and row.dtype == v.dtype
            np.testing.assert_allclose(row, v[m], rtol=1e-6)
    b.close()


@pytest.mark.parametrize("name,mode", [("opencl", None), ("opengl", "compute"), ("opengl", "fragment")],
                         ids=["opencl", "opengl-compute", "opengl-fragment"])
def test_the_camera_adapter_moves_one_particles_map_a_step(cli, tmp_path, name, mode):
    available(name)
    M, L, steps = 256, 400, 30
    r = cli("run", "configs/sim_camera.yaml", "--out", str(tmp_path), "--set", f"source.steps={steps}",
            "--set", f"backends.default={name}", "--set", "output.sinks.plot=false", "--set", "output.sinks.mcap=false",
            *(["--set", f"backends.options.opengl.mode={mode}"] if mode else []))
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    whole_map = M * L * (3 + 9 + 3) * 4  # lm_mean, lm_cov, lm_anchor in float32: what a full download would move
    assert s["transfer_bytes"] / steps < 0.05 * whole_map, s["transfer_bytes_by_block"]
    assert s["matches"] > 0 and s["backends"]["FB3"] == name
