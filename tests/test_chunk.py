"""Steps in chunks (`backends.chunk`, docs/architecture.md "Steps in chunks"): without a sensor, under
`backends.sync: step`, a device backend runs up to K steps in one call with one wait (`Backend.compute_steps`).
Its answer must be the one-call steps' own, so OpenCL is run both ways side by side on Victoria Park's laser log
(2 to 12 trees a step): every step's estimate, its covariance and the blocks' outputs, and every field of the
particle set at the steps where a chunk ends, bit for bit, below and above the particle count from which the
estimate comes from the device's summary. A chunk ends where a sink reads the particle set
(`Sink.reads_particles`), a step inside one refuses such reads with one line, a step whose input is bad stops the
run with the steps before it handed out, and a plugin's wrong answer is one line naming it."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from test_conformance_lockstep import available
from test_pipelined_lockstep import step_mismatches

from conftest import dataset, need
from slamcore import RunError
from slamcore.blocks import ONE_CALL
from slamcore.boundary import PluginError
from slamcore.config import load_config
from slamcore.plugins import get_registry
from slamcore.results import NotKept
from slamcore.run import run_session
from slamcore.session import Session
from slamcore.sinks.base import Sink

VP = dataset("victoria-park")
READ_EVERY = 20  # the sinks of these tests read the particle set every 20 steps: a chunk ends there


def _vp(steps: int, particles: int, chunk: int, *more: str):
    return load_config("configs/victoria_park.yaml", [f"source.path={need(VP)}", f"steps={steps}",
                                                       f"filter.particles={particles}", "backends.default=opencl",
                                                       "backends.sync=step", f"backends.chunk={chunk}", *more])


class Calls:
    """Counts a backend's compute_steps calls and their sizes."""

    def __init__(self, backend):
        self.sizes: list[int] = []
        inner = backend.compute_steps

        def counted(steps):
            out = inner(steps)
            if out is not None:
                self.sizes.append(len(steps))
            return out

        backend.compute_steps = counted


def _records(session: Session, every: int = READ_EVERY):
    return session.records(lambda k: k % every == every - 1)


@pytest.mark.parametrize("particles, more", [
    (64, ()), (64, ("filter.map_capacity=16",)), (4100, ()),
    (4100, ("filter.estimate_link_m=0.001",)),  # no single cluster: each step's pose and log_weight read from its slot
], ids=["host-estimate", "full-map", "device-summary", "device-clustered"])
def test_chunks_give_the_one_call_answer_bit_for_bit(particles, more):
    available("opencl")
    steps, chunk = (60, 8) if particles > 1000 else (100, 16)
    reg = get_registry()
    one = Session(_vp(steps, particles, 1, *more), reg)
    chunked = Session(_vp(steps, particles, chunk, *more), reg)
    calls = Calls(chunked.backends["FB1"])
    want, ends = chunk_sizes(steps, chunk, READ_EVERY)
    bad: list[str] = []
    try:
        for a, b in zip(_records(chunked), _records(one), strict=True):
            k = a.inputs.step
            bad += step_mismatches(k, a, b, chunked.scheduler if k in ends else None, one.scheduler)
            if not np.array_equal(a.pose_cov, b.pose_cov):
                bad.append(f"step {k}: the estimate's covariance differs")
            if isinstance(a.particles, NotKept) == (k in ends):
                bad.append(f"step {k}: its particle set is {'not ' if k in ends else ''}kept")
            if len(bad) > 10:
                break
    finally:
        one.close()
        chunked.close()
    assert not bad, "\n".join(bad)
    assert calls.sizes == want, calls.sizes
    assert len(chunked.scheduler.stats[ONE_CALL].compute_s) == steps - 1  # every step but the first: one call's
    assert len(chunked.scheduler.step_wall_s) == steps


