"""Whole runs in lockstep with the reference (`slamcore.conformance.lockstep_run`): every backend on 300 steps of
`configs/sim.yaml` (observation counts from 2 to 15 a step, the map growing to 70 landmarks, resampling at
N_eff < M / 2) and of UTIAS robot 1, each step compared from the candidate's own state, field by field; and
a case that the block-by-block suite cannot see (a backend keeping a stale copy of a step's inputs) fails here."""

import os

import pytest

from conftest import dataset, need
from slamcore.config import load_config
from slamcore.conformance import assert_lockstep, lockstep_run, run_suite
from slamcore.plugins import get_registry

STEPS = 300
UTIAS = dataset("utias-mrclam", "MRCLAM_Dataset6")
#: (backend, options): every backend CI has (OpenCL on its CPU runtime, OpenGL in both modes on llvmpipe, cpu_mp)
CANDIDATES = {
    "cpu_mp": ("cpu_mp", {}),
    "opencl": ("opencl", {}),
    "opengl-compute": ("opengl", {"mode": "compute"}),
    "opengl-fragment": ("opengl", {"mode": "fragment"}),
}


def sim(steps: int = STEPS):
    return load_config("configs/sim.yaml", [f"source.steps={steps}", "filter.particles=64"])


def available(name: str):
    reg = get_registry()
    if name not in reg.backends:
        pytest.skip(f"backend {name} is not installed")
    a = reg.backend(name).availability()
    if not a.ok:
        if os.environ.get("CI"):
            pytest.fail(f"{name} is not available in CI: {a.reason}")
        pytest.skip(a.reason)


@pytest.mark.parametrize("key", list(CANDIDATES))
def test_a_whole_simulator_run_matches_the_reference_step_by_step(key):
    name, options = CANDIDATES[key]
    available(name)
    r = assert_lockstep(sim(), name, STEPS, options=options)
    assert r.steps == STEPS and r.observations > 2000
    assert r.flipped < 1e-3, r.flipped


@pytest.mark.parametrize("key", list(CANDIDATES))
def test_a_utias_stretch_matches_the_reference_step_by_step(key):
    """Real data: robot 1 of UTIAS Dataset 6, 300 steps (0 to 4 sightings a step, wrong barcodes gated, the
    20-slot map filling)."""
    name, options = CANDIDATES[key]
    available(name)
    cfg = load_config("configs/utias.yaml", [f"source.path={need(UTIAS)}", "filter.particles=64"])
    r = assert_lockstep(cfg, name, STEPS, options=options)
    assert r.steps == STEPS and r.observations > 100, r.observations


def test_the_reference_is_in_lockstep_with_itself():
    r = lockstep_run(sim(60), "numpy", 60)
    assert r.passed and r.flipped == 0 and all(v == 0 for v in r.worst.values()), r


def test_a_stale_copy_of_the_observations_fails_the_lockstep_not_the_block_suite():
    """A fragment mode that re-sends the observations only when their count changes (a cache keyed on K, not on
    the step) passes every block from a fresh state, and fails a whole run."""
    available("opengl")
    from slamcore_opengl.fragment import FragmentMode

    class StaleObservations(FragmentMode):
        def _observations(self, inp):
            if getattr(self, "stale_k", None) == inp.K:
                return
            self.stale_k = inp.K
            self.sent = None
            super()._observations(inp)

    assert all(r.passed for r in run_suite(StaleObservations, options={"mode": "fragment"}))
    r = lockstep_run(sim(60), StaleObservations, 60, options={"mode": "fragment"})
    assert not r.passed and any("differs" in f for f in r.failures), r.failures[:3]
