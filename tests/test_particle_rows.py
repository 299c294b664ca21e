"""One particle's entries read once a step (`Scheduler.fetch_particle`): the health check and run.mcap's writer
read the best particle's map in the same step, and a device backend sends each (field, particle) once, until a block
writes the field. What they are served is checked against the device's whole copy of the field, every step."""

import numpy as np
from test_conformance_lockstep import available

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
    steps = [-1]
    original, begin = type(backend).download_particle, Scheduler.begin_step

    def counted(self, name, m):
        sent.append((steps[0], name, m))
        return original(self, name, m)

    def begun(self, inputs):
        steps[0] = inputs.step
        return begin(self, inputs)

    monkeypatch.setattr(type(backend), "download_particle", counted)
    monkeypatch.setattr(Scheduler, "begin_step", begun)
    check = _Rows(cfg, session.scheduler)
    try:
        run_session(session, [*session.sinks(tmp_path / "o", False), check])
    finally:
        session.close()
    during = [s for s in sent if s[0] >= 0]
    assert len({s[1] for s in during}) >= 4 and check.checked >= 25 * 4  # the map's fields, every step
    assert len(during) == len(set(during)), "a (field, particle) was sent twice in one step"