def chunk_sizes(steps: int, chunk: int, every: int) -> tuple[list[int], set[int]]:
    """The chunks a run makes, by hand: batches of `chunk` steps that end early at each `every`-th step (where a
    sink reads) and at the run's end; in the first, step 0 alone (it uploads the initial state), the rest as one
    chunk. Their sizes (one step alone goes as a one-call step) and the steps whose particle set is kept: a step
    alone, and the last of a chunk that a read ended (one that its size ended has its records made after the
    next chunk is issued)."""
    sizes, kept, k = [], {0}, 0
    while k < steps:
        n = min(chunk, every - k % every, steps - k)
        inner = n - 1 if k == 0 else n
        if inner > 1:
            sizes.append(inner)
        read = (k + n) % every == 0 or k + n == steps
        kept.update(range(k, k + n) if inner == 1 else {k + n - 1} if read else set())
        k += n
    return sizes, kept


class Reads(Sink):
    """A sink that reads the best particle's map at the steps `at` says, and every step's estimate."""

    name = "reads"

    def __init__(self, at=None):
        self.at, self.poses, self.maps = at, [], {}

    def reads_particles(self, step: int) -> bool:
        return self.at is None or self.at(step)

    def on_step(self, record) -> None:
        self.poses.append(record.pose)
        if self.at is None or self.at(record.inputs.step):
            self.maps[record.inputs.step] = len(record.particles.best_map()[2])


@pytest.mark.parametrize("at, sizes, maps", [(None, [], 40), (lambda k: False, [14, 15, 10], 0),
                                             (lambda k: k % 10 == 9, [9, 10, 10, 10], 4)],
                         ids=["says-nothing", "reads-none", "reads-every-10th"])
def test_a_chunk_ends_where_a_sink_reads_the_particles(at, sizes, maps):
    """40 steps in chunks of 15: the first batch is step 0 alone and 14 more; a sink that does not say ends every
    step's chunk, one that reads every 10th step ends them there."""
    available("opencl")
    session = Session(_vp(40, 64, 15, "output.sinks.plot=false"), get_registry())
    calls = Calls(session.backends["FB1"])
    sink = Reads(at)
    try:
        run_session(session, [sink])
    finally:
        session.close()
    assert calls.sizes == sizes
    assert len(sink.poses) == 40
    assert len(sink.maps) == maps and all(n > 0 for n in sink.maps.values())
    assert Sink.reads_particles(Sink.__new__(Sink), 3) is True  # a sink that does not say reads at every step


class Liar(Reads):
    """Says it reads no particles, then reads the best map at step 10 (inside a chunk)."""

    name = "liar"

    def __init__(self):
        super().__init__(lambda k: False)

    def on_step(self, record) -> None:
        super().on_step(record)
        if record.inputs.step == 10:
            record.particles.best_map()


def test_a_sink_that_reads_what_a_chunk_did_not_keep_is_named():
    available("opencl")
    session = Session(_vp(40, 64, 32), get_registry())
    try:
        with pytest.raises(RunError) as e:
            run_session(session, [Liar()])
    finally:
        session.close()
    line = str(e.value)
    assert line.startswith("sink 'liar'") and "failed in on_step" in line and "step 10's particle set" in line
    assert "\n" not in line


def test_a_step_inside_a_chunk_refuses_particle_reads_with_one_line():
    available("opencl")
    session = Session(_vp(12, 64, 8), get_registry())
    try:
        records = list(session.records(lambda k: False))
    finally:
        session.close()
    inner = records[3].particles
    assert isinstance(inner, NotKept) and not isinstance(records[-1].particles, NotKept)
    for read in (lambda: inner.fetch("pose"), inner.best_map, lambda: inner.fetch_particle(0, "lm_id")):
        with pytest.raises(RunError) as e:
            read()
        assert "step 3's particle set was not kept" in str(e.value) and "backends.chunk: 8" in str(e.value)
        assert "\n" not in str(e.value)


class NaNAt:
    """A source's steps with a NaN observation at step `bad`."""

    def __init__(self, source, bad: int):
        self.source, self.bad = source, bad

    def __getattr__(self, name):
        return getattr(self.source, name)

    def steps(self):
        for k, step in enumerate(self.source.steps()):
            if k == self.bad:
                z = np.array(step.z, float)
                z[0, 0] = np.nan
                step = dataclasses.replace(step, z=z)
            yield step


