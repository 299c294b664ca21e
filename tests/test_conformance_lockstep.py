"""Whole runs in lockstep with the reference (`slamcore.conformance.lockstep_run`): every backend on
`configs/sim.yaml` (as it is, and with a full map under maximum likelihood) and on UTIAS robot 1, each step
compared from the candidate's own state, field by field; and a case that the block-by-block suite cannot see (a
backend keeping a stale copy of a step's inputs) fails here."""

import os

import pytest

from conftest import dataset, need
from slamcore.config import load_config
from slamcore.conformance import assert_lockstep, lockstep_run, run_suite
from slamcore.plugins import get_registry

UTIAS = dataset("utias-mrclam", "MRCLAM_Dataset6")
#: (backend, options): every backend CI has (OpenCL on its CPU runtime, OpenGL in both modes on llvmpipe, cpu_mp)
CANDIDATES = {
    "cpu_mp": ("cpu_mp", {}),
    "opencl": ("opencl", {}),
    "opengl-compute": ("opengl", {"mode": "compute"}),
    "opengl-fragment": ("opengl", {"mode": "fragment"}),
}
FLOAT32 = [k for k in CANDIDATES if k != "cpu_mp"]  # cpu_mp runs the reference's own float64 code on shards


def sim(steps: int, *more: str):
    return load_config("configs/sim.yaml", [f"source.steps={steps}", "filter.particles=32", *more])


def available(name: str):
    reg = get_registry()
    if name not in reg.backends:
        pytest.skip(f"backend {name} is not installed")
    a = reg.backend(name).availability()
    if not a.ok:
        if os.environ.get("CI"):
            pytest.fail(f"{name} is not available in CI: {a.reason}")
        pytest.skip(a.reason)


def run(key: str, cfg, steps: int):
    name, options = CANDIDATES[key]
    available(name)
    r = assert_lockstep(cfg, name, steps, options=options)
    assert r.steps == steps and r.flipped < 1e-3, (r.steps, r.flipped)
    return r


@pytest.mark.parametrize("key", list(CANDIDATES))
def test_a_simulator_run_matches_the_reference_step_by_step(key):
    """configs/sim.yaml as it is, 150 steps: 8 to 15 observations a step, the map growing to 31 landmarks,
    resampling at N_eff < M / 2 on about a sixth of the steps."""
    assert run(key, sim(150), 150).observations > 1200


@pytest.mark.parametrize("key", FLOAT32)
def test_a_full_map_under_maximum_likelihood_matches_the_reference_step_by_step(key):
    """A 16-slot map that fills (new landmarks replace the least seen) under maximum-likelihood association."""
    cfg = sim(120, "filter.map_capacity=16", "filter.association.method=ml")
    assert run(key, cfg, 120).observations > 1000


@pytest.mark.parametrize("key", FLOAT32)
def test_a_utias_stretch_matches_the_reference_step_by_step(key):
    """Real data: robot 1 of UTIAS Dataset 6, 150 steps, 0 to 4 sightings a step, none on many."""
    cfg = load_config("configs/utias.yaml", [f"source.path={need(UTIAS)}", "filter.particles=32"])
    assert run(key, cfg, 150).observations > 60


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
