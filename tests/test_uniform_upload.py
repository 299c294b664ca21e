"""A session's first upload (issue 31): its initial state holds the same value in every particle, so a device
backend is sent one particle's value and repeats it on the device (`Backend.upload_uniform`), instead of the whole
set (2.5 GB at 2^20 particles, 6.5 s of host conversion on the H200's machine). The device copy must equal what a
whole upload gives, bit for bit, and the bytes sent are one fill value per run of equal elements."""

from __future__ import annotations

import numpy as np
import pytest
from test_conformance_lockstep import available

from slamcore import BLOCK_NAMES, PERSISTENT
from slamcore.config import load_config
from slamcore.device import UNIFORM_RUNS, uniform_runs
from slamcore.plugins import get_registry
from slamcore.session import Session
from slamcore.state import set_bytes


def test_uniform_runs_are_the_runs_of_equal_elements():
    runs = uniform_runs(np.array([[0.0, 0.0], [1.5, 1.5], [1.5, -1.0]]), np.float32)
    assert [(a, b, float(v)) for a, b, v in runs] == [(0, 2, 0.0), (2, 5, 1.5), (5, 6, -1.0)]
    assert all(v.dtype == np.float32 for _, _, v in runs)
    # by bit pattern: -0.0 is a run of its own (a fill of 0.0 would lose its sign)
    assert [(a, b) for a, b, _ in uniform_runs(np.array([0.0, -0.0, -0.0]), np.float32)] == [(0, 1), (1, 3)]
    assert uniform_runs(np.arange(UNIFORM_RUNS, dtype=np.int32), np.int32) is not None
    assert uniform_runs(np.arange(UNIFORM_RUNS + 1, dtype=np.int32), np.int32) is None
    assert uniform_runs(np.zeros((0, 3)), np.float32) == []


CASES = {"opencl": ("opencl", {}), "opengl-compute": ("opengl", {"mode": "compute"})}


def session(name: str, options: dict, particles: int) -> Session:
    reg = get_registry()
    cfg = load_config("configs/sim.yaml", [f"filter.particles={particles}", "filter.map_capacity=24", "steps=3",
                                           "output.sinks.plot=false"])
    return Session(cfg, reg, assignment=dict.fromkeys(BLOCK_NAMES, reg.backend(name)(options)))


@pytest.mark.parametrize("key", list(CASES))
def test_the_device_copy_of_a_uniform_upload_is_the_whole_upload(key):
    name, options = CASES[key]
    available(name)
    s = session(name, options, 300)
    try:
        backend, st = s.scheduler.assignment["FB1"], s.state
        for field in PERSISTENT:
            host = st[field]
            sent = backend.upload_uniform(field, host)
            if not host.size:  # a field of no elements here (the camera's anchors, descriptors)
                assert not sent, field
                continue
            size = backend.device_nbytes(field, st) // host.size  # the device's element: 4 or 8 bytes
            runs = uniform_runs(host[0], np.dtype(f"{'i' if host.dtype.kind in 'iu' else 'f'}{size}"))
            assert sent == size * len(runs), field
            np.testing.assert_array_equal(backend.download(field), host.astype(np.float32).astype(host.dtype))
        # a row of more runs than fills pay for: the whole upload, and the same device copy
        many = np.broadcast_to(np.arange(st["lm_cov"][0].size, dtype=float).reshape(st["lm_cov"][0].shape),
                               st["lm_cov"].shape)
        assert backend.upload_uniform("lm_cov", many) is None
        np.testing.assert_array_equal(backend.download("lm_cov"), many)
    finally:
        s.close()


@pytest.mark.parametrize("key", list(CASES))
def test_a_sessions_first_step_sends_one_particle_not_the_set(key):
    name, options = CASES[key]
    available(name)
    m = 4096
    s = session(name, options, m)
    try:
        k, raw = next(iter(s.steps()))
        s.update(raw, s.predict(k, raw))
        first = sum(st.transfer_bytes[0] for st in s.scheduler.stats.values() if st.transfer_bytes)
    finally:
        s.close()
    whole = set_bytes(m, 24, float_dtype=np.float32)  # what uploading the set would have sent
    assert first < 0.01 * whole, (first, whole)