def test_a_bad_step_inside_a_chunk_stops_after_the_steps_before_it():
    available("opencl")
    cfg = _vp(40, 64, 16)
    reg = get_registry()
    session = Session(cfg, reg, source=NaNAt(Session(cfg, reg).source, 23))
    sink = Reads(lambda k: False)
    try:
        with pytest.raises(RunError, match=r"step 23 .*NaN or infinite observation"):
            run_session(session, [sink])
    finally:
        session.close()
    assert len(sink.poses) == 23  # steps 0-22 ran and were handed out; none after


class HugeAt(NaNAt):
    """A source's steps with a finite but absurd odometry reading (a time step of 1e20 s) at step `bad`: FB1's pose
    covariance overflows, which the health check finds in the best particle's pose_cov."""

    def steps(self):
        for k, step in enumerate(self.source.steps()):
            if k == self.bad and len(step.controls):
                u = np.array(step.controls, float)
                u[0, 2] = 1e20
                step = dataclasses.replace(step, controls=u)
            yield step


@pytest.mark.parametrize("particles", [64, 4100])
def test_a_health_failure_inside_a_chunk_is_the_one_a_step_at_a_time_gives(particles, tmp_path):
    """The same failure (step, line) at chunk 1 and inside a chunk of 16, with the steps before it handed out and
    the outputs finished (the plot, the summary's map figures: the run's end reads the backend's last state)."""
    available("opencl")
    reg = get_registry()
    got = []
    for chunk in (1, 16):
        cfg = _vp(40, particles, chunk, "output.sinks.mcap=false")
        session = Session(cfg, reg, source=HugeAt(Session(cfg, reg).source, 21))
        out = tmp_path / f"chunk{chunk}"
        sink = Reads(lambda k: False)
        try:
            with pytest.raises(RunError) as e:
                run_session(session, [*session.sinks(out), sink])
        finally:
            session.close()
        summary = json.loads((out / "summary.json").read_text())
        assert (out / "trajectory.png").exists() and (out / "diagnostics.png").exists(), chunk  # the best map drawn
        assert summary["error"] and summary["steps"] == len(sink.poses)
        got.append((str(e.value).split(" (the ")[0], len(sink.poses), sink.poses))
    (line1, n1, poses1), (line16, n16, poses16) = got
    assert line16 == line1 and n16 == n1 and 21 <= n1 < 40, (line1, line16)
    assert all(np.array_equal(a, b) for a, b in zip(poses1, poses16, strict=True))


def test_a_run_that_ends_on_a_chunks_end_gives_a_step_at_a_time_s_result():
    """32 steps in chunks of 8 (step 0 alone, then 7, 8, 8, 8; the last ends the source): the run ends as at chunk
    1, its final estimate, map and particles the same, and the summary counts the chunks."""
    available("opencl")
    reg = get_registry()
    results = []
    for chunk in (1, 8):
        session = Session(_vp(32, 64, chunk), reg)
        try:
            results.append(run_session(session, [Reads(lambda k: False)]))
        finally:
            session.close()
    one, chunked = results
    assert np.array_equal(one.estimate, chunked.estimate)
    for a, b in zip(one.particles.best_map(), chunked.particles.best_map(), strict=True):
        assert np.array_equal(a, b)
    assert np.array_equal(one.particles["pose"], chunked.particles["pose"])
    assert (chunked.summary.chunks, chunked.summary.chunk_steps) == (4, 31) and one.summary.chunks == 0


def _wrong(answer):
    def make(backend):
        inner = backend.compute_steps

        def bad(steps):
            out = inner(steps)
            return out if out is None else answer(out)

        backend.compute_steps = bad
    return make


def _wrong_kept(backend):
    inner = backend.kept_steps
    backend.kept_steps = lambda: inner()[:-1]


@pytest.mark.parametrize("break_it, line", [
    (_wrong(lambda out: out[:-1]), r"compute_steps.* for \d+ steps, not a list of each step's outputs"),
    (_wrong(lambda out: [{**o, "FB9": {}} for o in out]), r"compute_steps's outputs at step \d+ .*unknown blocks FB9"),
    (_wrong_kept, r"kept_steps\(\) after compute_steps gave list, not a list of \d+ KeptStep"),
], ids=["short-list", "unknown-block", "kept-short"])
def test_a_wrong_chunk_answer_is_one_line_naming_the_plugin(break_it, line):
    available("opencl")
    session = Session(_vp(20, 64, 8), get_registry())
    break_it(session.backends["FB1"])
    try:
        with pytest.raises(PluginError, match=line) as e:
            list(session.records(lambda k: False))
    finally:
        session.close()
    assert "opencl" in str(e.value) and "\n" not in str(e.value)


