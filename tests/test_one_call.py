"""One call a step (`Backend.compute_step`, docs/architecture.md "One call a step"): without a sensor, a step whose
blocks all run on one device backend under `backends.sync: step` goes to that backend in one call, from the second
step on (the first uploads the initial state block by block). Its answer must be the blocks' own, so each device
backend is run both ways side by side on Victoria Park's laser log (2 to 12 trees a step): the estimate and the
blocks' outputs every step, and every field of the particle set every 20 steps, bit for bit. The way back (a
backend that returns None runs its blocks one by one) and a plugin's wrong answer (one line naming it) are tested
too."""

from __future__ import annotations

import numpy as np
import pytest
from test_conformance_lockstep import available
from test_particle_summary import failure_line
from test_pipelined_lockstep import step_mismatches

from conftest import dataset, need
from slamcore import BLOCK_NAMES, Deferred
from slamcore.blocks import ONE_CALL
from slamcore.config import load_config
from slamcore.plugins import get_registry
from slamcore.session import Session

VP = dataset("victoria-park")
EVERY = 20


def _vp(steps: int, particles: int, *more: str):
    return load_config("configs/victoria_park.yaml", [f"source.path={need(VP)}", f"steps={steps}",
                                                       f"filter.particles={particles}", "backends.sync=step",
                                                       "output.sinks.plot=false", *more])


def _blocks_one_by_one(backend):
    """The backend declining the one call each step (as a plugin's `compute_step` may): its blocks run one by one."""
    backend.compute_step = lambda inputs: None
    return backend


def _side_by_side(backend: str, options: dict, steps: int, particles: int, *more: str) -> tuple[list[str], Session]:
    reg = get_registry()
    cls = reg.backend(backend)
    one = Session(_vp(steps, particles, *more), reg, assignment=dict.fromkeys(BLOCK_NAMES, cls(options)))
    apart = Session(_vp(steps, particles, *more), reg,
                    assignment=dict.fromkeys(BLOCK_NAMES, _blocks_one_by_one(cls(options))))
    bad: list[str] = []
    try:
        for (k, raw), (_, raw2) in zip(one.steps(), apart.steps(), strict=True):
            a, b = one.step(k, raw), apart.step(k, raw2)
            want_rows = set(BLOCK_NAMES) if k == 0 else {ONE_CALL}
            if set(a.timing.block_s) != want_rows or set(b.timing.block_s) != set(BLOCK_NAMES):
                bad.append(f"step {k}: timed rows {sorted(a.timing.block_s)} / {sorted(b.timing.block_s)}")
            bad += step_mismatches(k, a, b, one.scheduler if k % EVERY == EVERY - 1 else None, apart.scheduler)
            if len(bad) > 10:
                break
    finally:
        one.close()
        apart.close()
    return bad, one


@pytest.mark.parametrize("backend, options, particles, more", [
    ("opencl", {}, 64, ()),
    ("opencl", {}, 64, ("filter.map_capacity=16",)),  # a map that fills: FB4's least-seen replacement
    ("opencl", {}, 4100, ()),  # the particle summary's path (from 4096) and FB5 in one work-group
    ("opencl", {"fb5_one_group": 0}, 64, ()),  # OpenCL's blocks one after the other: FB5's ten launches
    ("opencl", {}, 64, ("filter.resampling.scheme=residual",)),  # and residual resampling's own kernels
    ("opengl", {"mode": "compute"}, 64, ()),
    ("opengl", {"mode": "fragment"}, 64, ()),
], ids=["opencl", "opencl-full-map", "opencl-4100", "opencl-ten-launches", "opencl-residual", "gl-compute",
        "gl-fragment"])
def test_one_call_gives_the_blocks_answer_bit_for_bit(backend, options, particles, more):
    available(backend)
    steps = 60 if particles > 1000 else 100
    bad, one = _side_by_side(backend, options, steps, particles, *more)
    assert not bad, "\n".join(bad)
    stats = one.scheduler.stats
    assert len(stats[ONE_CALL].compute_s) == steps - 1 and len(stats["FB1"].compute_s) == 1
    if backend == "opencl":  # its own straight-line step (one copy of the inputs) where FB5 is one work-group
        lean = not options and "filter.resampling.scheme=residual" not in more
        assert ("step" in one.scheduler.assignment["FB1"].inputs) == lean


