"""The scheduler: runs each step's blocks in order, each on the backend the config names for it.

A step is two calls, as the paper's filter reads: `predict(inputs)` (FB1), then, once the sensor has turned the
step's raw data into observations on the best particle's predictions, `update(inputs)` (association, FB2-FB5).
Without a sensor it is one, `step(inputs)`, which hands the whole step to a pipelined device backend that runs
every block in one call (`Backend.compute_step`; docs/architecture.md "One call a step").

Before a block runs, every field it reads is made current on its backend (downloaded from whichever backend holds
the newest copy into the host copy, then uploaded); after it runs, the fields it wrote are newest there only.
Every move is counted (bytes, seconds) against the block it was made for.

Timing (`backends.sync`): with `block` (the default) every block ends with its backend's `finish()`, so its time on
the host clock is its whole cost, launches and kernels, as the paper's Table 1 reports it. With `step` the backends
finish once, at the end of the step, so a device backend's launches run ahead of its kernels as a real-time filter
would run them; a block's host time is then what issuing it cost, and a backend that reports its own device time
(`Backend.take_device_seconds`, from its events) gives each block's device time beside it. Either way each step's
wall time is kept (`step_wall_s`).
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Iterable
from typing import Any

import numpy as np

from slamcore.backend import KEPT_ROWS, Backend, Deferred, FilterSpec, KeptStep, lacks_line, resolve
from slamcore.blocks import BLOCKS, ONE_CALL, PIPELINE, StepInputs, written_by
from slamcore.boundary import (
    CLOSED_BLOCKS,
    PluginError,
    check_field,
    check_finite,
    check_outputs,
    check_step_outputs,
    contained,
    describe,
    finite_floats,
    non_finite_output,
)
from slamcore.errors import ConfigError, RunError, SlamcoreError
from slamcore.pose_estimate import ParticleSummary, weighted_mean_pose
from slamcore.results import BlockStats, NotKeptError, StepOutputs
from slamcore.state import FIELDS, PERSISTENT, SCHEMA, STEP_FIELDS, ParticleSet


def _step_reads() -> tuple[str, ...]:
    """The fields a step's blocks read that no block before them in the step wrote: what a backend running the
    whole step must hold."""
    written: set[str] = set()
    reads: list[str] = []
    for block in PIPELINE:
        reads += [n for n in block.reads if n not in written and n not in reads]
        written.update(block.writes)
    return tuple(reads)


STEP_READS = _step_reads()

HOST = "host"
#: the transfer row of host copies fetched outside a block (the estimate, sinks, sensors)
READBACK = "readback"


class Scheduler:
    """Runs FB1..FB5 (and association) on their assigned backends over one particle set."""

    def __init__(self, spec: FilterSpec, assignment: dict[str, Backend], state: ParticleSet, sync: str = "block",
                 bind: bool = True, uniform: Iterable[str] = ()):
        """`bind=False` leaves the backends unbound until `bind()` (a session binds them once its outputs can
        hold the failure); every call into a backend here (`refuses`, `bind`) is contained. `uniform` names the
        fields whose particles all hold the same value in `state` (a session's initial state): their first
        upload is `Backend.upload_uniform`, until a block writes them."""
        if sync not in ("block", "step"):
            raise ConfigError(f"backends.sync: {sync!r} is neither 'block' nor 'step'")
        self.sync = sync
        missing = [b.name for b in PIPELINE if b.name not in assignment]
        if missing:
            raise ValueError(f"no backend assigned to {', '.join(missing)}")
        failed: PluginError | None = None
        for block, backend in assignment.items():
            lacks = lacks_line(type(backend))
            if lacks:
                raise ConfigError(f"backends.{block}: {lacks}")
            try:
                with contained(self.who(backend), f"refuses({block!r})"):
                    reason = backend.refuses(block, spec)
            except PluginError as exc:  # a failure, not a refusal: raised by `bind`, when outputs can hold it
                failed, reason = failed or exc, None
            if reason:
                raise ConfigError(f"backends.{block}: backend '{backend.name}' cannot run {block} here: {reason}")
        self.spec = spec
        self.state = state
        self.assignment = assignment
        self.backends: dict[str, Backend] = {}  # location -> the backend holding fields there (downloads)
        for backend in assignment.values():
            self.backends.setdefault(self._loc(backend), backend)
        # every backend a block names is bound, stepped, finished and closed, several host-resident ones too
        # (they share the host's location, where fields need no move)
        self.instances: list[Backend] = list({id(b): b for b in assignment.values()}.values())
        self.bound: list[Backend] = []  # those bound so far: `close` closes these
        self._failed = failed  # a `refuses` that raised
        self._finite_in: dict[str, bool] = {}  # a closed block's fields, all finite as it was handed them
        self._written_by: dict[str, str] = {}  # field -> the closed block whose backend holds its newest copy
        # where the newest copy of each field lives
        self.fresh: dict[str, set[str]] = {f.name: {HOST} for f in SCHEMA}
        self.uniform: set[str] = set(uniform)
        self._summary: ParticleSummary | None = None  # of the newest pose and log_weight (`summary`)
        self._summary_asked = False  # `_summary` is the answer for the newest pose and log_weight (None: none)
        self._best: int | None = None  # the highest-weight particle of the newest log_weight (`best_particle`)
        self._rows: dict[tuple[str, int], Any] = {}  # (field, particle) -> its entries read this step, until written
        #: after `keep_final`: (the best particle, its entries of the fields not kept whole, those fields)
        self._final: tuple[int, dict[str, np.ndarray], frozenset[str]] | None = None
        self.stats: dict[str, BlockStats] = defaultdict(BlockStats)
        self.step_wall_s: list[float] = []
        self.step_bytes: list[int] = []  # each step's moves: its blocks' (or ONE_CALL's) transfer bytes
        self.chunks = self.chunk_steps = self.chunks_declined = 0  # compute_steps calls, steps recorded, declined
        self.timed: list[str] = []  # the rows of `stats` the current step added to: its blocks, or ONE_CALL
        self.outputs: StepOutputs = {}
        self._output_of: dict[str, tuple[str, str]] = {}  # output key -> (backend, block) that returned it
        self._predicted: StepInputs | None = None  # the inputs FB1 ran on this step
        self._inner: KeptStep | None = None  # a step inside a chunk (`enter`): what the backend kept of it
        self._inner_read: dict[str, np.ndarray] | None = None  # its pose and log_weight, once read
        self._t0, self._when = 0.0, ""
        self._one_call = self._one_call_backend()
        if bind:
            self.bind()

    def bind(self) -> None:
        """Bind every backend to the particle set, each call contained (`slamcore.boundary.contained`): one that
        raises or exits is one line naming it and `bind` (PluginError, exit 1); those bound before it are closed
        by `close` as usual. A `refuses` that raised in the constructor is raised here first."""
        if self._failed is not None:
            raise self._failed
        for backend in self.instances:
            if backend in self.bound:
                continue
            backend.pipelined = self.sync == "step"
            with contained(self.who(backend), "bind"):
                backend.bind(self.spec, self.state)
            self.bound.append(backend)

    def _one_call_backend(self) -> Backend | None:
        """The backend that may run a whole step in one call (`Backend.compute_step`): under `backends.sync: step`,
        the one device backend every block names, when its class implements the call."""
        if self.sync != "step" or len(self.instances) != 1:
            return None
        backend = self.instances[0]
        if backend.host_resident or type(backend).compute_step is Backend.compute_step:
            return None
        return backend

    @staticmethod
    def _loc(backend: Backend) -> str:
        return HOST if backend.host_resident else backend.name

    def who(self, backend: Backend) -> str:
        """The backend as a contained call's line names it (`slamcore.boundary.describe`)."""
        names = self.__dict__.setdefault("_who", {})
        if id(backend) not in names:
            names[id(backend)] = describe(backend, "backend")
        return names[id(backend)]

    def _to_host(self, name: str) -> tuple[int, float]:
        holders = self.fresh[name]
        if HOST in holders:
            return 0, 0.0
        if self._final is not None and name in self._final[2]:
            raise RunError(f"'{name}' of every particle was not kept after the run (it keeps the best particle's "
                           f"map and {', '.join(sorted(n for n in FIELDS if HOST in self.fresh[n]))}): pass "
                           f"keep=(..., '{name}') to slamcore.run.run or run_session to keep it")
        loc = next(iter(sorted(holders)))
        t0 = time.perf_counter()
        backend = self.backends[loc]
        who = self.who(backend)
        with contained(who, f"download of '{name}'"):
            array = backend.download(name)
        check_field(who, f"download of '{name}'", name, array, self.state)  # as the host sees it
        block = self._written_by.pop(name, None)
        if block is not None and self._finite_in.get(block):
            check_finite(who, block, name, array, f"download of '{name}'", self._when)
        self.state[name] = array
        holders.add(HOST)
        return backend.device_nbytes(name, self.state), time.perf_counter() - t0

    def _make_current(self, name: str, loc: str) -> tuple[int, float]:
        if loc in self.fresh[name]:
            return 0, 0.0
        nbytes, secs = self._to_host(name)
        if loc in self.fresh[name]:  # the host was where it had to go
            return nbytes, secs
        t0 = time.perf_counter()
        backend = self.backends[loc]
        sent = None
        with contained(self.who(backend), f"upload of '{name}'"):
            if name in self.uniform:
                sent = backend.upload_uniform(name, self.state[name])
            else:
                backend.upload(name, self.state[name])
        self.fresh[name].add(loc)
        sent = backend.device_nbytes(name, self.state) if sent is None else int(sent)
        return nbytes + sent, secs + time.perf_counter() - t0

    def run_block(self, block: str, inputs: StepInputs) -> dict[str, Any]:
        """Run one block: move what it reads, run it, mark what it wrote. Returns the block's outputs."""
        spec = BLOCKS[block]
        if block == "association":
            self._check_ids(inputs)
        backend = self.assignment[block]
        loc = self._loc(backend)
        moved, moved_s = 0, 0.0
        for name in spec.reads:
            b, s = self._make_current(name, loc)
            moved += b
            moved_s += s
        closed = block in CLOSED_BLOCKS
        if closed:  # whether it was handed finite fields: known where each one's newest copy is the host's
            known = all(HOST in self.fresh[name] for name in spec.reads)
            fields = {name: self.state.arrays[name] for name in spec.reads}
            limit = np.inf if loc == HOST else float(np.finfo(np.float32).max)  # as a device's float32 holds them
            self._finite_in[block] = known and finite_floats(fields, limit)
            if known and not (self._finite_in[block] if loc == HOST else finite_floats(fields)):
                # it would hide them (FB5 resets the weights): stop here
                bad = [n for n in spec.reads if FIELDS[n].dtype == "f" and not np.all(np.isfinite(self.state[n]))]
                raise self._not_finite_before(block, inputs, ", ".join(f"{n} (written by {written_by(n)})"
                                                                        for n in bad))
        t0 = time.perf_counter()
        who = self.who(backend)
        with contained(who, block):  # what it raises or prints, exits included (slamcore.boundary)
            out = check_outputs(who, block, backend.compute(block, inputs), resolved=False, when=self._when,
                                particles=self.spec.particles)
            if self.sync == "block":
                backend.finish()
                if any(isinstance(v, Deferred) for v in out.values()):
                    out = check_outputs(who, block, resolve(out), when=self._when, particles=self.spec.particles)
        compute = time.perf_counter() - t0
        if loc == HOST:  # a host-resident backend wrote the host arrays: their dtype and shape as the schema says
            checked = self.__dict__.setdefault("_checked", {})  # arrays written in place need no second look
            for name in spec.writes:
                array = self.state.arrays[name]
                if checked.get(name) is not array or name == "ancestor":  # ancestors: values, M of them, each step
                    check_field(who, block, name, array, self.state)
                    checked[name] = array
                if closed and self._finite_in[block]:
                    check_finite(who, block, name, array, when=self._when)
        moved += backend.take_input_bytes()
        self._wrote(block, loc, closed)
        for key in out:
            self._output_of[key] = (who, block)
        self._check_neff(out, inputs)
        self._timed(block, compute, moved_s, moved)
        self.outputs.update(out)
        return out

    def _timed(self, row: str, compute: float, moved_s: float, moved: int) -> None:
        """A stats row's figures for this step (a block's, or ONE_CALL's)."""
        self.timed.append(row)
        st = self.stats[row]
        st.compute_s.append(compute)
        st.transfer_s.append(moved_s)
        st.transfer_bytes.append(moved)

    def _check_ids(self, inputs: StepInputs) -> None:
        if inputs.K and self.spec.association == "known" and inputs.ids is None:
            raise RunError("observations carry no landmark ids; set filter.association.method: ml")

    def _not_finite_before(self, block: str, inputs: StepInputs, fields: str) -> RunError:
        """The line for a closed block handed non-finite fields (a conforming FB3 overflowed on finite input):
        the health check's kind, naming the step and the fields with the blocks that write them."""
        z = np.asarray(inputs.z, float)
        largest = f"; its largest observation value is {np.max(np.abs(z)):.3g}" if z.size else ""
        return RunError(f"step {inputs.step} (t={inputs.t:.3f}): the estimate is not finite going into {block}; "
                        f"non-finite: {fields}; from {inputs.K} observations and {len(inputs.controls)} odometry "
                        f"readings{largest}; drop the outlier from the input or check the measurement noise "
                        "(measurement.sigma_*)")

    def _check_neff(self, out: dict[str, Any], inputs: StepInputs) -> None:
        """FB5's N_eff, once known, is finite: a NaN one from fields it was handed finite is its backend's fault;
        from fields it held itself (a device's own) the weights were not finite when it ran (the health check's
        kind of line: FB5 would otherwise hide them by resetting the weights)."""
        neff = out.get("neff")
        if neff is None or isinstance(neff, Deferred) or np.isfinite(neff):
            return
        who, block = self._output_of.get("neff", ("a backend", "FB5"))
        if self._finite_in.get(block):
            raise non_finite_output(who, block, "neff", neff, self._when, "finite log-weights")
        raise self._not_finite_before(block, inputs, f"log_weight (written by {written_by('log_weight')}; N_eff is "
                                                     f"{neff})")

    def begin_step(self, inputs: StepInputs) -> None:
        self._when = f" at step {inputs.step} (t={inputs.t:.3f})"  # for the lines of what a backend hands back
        self.state.begin_step(inputs.K)
        self._rows.clear()
        for backend in self.instances:
            with contained(self.who(backend), "begin_step"):
                backend.begin_step(inputs)
        for name in STEP_FIELDS:
            self.fresh[name] = {HOST}

    def _wrote(self, block: str, loc: str, closed: bool) -> None:
        """What a block's writes make stale: the summary and the best particle, the uniform first uploads, and
        every copy of its fields but the writer's."""
        writes = BLOCKS[block].writes
        if "pose" in writes or "log_weight" in writes:
            self._summary, self._summary_asked = None, False
            if "log_weight" in writes:
                self._best = None
        self.uniform.difference_update(writes)
        if self._rows:
            self._rows = {key: row for key, row in self._rows.items() if key[0] not in writes}
        for name in writes:
            self.fresh[name] = {loc}
            if closed and loc != HOST:  # checked when it comes in (`_to_host`)
                self._written_by[name] = block
            else:
                self._written_by.pop(name, None)

    def predict(self, inputs: StepInputs) -> None:
        """FB1 of a step: the step fields are sized for `inputs`, every particle's pose is sampled from the motion
        model and its noise-free prediction and covariance are kept for FB2 and FB3."""
        self._start_step(inputs)
        self.run_block(PIPELINE[0].name, inputs)

    def _start_step(self, inputs: StepInputs) -> None:
        """A step's start: its clock, its outputs and timing rows emptied, `begin_step` on its inputs."""
        self.outputs, self.timed, self._inner = {}, [], None
        self._t0 = time.perf_counter()
        self.begin_step(inputs)
        self._predicted = inputs

    def update(self, inputs: StepInputs) -> StepOutputs:
        """Association and FB2-FB5 of the step `predict` began, on `inputs`' observations; returns the blocks'
        outputs (`removed`, `map_drops`, `neff`, `resampled`). When a sensor brought the observations (inputs other
        than FB1's), the step fields are first sized for them."""
        if inputs is not self._predicted:
            self.begin_step(inputs)
        for block in PIPELINE[1:]:
            self.run_block(block.name, inputs)
        return self._end_step(inputs)

    def _end_step(self, inputs: StepInputs) -> StepOutputs:
        """The step's end: the backends finished (pipelined) and their device time taken, the deferred outputs
        resolved and checked."""
        for backend in self.instances:
            with contained(self.who(backend), "finish"):
                if self.sync == "step":
                    backend.finish()
                seconds = backend.take_device_seconds().items()
            for block, secs in seconds:
                self.stats[block].device_s.append(secs)
        groups: dict[tuple[str, str], dict[str, Any]] = {}  # a pipelined block's outputs, now they are known
        for key, value in self.outputs.items():
            groups.setdefault(self._output_of.get(key, ("a backend", "a block")), {})[key] = value
        via = " in compute_step" if self.timed == [ONE_CALL] else ""  # the lines name the call that returned them
        for (who, block), out in groups.items():
            if any(isinstance(v, Deferred) for v in out.values()):
                with contained(who, f"{block}'s outputs (Deferred)"):
                    self.outputs.update(check_outputs(who, block, resolve(out), when=via + self._when,
                                                      particles=self.spec.particles))
        self._check_neff(self.outputs, inputs)
        self._predicted = None
        self.step_wall_s.append(time.perf_counter() - self._t0)
        self.step_bytes.append(sum(self.stats[b].transfer_bytes[-1] for b in self.timed))
        return self.outputs

    def step(self, inputs: StepInputs) -> StepOutputs:
        """One whole step on the source's own observations (nothing observes between FB1 and the rest): in one call
        to the backend (`_one_call`) when one runs every block and holds the newest copy of what the step reads,
        else `predict`, then `update`."""
        backend = self._one_call
        if backend is not None and all(backend.name in self.fresh[n] for n in STEP_READS):
            out = self._step_in_one_call(backend, inputs)
            if out is not None:
                return out
            self.run_block(PIPELINE[0].name, inputs)
            return self.update(inputs)
        self.predict(inputs)
        return self.update(inputs)

    def _step_in_one_call(self, backend: Backend, inputs: StepInputs) -> StepOutputs | None:
        """The step's blocks in one `Backend.compute_step`; None (after `begin_step`) where the backend declines.
        Nothing moves (the backend holds what the blocks read), each block's outputs are checked as `run_block`
        checks them and its fields marked as its writes; the call's time is the ONE_CALL row of `stats`."""
        self._start_step(inputs)
        self._check_ids(inputs)
        who = self.who(backend)
        t0 = time.perf_counter()
        with contained(who, "compute_step"):
            got = backend.compute_step(inputs)
        if got is None:
            return None
        outs = check_step_outputs(who, got, tuple(BLOCKS), self._when, self.spec.particles)
        compute = time.perf_counter() - t0
        for block, out in outs.items():
            self._finite_in.pop(block, None)  # handed the device's own fields: checked when they come in
            self._wrote(block, backend.name, block in CLOSED_BLOCKS)
            for key in out:
                self._output_of[key] = (who, block)
            self.outputs.update(out)
        self._timed(ONE_CALL, compute, 0.0, backend.take_input_bytes())
        return self._end_step(inputs)

    def can_chunk(self) -> bool:
        """Whether the next steps may go in one `Backend.compute_steps` call (`steps`): the backend that would run
        a step in one call implements it and holds the newest copy of every field a step reads."""
        backend = self._one_call
        return (backend is not None and type(backend).compute_steps is not Backend.compute_steps
                and all(backend.name in self.fresh[n] for n in STEP_READS))

    def steps(self, inputs: list[StepInputs]) -> list[tuple[StepOutputs, KeptStep]] | None:
        """Several whole steps in one `Backend.compute_steps` call and one wait (`backends.chunk`; `can_chunk`):
        `start_steps`, then `end_steps`; None (after the first step's `begin_step`) where the backend declines."""
        started = self.start_steps(inputs)
        return None if started is None else self.end_steps(started)

    def start_steps(self, inputs: list[StepInputs]) -> tuple | None:
        """Issue several whole steps in one `Backend.compute_steps` call, without waiting: each step's outputs
        checked as `compute_step`'s are, the fields marked as the last step's writes; what `end_steps` takes, or
        None (after the first step's `begin_step`) where the backend declines. Until `end_steps`, the device runs
        them while the host may make the records of the chunk before (`enter`)."""
        backend, n = self._one_call, len(inputs)
        t0 = time.perf_counter()
        self._start_step(inputs[0])
        for inp in inputs:
            self._check_ids(inp)
        who = self.who(backend)
        t1 = time.perf_counter()
        with contained(who, "compute_steps"):
            got = backend.compute_steps(inputs)
            if got is not None and (not isinstance(got, list) or len(got) != n):
                raise TypeError(f"it returned {type(got).__name__ if not isinstance(got, list) else len(got)} "
                                f"for {n} steps, not a list of each step's outputs")
        if got is None:
            self.chunks_declined += 1
            return None
        self.state.begin_step(inputs[-1].K)  # the step fields the backend holds are the last step's
        outs = []
        for inp, step_out in zip(inputs, got, strict=True):
            self._when = f" at step {inp.step} (t={inp.t:.3f})"
            outs.append(check_step_outputs(who, step_out, tuple(BLOCKS), self._when, self.spec.particles,
                                           "compute_steps"))
        call_s, in_bytes = time.perf_counter() - t1, backend.take_input_bytes()
        for block, out in outs[-1].items():
            self._finite_in.pop(block, None)
            self._wrote(block, backend.name, block in CLOSED_BLOCKS)
            for key in out:
                self._output_of[key] = (who, block)
        return inputs, outs, call_s, in_bytes, time.perf_counter() - t0

    def end_steps(self, started: tuple) -> list[tuple[StepOutputs, KeptStep]]:
        """The steps `start_steps` issued, finished (the backend's one wait): each step's outputs resolved and
        checked and what the backend kept of it (`Backend.kept_steps`), in order. The call's time and the wall
        time of issuing and finishing are shared evenly among the steps (the ONE_CALL row, `step_wall_s`);
        `enter(j)` then makes step j the current one for its estimate and health check."""
        inputs, outs, call_s, in_bytes, issued_s = started
        backend, n = self._one_call, len(inputs)
        who = self.who(backend)
        t0 = time.perf_counter()
        with contained(who, "finish"):
            backend.finish()
            seconds = backend.take_device_seconds().items()
            kept = self._kept(backend.kept_steps(), n)
        for block, secs in seconds:
            self.stats[block].device_s.extend([secs / n] * n)
        done = []
        wall = issued_s + time.perf_counter() - t0
        for j, (inp, out) in enumerate(zip(inputs, outs, strict=True)):
            try:  # a step's failure is raised when its record is made (`enter`), the steps before it handed out
                resolved = self._resolved(who, inp, out)
            except SlamcoreError as exc:
                resolved, kept[j] = {}, exc
            share = in_bytes // n + (in_bytes % n if j == 0 else 0)
            self.timed = []
            self._timed(ONE_CALL, call_s / n, 0.0, share)
            self.step_wall_s.append(wall / n)
            self.step_bytes.append(share)
            done.append((resolved, kept[j]))
        self._predicted = None
        return done

    @staticmethod
    def _kept(kept: Any, n: int) -> list[KeptStep]:
        """A backend's `kept_steps` after a chunk of n steps, checked: n `KeptStep`s (their particles when read:
        `_inner_fields`)."""
        ok = isinstance(kept, list) and len(kept) == n and all(
            isinstance(x, KeptStep) and (x.summary is None or isinstance(x.summary, ParticleSummary))
            and callable(x.particles) and isinstance(x.best, int) and isinstance(x.rows, dict)
            and set(KEPT_ROWS) <= set(x.rows) for x in kept)
        if not ok:
            raise TypeError(f"its kept_steps() after compute_steps gave {type(kept).__name__}, not a list of {n} "
                            f"KeptStep (one a step, with the best particle and its rows of {', '.join(KEPT_ROWS)})")
        return kept

    def _inner_fields(self) -> dict[str, np.ndarray]:
        """The pose and log_weight a backend kept of the current step inside a chunk, read once and checked."""
        if self._inner_read is None:
            who = self.who(self._one_call)
            M = self.spec.particles
            with contained(who, "KeptStep.particles"):
                got = self._inner.particles()
                if not isinstance(got, dict) or np.shape(got.get("pose")) != (M, 3) or \
                        np.shape(got.get("log_weight")) != (M,):
                    raise TypeError(f"it returned {type(got).__name__}, not {{'pose': ({M}, 3), 'log_weight': "
                                    f"({M},)}} arrays")
            st = self.stats[READBACK]
            st.transfer_bytes.append(self._one_call.take_input_bytes())
            st.transfer_s.append(0.0)
            self._inner_read = {n: np.ascontiguousarray(got[n], float) for n in ("pose", "log_weight")}
            for a in self._inner_read.values():
                a.flags.writeable = False
        return self._inner_read

    def _resolved(self, who: str, inp: StepInputs, out: dict[str, dict]) -> StepOutputs:
        """One step's outputs of a chunk, resolved and checked as `_end_step` checks them."""
        self._when = f" at step {inp.step} (t={inp.t:.3f})"
        resolved: StepOutputs = {}
        for block, block_out in out.items():
            if any(isinstance(v, Deferred) for v in block_out.values()):
                with contained(who, f"{block}'s outputs (Deferred)"):
                    block_out = check_outputs(who, block, resolve(block_out), when=" in compute_steps" +
                                              self._when, particles=self.spec.particles)
            resolved.update(block_out)
        self._check_neff(resolved, inp)
        return resolved

    def enter(self, j: int, chunk: list[tuple[StepOutputs, KeptStep]], held: bool = False) -> None:
        """Make step j of a chunk (`end_steps`) the current step for its estimate and health check: its outputs,
        its timing row, its particle summary and best particle, and (but for the chunk's last step, whose fields
        the backend holds, unless `held`: the next chunk was issued before its records) its pose and log_weight
        as `fetch` serves them; any other field of such a step is not kept."""
        self.outputs, kept = chunk[j]
        self.timed = [ONE_CALL]
        if isinstance(kept, SlamcoreError):  # this step's outputs failed their check (`end_steps`)
            raise kept
        self._summary, self._summary_asked = kept.summary, True
        self._best = kept.summary.best if kept.summary is not None and kept.summary.best >= 0 else None
        self._inner = None if j == len(chunk) - 1 and not held else kept
        self._inner_read = None

    def load(self, state: ParticleSet) -> None:
        """Make a copy of `state` the newest copy of every field (a restart from a saved state, or a lockstep
        comparison of two schedulers): backends get it when a block next reads it."""
        for name, array in state.arrays.items():
            self.state.arrays[name] = array.copy()
        for name in STEP_FIELDS:  # those `state` has not made yet are made for its dims when asked for
            if name not in state.arrays:
                self.state.arrays.pop(name, None)
        self.state.dims = dict(state.dims)
        self.fresh = {f.name: {HOST} for f in SCHEMA}
        self.uniform.clear()
        self._rows.clear()
        self._summary = self._best = None
        self._summary_asked = False
        self.__dict__.pop("_row_shapes", None)

    def fetch(self, *names: str) -> dict[str, np.ndarray]:
        """Host copies of fields (downloaded when a backend holds the newer copy); counted under 'readback'. Inside
        a chunk of steps (`enter`), the step's pose and log_weight as the backend kept them."""
        if self._inner is not None:
            missing = [n for n in names if n not in ("pose", "log_weight")]
            if missing:
                raise NotKeptError(f"{', '.join(missing)} of a step inside a chunk of steps (backends.chunk) was "
                                   "not kept: only its pose and log_weight are; set backends.chunk: 1")
            kept = self._inner_fields()
            return {n: kept[n] for n in names}
        moved, secs = 0, 0.0
        for name in names:
            b, s = self._to_host(name)
            moved, secs = moved + b, secs + s
        st = self.stats[READBACK]
        st.transfer_bytes.append(moved)
        st.transfer_s.append(secs)
        return {name: self.state[name] for name in names}

    def keep_final(self, whole: tuple[str, ...]) -> None:
        """Before the backends close: host copies of the fields `whole` (every particle's entries) and of the best
        particle's entries of every other persistent field, which is what stays readable once they are closed
        (`fetch` of another field then raises RunError, `fetch_particle` serves the best particle). The end of a
        run moves its outputs' share of the maps, not every particle's."""
        self.fetch(*whole)
        m = self.best_particle()
        rest = [n for n in PERSISTENT if HOST not in self.fresh[n]]
        self._final = (m, self.fetch_particle(m, *rest), frozenset(rest))

    def leave_chunk(self) -> None:
        """After a run's last record: the particle set read from here on (the run's end) is the backend's, also
        where the run stopped inside a chunk (a failure or a second stop signal), whose last state it then is."""
        self._inner = self._inner_read = None

    def _inner_rows(self, m: int, names: tuple[str, ...]) -> dict[str, np.ndarray]:
        """The rows a backend kept of the best particle of the current step inside a chunk (`KeptStep.rows`);
        any other particle's, or another field, was not kept (RunError)."""
        kept = self._inner
        missing = [n for n in names if n not in kept.rows]
        if m != kept.best or missing:
            what = f"particle {m}'s {', '.join(names)}" if m != kept.best else ", ".join(missing)
            raise NotKeptError(f"{what} of a step inside a chunk of steps (backends.chunk) was not kept: only the "
                               f"best particle's ({kept.best}) {', '.join(kept.rows)} are; set backends.chunk: 1")
        for name in names:
            self._check_row(name, kept.rows[name])
        return {n: kept.rows[n] for n in names}

    def fetch_particle(self, m: int, *names: str) -> dict[str, np.ndarray]:
        """Particle m's entries of fields, from the backend holding the newest copy when it can send one particle
        (`Backend.download_particle`), else from the host copy (downloaded whole); counted under 'readback'. After
        `keep_final` the best particle's entries come from what it kept. Entries read once are served again until a
        block writes their field or the next step begins (the health check and the sinks read the same particle),
        read-only. Inside a chunk of steps, the best particle's rows the chunk kept (`_inner_rows`)."""
        if self._inner is not None:
            return self._inner_rows(m, names)
        out = {}
        moved, secs = self._read_rows(m, names)
        for name in names:
            holders = self.fresh[name]
            if self._final is not None and name in self._final[2] and m == self._final[0]:
                out[name] = self._final[1][name]
                continue
            if (name, m) in self._rows:
                out[name] = self._rows[name, m]
                continue
            if HOST not in holders:
                backend = self.backends[next(iter(sorted(holders)))]
                t0 = time.perf_counter()
                with contained(self.who(backend), f"download_particle of '{name}'"):
                    row = backend.download_particle(name, m)
                    if row is not None:
                        self._check_row(name, row)
                if row is not None:
                    out[name] = self._row(name, m, row)
                    moved += backend.device_nbytes(name, self.state) // self.state.M
                    secs += time.perf_counter() - t0
                    continue
            b, s = self._to_host(name)
            moved, secs = moved + b, secs + s
            out[name] = self._row(name, m, self.state[name][m])
        st = self.stats[READBACK]
        st.transfer_bytes.append(moved)
        st.transfer_s.append(secs)
        return out

    def _read_rows(self, m: int, names: tuple[str, ...]) -> tuple[int, float]:
        """Ask each backend holding two or more of `names` for them at once (`Backend.download_particle_fields`):
        what it sends joins the rows read this step (`fetch_particle` then serves them). Returns its bytes and
        seconds."""
        moved, secs = 0, 0.0
        final = self._final[2] if self._final is not None and m == self._final[0] else frozenset()
        wanted: dict[str, list[str]] = {}
        for name in names:
            holders = self.fresh[name]
            if name not in final and (name, m) not in self._rows and HOST not in holders:
                wanted.setdefault(next(iter(sorted(holders))), []).append(name)
        for loc, group in wanted.items():
            if len(group) < 2:
                continue
            backend, t0 = self.backends[loc], time.perf_counter()
            with contained(self.who(backend), "download_particle_fields"):
                rows = backend.download_particle_fields(m, tuple(group))
                if rows is not None and not isinstance(rows, dict):
                    raise TypeError(f"it returned {type(rows).__name__}, not a dict of the fields asked for")
                for name in group if rows is not None else ():
                    if name not in rows:
                        raise TypeError(f"it returned no '{name}' (asked for {', '.join(group)})")
                    self._check_row(name, rows[name])
            if rows is None:
                continue
            for name in group:
                self._row(name, m, rows[name])
            moved += sum(backend.device_nbytes(n, self.state) for n in group) // self.state.M
            secs += time.perf_counter() - t0
        return moved, secs

    def _check_row(self, name: str, row: Any) -> None:
        """A backend's row of one particle: an array of the field's shape without M."""
        shapes = self.__dict__.setdefault("_row_shapes", {})  # the fields' rows as the dims stand (K: a step's)
        key = (name, self.state.dims.get("K"))
        want = shapes.get(key)
        if want is None:
            want = shapes[key] = FIELDS[name].resolve(self.state.dims)[1:]
        if not isinstance(row, (np.ndarray, np.generic)) or np.shape(row) != want:
            got = f"shape {np.shape(row)}" if isinstance(row, (np.ndarray, np.generic)) else type(row).__name__
            raise TypeError(f"its '{name}' of one particle is {got}, not an array of shape {want}")

    def _row(self, name: str, m: int, row: Any) -> Any:
        if isinstance(row, np.ndarray):
            row = row.view()
            row.flags.writeable = False
        self._rows[name, m] = row
        return row

    def _where_particles(self, method: str, kind: type) -> Any:
        """What `method` (`Backend.mean_pose`, `Backend.particle_summary`) computes on the backend holding the
        newest pose and log_weight (a `kind`, else the plugin's one-line failure), counted under readback; None
        where the host holds them or it computes none."""
        holders = self.fresh["pose"] & self.fresh["log_weight"]
        if HOST in holders:
            return None
        for loc in sorted(holders):
            backend = self.backends[loc]
            t0 = time.perf_counter()
            with contained(self.who(backend), method):
                got = getattr(backend, method)()
                if got is not None and not isinstance(got, kind):
                    raise TypeError(f"it returned {type(got).__name__}, not {kind.__name__} or None")
            if got is not None:
                st = self.stats[READBACK]
                st.transfer_bytes.append(backend.take_input_bytes())
                st.transfer_s.append(time.perf_counter() - t0)
                return got
        return None

    def summary(self) -> ParticleSummary | None:
        """The particle summary of the newest pose and log_weight (`slamcore.pose_estimate.ParticleSummary`) from
        the backend holding both (`Backend.particle_summary`), computed once until a block writes either; None
        where the host holds them or the backend computes none (the caller then fetches pose and log_weight)."""
        if not self._summary_asked:  # once: the estimate, the health check and the best particle ask
            self._summary_asked = True
            self._summary = self._where_particles("particle_summary", ParticleSummary)
            if self._summary is not None and self._summary.best >= 0:
                self._best = self._summary.best
        return self._summary

    def best_particle(self) -> int:
        """The highest-weight particle (numpy's argmax of log_weight): from the particle summary where a backend
        computes one, else from the host copy of log_weight."""
        if self._best is None:
            self.summary()
        if self._best is None:  # no summary, or one with no finite weight (the host copy: numpy's first NaN)
            self._best = int(np.argmax(self.fetch("log_weight")["log_weight"]))
        return self._best

    def mean_pose(self) -> np.ndarray:
        """The weighted mean pose (circular mean for the heading), on the backend holding the particles when it
        can compute it there: from its particle summary (`summary`, which the health check reads too, so a step
        reduces its particles once), else `Backend.mean_pose`; else on the host."""
        summary = self.summary()
        pose = None if summary is None else summary.mean_pose()
        if pose is not None:
            return pose
        pose = self._where_particles("mean_pose", np.ndarray)
        if pose is not None:
            return pose
        f = self.fetch("pose", "log_weight")
        return weighted_mean_pose(f["pose"], f["log_weight"])

    def close(self) -> None:
        """Close every bound backend, each one even when another fails; the first failure is raised after."""
        failed = None
        bound, self.bound = self.bound, []  # each is closed once: a run closes them before its sinks finish
        for backend in bound:
            try:
                with contained(self.who(backend), "close"):
                    backend.close()
            except RunError as exc:
                failed = failed or exc
        if failed is not None:
            raise failed
