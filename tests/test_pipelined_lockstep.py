"""The pipelined mode (`backends.sync: step`) against the synchronised one (`sync: block`) on the same device
backend, in lockstep on real data: Victoria Park's laser log, whose observation counts change from step to step (2
to 12 trees), as it is and with a 16-slot map that fills. Each step the two sessions see the same observations; the
estimate and the blocks' outputs must agree exactly, and every 25 steps every field of the particle set, bit for
bit: the pipelined mode only changes when the host waits (one fused FB1-FB4 launch, FB5 decided on the device,
outputs read at the step's end), never what is computed. Each session keeps its own resident state; only the
estimate's pose and log weight are read back every step, as in a run. A planted defect that a single block's
conformance cannot see (the pipelined FB5 resampling whatever N_eff says) fails it.

Issue 31 reported 62 m against 1.7 m on Intel's CPU runtime here (the fused kernel called the blocks' kernels, which
that runtime miscompiled; fixed in 618c534). CI's CPU OpenCL runs this file."""

from __future__ import annotations

import numpy as np
import pytest
from test_conformance_lockstep import available

from conftest import dataset, need
from slamcore import BLOCK_NAMES, FIELDS
from slamcore.config import load_config
from slamcore.plugins import get_registry
from slamcore.session import Session

VP = dataset("victoria-park")
EVERY = 25  # steps between whole-state comparisons


def vp(steps: int, sync: str, *more: str):
    return load_config("configs/victoria_park.yaml", [f"source.path={need(VP)}", f"steps={steps}",
                                                       "filter.particles=64", f"backends.sync={sync}",
                                                       "output.sinks.plot=false", *more])


def step_mismatches(k: int, a, b, sched_a=None, sched_b=None) -> list[str]:
    """What differs between two runs' records of step k: the estimate and the blocks' outputs exactly, and with
    both schedulers given every field of the particle set, bit for bit."""
    bad = [f"step {k}: estimate {a.pose} against {b.pose}"] if not np.array_equal(a.pose, b.pose) else []
    for key in ("removed", "map_drops", "neff", "resampled"):
        if a.outputs.get(key) != b.outputs.get(key):
            bad.append(f"step {k}: {key} {a.outputs.get(key)!r} against {b.outputs.get(key)!r}")
    if sched_a is not None:
        fa, fb = sched_a.fetch(*FIELDS), sched_b.fetch(*FIELDS)
        bad += [f"step {k}: field {n} differs" for n in FIELDS if not np.array_equal(fa[n], fb[n])]
    return bad


def lockstep(steps: int, backend: str, options: dict, *more: str, pipelined_cls=None) -> tuple[list[str], list]:
    """Run `backend` synchronised and pipelined side by side; returns (mismatches, observation count a step)."""
    reg = get_registry()
    cls = reg.backend(backend)
    block = Session(vp(steps, "block", *more), reg, assignment=dict.fromkeys(BLOCK_NAMES, cls(options)))
    piped = (pipelined_cls or cls)(options)
    step = Session(vp(steps, "step", *more), reg, assignment=dict.fromkeys(BLOCK_NAMES, piped), source=block.source)
    assert block.scheduler.sync == "block" and step.scheduler.sync == "step"
    bad: list[str] = []
    counts = []
    try:
        for k, raw in block.steps():
            a_in, b_in = block.predict(k, raw), step.predict(k, raw)
            a = block.update(raw, a_in)
            b = step.update(raw, b_in, a.observations)
            counts.append(a.inputs.K)
            bad += step_mismatches(k, b, a, step.scheduler if k % EVERY == EVERY - 1 else None, block.scheduler)
            if len(bad) > 20:
                break
    finally:
        block.close()
        step.close()
    return bad, counts


CASES = {"opencl": ("opencl", {}), "opengl-compute": ("opengl", {"mode": "compute"})}


@pytest.mark.parametrize("key", list(CASES))
@pytest.mark.parametrize("more", [(), ("filter.map_capacity=16",)], ids=["as-is", "full-map"])
def test_the_pipelined_mode_is_the_synchronised_one_on_victoria_park(key, more):
    name, options = CASES[key]
    available(name)
    bad, counts = lockstep(300, name, options, *more)
    assert not bad, f"{len(bad)} mismatches, first: " + "; ".join(bad[:3])
    # the observation counts this is about: from a few trees a step to many
    assert len(counts) == 300 and len(set(counts)) >= 6 and max(counts) - min(counts) >= 6, counts


@pytest.mark.parametrize("steps, more", [
    (100, ("filter.particles=1000",)),
    (50, ("filter.particles=5000", "filter.resampling.scheme=multinomial", "filter.map_capacity=64")),
    (100, ("filter.particles=700", "filter.resampling.scheme=stratified", "filter.resampling.threshold=0.9"))],
    ids=["1000", "5000-multinomial", "700-stratified"])
def test_the_one_group_fb5_is_the_multi_group_one(steps, more):
    """Pipelined OpenCL runs FB5 up to 16 384 particles as one work-group (resample_one_group), the synchronised
    mode as its ten launches over several groups (4, 20 and 3 here); the sums are added in the same order, so the
    two agree bit for bit, and at 5000 particles the estimate's reduction uses the max FB5 left."""
    available("opencl")
    bad, _ = lockstep(steps, "opencl", {}, *more)
    assert not bad, f"{len(bad)} mismatches, first: " + "; ".join(bad[:3])


def test_a_pipelined_fb5_that_ignores_neff_fails_the_lockstep():
    available("opencl")
    cls = get_registry().backend("opencl")

    class AlwaysResamples(cls):
        def resample_decision(self, read_neff):
            out, bound = super().resample_decision(read_neff)
            return out, (float("inf") if self.pipelined else bound)

    bad, _ = lockstep(100, "opencl", {}, pipelined_cls=AlwaysResamples)
    assert bad and any("field" in b or "estimate" in b for b in bad), bad