def test_blocks_on_two_backends_or_synchronised_run_one_by_one():
    """The one call needs every block on one backend, pipelined: FB5 on numpy, or `sync: block`, keeps the blocks'
    own calls (each step times every block)."""
    available("opencl")
    for more in (["backends.default=opencl", "backends.FB5=numpy", "backends.sync=step"],
                 ["backends.default=opencl", "backends.sync=block"]):
        cfg = load_config("configs/sim.yaml", ["steps=5", "filter.particles=16", "output.sinks.plot=false", *more])
        session = Session(cfg)
        try:
            rows = [set(session.step(k, raw).timing.block_s) for k, raw in session.steps()]
        finally:
            session.close()
        assert rows == [set(BLOCK_NAMES)] * 5, (more, rows)


@pytest.mark.parametrize("returns, says", [
    ([], "returned a list from compute_step at step 1"),
    ({"FB1": {}}, "returned compute_step's outputs at step 1 (t=0.200) with no association, FB2, FB3, FB4, FB5"),
    ({**dict.fromkeys(BLOCK_NAMES, {}), "FB6": {}}, "with unknown blocks FB6"),
    ({**dict.fromkeys(BLOCK_NAMES, {}), "FB5": {"neff": "x", "resampled": False}},
     "returned neff='x' (str) from FB5 in compute_step at step 1"),
    ({**dict.fromkeys(BLOCK_NAMES, {}), "FB5": {"neff": 1e9, "resampled": False}},
     "returned neff=1000000000.0 from FB5 in compute_step at step 1 (t=0.200), outside [0, 16]"),
    ({**dict.fromkeys(BLOCK_NAMES, {}), "FB5": {"neff": Deferred(lambda: -50.0), "resampled": False}},
     "returned neff=-50.0 from FB5 in compute_step at step 1 (t=0.200), outside [0, 16]"),
], ids=["list", "missing-blocks", "unknown-block", "bad-output", "neff-out-of-range", "deferred-neff-out-of-range"])
def test_a_plugins_one_call_of_another_shape_is_its_one_line_failure(returns, says):
    """A third party's `compute_step` that hands back something other than each block's outputs stops the run
    with one line naming the plugin and the call (or the block whose output is wrong)."""
    line = failure_line("compute_step", returns, "backends.sync=step")
    assert "Odd" in line and says in line and "\n" not in line and "TypeError" not in line, line


def test_a_one_call_runs_outputs_time_its_steps(tmp_path):
    """The outputs of a run whose steps went in one call: summary.json's `block_ms` holds the `one_call` row beside
    the blocks' (the first step's), run.mcap's timing a row a step, and the diagnostics plot a line for it (NaN
    where a step had no such row), as `slamcore plot` rebuilds it from the folder."""
    available("opencl")
    import json

    from slamcore.plot import diagnostics_figure, from_run_dir
    from slamcore.run import run

    cfg = load_config("configs/sim.yaml", ["steps=30", "filter.particles=32", "backends.default=opencl",
                                           "backends.sync=step"])
    run(cfg, tmp_path / "o")
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert set(summary["block_ms"]) == {*BLOCK_NAMES, ONE_CALL} and summary["block_ms"][ONE_CALL] > 0
    assert summary["block_steps"] == {**dict.fromkeys(BLOCK_NAMES, 1), ONE_CALL: 29}
    data = from_run_dir(tmp_path / "o")
    finite = {k: int(np.isfinite(v).sum()) for k, v in data.block_ms.items()}
    assert finite == {**dict.fromkeys(BLOCK_NAMES, 1), ONE_CALL: 29}, finite
    fig = diagnostics_figure(data)
    assert [line.get_label() for line in fig.axes[2].lines] == [ONE_CALL]
