"""`Session.step` is the one recipe of a step: a library user's own loop over it gives what `slamcore run` gives,
its halves (`predict`, then `update`) give what it gives, and the loop docs/architecture.md shows runs as shown."""

import contextlib
import io
import re

import numpy as np

from conftest import ROOT
from slamcore.config import load_config
from slamcore.run import run
from slamcore.session import Session

SETTINGS = ["steps=60", "filter.particles=50"]


def _loop(session: Session) -> np.ndarray:
    poses = [session.step(k, step).pose for k, step in session.steps()]
    session.close()
    return np.array(poses)


def test_a_library_loop_gives_the_runs_estimate_exactly():
    cfg = load_config("configs/sim.yaml", SETTINGS)
    mine = _loop(Session(cfg))
    theirs = run(cfg, None, progress=False).estimate
    assert mine.shape == (60, 3) and np.array_equal(mine, theirs)


def test_the_halves_give_what_the_whole_step_gives():
    cfg = load_config("configs/sim.yaml", SETTINGS)
    whole = _loop(Session(cfg))
    session, halves = Session(cfg), []
    for k, step in session.steps():
        inputs = session.predict(k, step)
        record = session.update(step, inputs)
        assert record.inputs.step == k and record.inputs.t == inputs.t
        halves.append(record.pose)
    session.close()
    assert np.array_equal(np.array(halves), whole)


def test_a_record_is_read_only_and_carries_the_blocks_outputs():
    session = Session(load_config("configs/sim.yaml", SETTINGS))
    k, step = next(iter(session.steps()))
    record = session.step(k, step)
    session.close()
    assert set(record.outputs) >= {"removed", "map_drops", "neff", "resampled"}
    assert 0 < record.outputs["neff"] <= 50 and isinstance(record.outputs["resampled"], bool)
    assert not record.pose.flags.writeable and not record.inputs.controls.flags.writeable


def test_the_documented_loop_runs_as_shown(monkeypatch):
    text = (ROOT / "docs" / "architecture.md").read_text()
    block = next(b for b in re.findall(r"```python\n(.*?)```", text, re.S) if "session.step(" in b)
    out = io.StringIO()
    monkeypatch.chdir(ROOT)
    with contextlib.redirect_stdout(out):
        exec(compile(block, "docs/architecture.md", "exec"), {})
    lines = out.getvalue().splitlines()
    assert len(lines) == 100 and all("N_eff" in line for line in lines)