def test_chunk_is_refused_out_of_range():
    from slamcore.errors import ConfigError

    with pytest.raises(ConfigError, match="backends.chunk"):
        load_config("configs/sim.yaml", ["backends.chunk=0"])


class StopAt(Reads):
    """Asks the run to stop (SIGINT, as Ctrl-C) once it has seen step `at`."""

    def __init__(self, at: int):
        super().__init__(lambda k: False)
        self.stop_at = at

    def on_step(self, record) -> None:
        super().on_step(record)
        if record.inputs.step == self.stop_at:
            import signal

            signal.raise_signal(signal.SIGINT)


def test_a_stop_inside_a_chunk_ends_the_run_where_its_particles_are_the_last_steps():
    """Ctrl-C at step 12 of chunks of 8 (the chunk 9-16 held while 17-24 runs): the run ends at a step whose
    particle set is the backend's, and its final map and estimate are those of a run cut there."""
    available("opencl")
    reg = get_registry()
    session = Session(_vp(60, 64, 8), reg)
    sink = StopAt(12)
    try:
        stopped = run_session(session, [sink])
    finally:
        session.close()
    n = stopped.summary.steps
    assert stopped.summary.interrupted and 13 <= n < 60 and len(sink.poses) == n
    cut = Session(_vp(n, 64, 1), reg)
    try:
        whole = run_session(cut, [])
    finally:
        cut.close()
    assert np.array_equal(stopped.estimate, whole.estimate)
    for a, b in zip(stopped.particles.best_map(), whole.particles.best_map(), strict=True):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("more, chunks, one_call, says", [
    ([], 0, False, None),  # the default chunk under the default sync: nothing to say
    (["backends.chunk=32"], 0, False, "chunks run under backends.sync: step"),
    (["backends.chunk=32", "backends.sync=step", "sensor.kind=laser"], 0, False, "the run has a sensor"),
    (["backends.chunk=32", "backends.sync=step"], 0, False, "do not all run on one device backend"),
    (["backends.sync=step"], 0, True, "a sink read the particle set at every step"),
    (["backends.sync=step", "declined"], 0, True, "the backend declined each chunk"),
    (["backends.sync=step"], 1, True, "59 of 60 in 1 call"),
    (["backends.sync=step"], 2, True, "59 of 60 in 2 calls"),
    (["backends.chunk=1", "backends.sync=step"], 0, True, None),
])
def test_the_run_says_what_the_chunk_did_or_why_none_formed(more, chunks, one_call, says):
    from types import SimpleNamespace

    from slamcore.commands.run import chunks_line

    cfg = load_config("configs/victoria_park_raw.yaml" if "sensor.kind=laser" in more else "configs/sim.yaml",
                      [m for m in more if "=" in m and not m.startswith("sensor.")])
    line = chunks_line(cfg, SimpleNamespace(steps=60, chunks=chunks, chunk_steps=59 if chunks else 0,
                                            chunks_declined=8 * ("declined" in more)), one_call)
    assert (line is None) if says is None else (says in line and line.startswith(
        "steps in chunks" if chunks else "no steps went in chunks"))


def test_the_bench_records_the_chunk_and_the_calls_it_made():
    """A bench cell in chunks of 8 over 20 steps: step 0 alone (it uploads the initial state), then 8, 8 and 3 in
    three compute_steps calls; the table and the JSON records say so."""
    from slamcore.bench import bench, format_table, records

    cells = bench(["opencl"], [16], steps=20, repeats=1, sync="step", base={"backends": {"chunk": 8}})
    assert (cells[0].chunk, cells[0].chunks) == (8, 3)
    assert {(r["chunk"], r["chunks"]) for r in records(cells)} == {(8, 3)}
    assert any(line.split()[:2] == ["chunks", "3"] for line in format_table(cells, 1).splitlines())
