"""One particle's entries read once a step (`Scheduler.fetch_particle`): the health check and run.mcap's writer
read the best particle's map in the same step, and a device backend sends each (field, particle) once, until a block
writes the field, several fields asked for together in one call (`Backend.download_particle_fields`, one wait).
What they are served is checked against the device's whole copy of the field, every step."""

import numpy as np
import pytest
from test_conformance_lockstep import available
from test_particle_summary import failure_line

from slamcore.config import load_config
from slamcore.run import run_session
from slamcore.scheduler import Scheduler
from slamcore.session import Session
from slamcore.sinks import Sink


class _Rows(Sink):
    """After the other sinks: every row the scheduler serves this step equals the device's own copy's row."""

    name = "rows-check"
    writes_files = False

    def __init__(self, cfg, scheduler: Scheduler):
        super().__init__(cfg, None)
        self.scheduler = scheduler
        self.checked = 0

    def on_step(self, record) -> None:
        s = self.scheduler
        for (name, m), row in s._rows.items():
            (backend,) = [s.backends[loc] for loc in s.fresh[name] if loc != "host"] or [None]
            whole = s.state[name] if backend is None else backend.download(name)
            np.testing.assert_array_equal(row, whole[m], err_msg=f"{name}[{m}] at step {record.inputs.step}")
            self.checked += 1


def test_each_particles_entries_come_from_the_device_once_a_step(tmp_path, monkeypatch):
    available("opencl")
    cfg = load_config("configs/sim.yaml", ["steps=25", "filter.particles=64", "backends.default=opencl",
                                           "backends.sync=step", "output.sinks.plot=false",
                                           "output.sinks.mcap.associations_every=1"])
    session = Session(cfg)
    backend = session.scheduler.assignment["FB1"]
    sent: list[tuple[int, str, int]] = []
    calls: list[int] = []  # the step of each call into the backend for rows
    steps = [-1]
    cls, begin = type(backend), Scheduler.begin_step
    one, several = cls.download_particle, cls.download_particle_fields

    inside = [False]  # OpenCL's download_particle asks download_particle_fields: one call, counted once

    def counted_one(self, name, m):
        sent.append((steps[0], name, m))
        calls.append(steps[0])
        inside[0] = True
        try:
            return one(self, name, m)
        finally:
            inside[0] = False

    def counted_several(self, m, names):
        if not inside[0]:
            sent.extend((steps[0], name, m) for name in names)
            calls.append(steps[0])
        return several(self, m, names)

    def begun(self, inputs):
        steps[0] = inputs.step
        return begin(self, inputs)

    monkeypatch.setattr(cls, "download_particle", counted_one)
    monkeypatch.setattr(cls, "download_particle_fields", counted_several)
    monkeypatch.setattr(Scheduler, "begin_step", begun)
    check = _Rows(cfg, session.scheduler)
    try:
        run_session(session, [*session.sinks(tmp_path / "o", False), check])
    finally:
        session.close()
    during = [s for s in sent if s[0] >= 0]
    assert len({s[1] for s in during}) >= 4 and check.checked >= 25 * 4  # the map's fields, every step
    assert len(during) == len(set(during)), "a (field, particle) was sent twice in one step"
    # the health check's four fields in one call; the writer's ancestor, its ancestor's assoc and lm_anchor: 4 a step
    per_step = np.bincount([c for c in calls if c >= 0])[:-1]  # the last step's count has the run's end too
    assert per_step.max() <= 4 and len(during) >= 7 * 24, (per_step, len(during))


@pytest.mark.parametrize("returns, says", [
    ([0, 0, 0, 0], "returned list, not a dict"),
    ({"pose_cov": np.eye(3)}, "returned no 'lm_cov'"),
    ({n: np.zeros(2) for n in ("pose_cov", "lm_cov", "lm_mean", "lm_id")}, "its 'pose_cov' of one particle is shape "
                                                                          "(2,), not an array of shape (3, 3)"),
    ({n: "x" for n in ("pose_cov", "lm_cov", "lm_mean", "lm_id")}, "its 'pose_cov' of one particle is str")],
    ids=["list", "missing", "shape", "str"])
def test_a_backends_rows_of_another_shape_are_its_one_line_failure(returns, says):
    """A third party's `download_particle_fields` that hands back something other than the fields asked for is
    that plugin's failure, one line naming it, the call and what is wrong."""
    line = failure_line("download_particle_fields", returns)
    assert "download_particle_fields" in line and says in line and "\n" not in line, line


def test_a_backend_that_sends_no_rows_at_once_is_asked_field_by_field():
    """`download_particle_fields` returning None (the base's default) leaves the scheduler to ask
    `download_particle` for each field: a subclass of OpenCL that says None still runs, with the same answer."""
    available("opencl")
    from slamcore import BLOCK_NAMES
    from slamcore.plugins import get_registry

    cls = get_registry().backend("opencl")
    poses = []
    for backend in (cls({}), type("NoRows", (cls,), {"download_particle_fields": lambda self, m, names: None})({})):
        cfg = load_config("configs/sim.yaml", ["steps=10", "filter.particles=16", "output.sinks.plot=false"])
        session = Session(cfg, assignment=dict.fromkeys(BLOCK_NAMES, backend))
        try:
            poses.append([session.step(k, step).pose for k, step in session.steps()])
        finally:
            session.close()
    np.testing.assert_array_equal(poses[0], poses[1])


@pytest.mark.parametrize("particles, one_group, waits_a_step", [(64, True, 1), (4096, True, 1), (4096, False, 2)])
def test_a_pipelined_opencl_step_waits_once(monkeypatch, particles, one_group, waits_a_step):
    """A pipelined OpenCL step waits for the device once, at its end (`finish`), which brings the counters, N_eff,
    the estimate's input (the particle summary from 4096 particles, pose and log_weight below) and the rows of the
    best particle that the health check asked for the step before (FB5's one work-group leaves which particle that
    is on the device). With FB5's ten launches (`fb5_one_group: 0`) the best particle is known only after that
    wait, so its rows take a second. Counted: blocking copies and queue finishes, steps 5-19."""
    available("opencl")
    import pyopencl as cl

    cfg = load_config("configs/sim.yaml", ["steps=20", f"filter.particles={particles}", "backends.default=opencl",
                                           "backends.sync=step", "output.sinks.plot=false",
                                           f"backends.options.opencl.fb5_one_group={16384 if one_group else 0}"])
    waits = [0]
    copy, finish = cl.enqueue_copy, cl.CommandQueue.finish

    def counted_copy(queue, dest, src, **kw):
        waits[0] += kw.get("is_blocking", True)
        return copy(queue, dest, src, **kw)

    def counted_finish(self):
        waits[0] += 1
        return finish(self)

    monkeypatch.setattr(cl, "enqueue_copy", counted_copy)
    monkeypatch.setattr(cl.CommandQueue, "finish", counted_finish)
    session = Session(cfg)
    per_step = []
    try:
        for k, step in session.steps():
            before = waits[0]
            session.step(k, step)
            per_step.append(waits[0] - before)
    finally:
        session.close()
    assert max(per_step[5:]) == waits_a_step, per_step
