"""`Session`: one run built from a validated config, the only place a run is assembled, and its step.

`slamcore run`, `replay`, `bench`, `import`, the conformance lockstep and the tests build runs through it: the
filter's spec, the backends (each `backends.options.NAME` validated once; unknown or unavailable backends
refused with one line), the source, the sensor, the particle set at the source's initial pose and the scheduler.

`Session.step(k, step)` is the one recipe of a step, the paper's: predict (FB1), observe (the sensor, on the
best particle's prediction), update (association, FB2-FB5), estimate, and the health check; it returns the
step's `StepRecord`. A library user writes their own loop with it, as filterpy's users do:

    session = Session(load_config("configs/sim.yaml"))
    for k, step in session.steps():
        record = session.step(k, step)
        print(record.inputs.t, record.pose)
    session.close()

`Session.records(reads)` is the same loop as `slamcore run` makes it, in chunks of steps under `backends.chunk`
(a record whose particle set a chunk did not keep refuses reads of it; `reads(k)` says where to keep it).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from slamcore.backend import Backend, FilterSpec
from slamcore.blocks import BLOCK_NAMES, StepInputs
from slamcore.boundary import PluginError, availability, contained, describe, sensor_arrays, source_call, step_arrays
from slamcore.config import RunConfig, describe_validation_error
from slamcore.errors import ConfigError, RunError, SlamcoreError, warn_once
from slamcore.health import Health
from slamcore.memory import available_memory, memory_limit
from slamcore.models.motion import integrate
from slamcore.outdir import OutputFolder
from slamcore.plugins import Registry, get_registry
from slamcore.pose_estimate import BoundedFollow, PoseEstimate, dominant_cluster
from slamcore.results import NotKept, Observations, ParticleView, StepRecord, StepTiming
from slamcore.scheduler import Scheduler
from slamcore.sensor import Sensor, best_particle_prediction
from slamcore.sinks.base import Sink
from slamcore.sources import Source, Step
from slamcore.state import PERSISTENT, ParticleSet, set_bytes
from slamcore.units import size


def build_spec(cfg: RunConfig) -> FilterSpec:
    """The filter's constants of a run."""
    f = cfg.filter
    return FilterSpec(
        particles=f.particles, capacity=f.map_capacity, motion=cfg.motion, measurement=cfg.measurement,
        seed=cfg.seed, association=f.association.method, new_landmark_p=f.association.new_landmark_p,
        existence_initial=f.existence_initial, existence_miss=f.existence_miss,
        gate_chi2=f.association.gate_chi2, descriptor_gate=f.association.descriptor_gate,
        association_order=f.association.order, association_joint=f.association.joint, map_full=f.map_full,
        resampling=f.resampling.scheme, resampling_threshold=f.resampling.threshold, weights=f.weights,
    )


def build_backends(cfg: RunConfig, registry: Registry) -> dict[str, Backend]:
    """One backend instance per backend name, assigned to every block; refuses unknown or unavailable ones."""
    options = {}  # every section is checked, those of backends this run leaves unused too
    for name, section in cfg.backends.options.items():
        try:
            cls = registry.backend(name)
        except ConfigError as exc:
            raise ConfigError(f"backends.options.{name}: {exc}") from None
        options[name] = cls.parse_options(section)
    instances: dict[str, Backend] = {}
    assignment: dict[str, Backend] = {}
    for block in BLOCK_NAMES:
        name = cfg.backends.for_block(block)
        key = "default" if getattr(cfg.backends, block) is None else block
        try:
            cls = registry.backend(name)
        except ConfigError as exc:
            raise ConfigError(f"backends.{key}: {exc}") from None
        if block not in cls.blocks:
            raise ConfigError(f"backends.{key}: backend '{name}' does not implement {block} "
                              f"(it implements: {', '.join(sorted(cls.blocks))})")
        if name not in instances:
            avail = availability(cls)
            if not avail.ok:
                raise ConfigError(f"backends.{key}: backend '{name}' cannot run here: {avail.reason}")
            with contained(describe(cls, "backend"), "__init__"):
                instances[name] = cls(options.get(name))
        assignment[block] = instances[name]
    return assignment


def _plugin_options(cls: type, section: Any, prefix: str) -> Any:
    """A plugin's `Options` validated from its config section, errors as one line naming the key."""
    try:
        return cls.Options.model_validate(section.model_dump())
    except ValidationError as exc:
        raise ConfigError(f"config: {describe_validation_error(exc, prefix, cls.Options)}") from None


def open_source(cfg: RunConfig, registry: Registry | None = None) -> Source:
    """The configured source (`source.kind`), its options validated."""
    cls = (registry or get_registry()).source(cfg.source.kind)
    options = _plugin_options(cls, cfg.source, "source.")
    with contained(describe(cls, "source"), "__init__"):
        return cls(options, cfg)


def open_sensor(cfg: RunConfig, registry: Registry | None = None) -> Sensor | None:
    """The configured sensor adapter (`sensor.kind`), or None for `none`."""
    if cfg.sensor.kind == "none":
        return None
    cls = (registry or get_registry()).sensor(cfg.sensor.kind)
    options = _plugin_options(cls, cfg.sensor, "sensor.")
    with contained(describe(cls, "sensor"), "__init__"):
        return cls(options, cfg)


def check_association(cfg: RunConfig, source: Source, sensor: Sensor | None) -> None:
    """Known association needs landmark ids: a config asking for it from observations that have none validates,
    but cannot run (issue 27, rule 3), so it is refused here, before the first step (ConfigError, exit 2, naming
    both keys). The observations are the sensor's where there is one (`Sensor.gives_ids`), else the source's
    (`Source.carries_ids`: the simulator's and UTIAS's unless `hide_ids`, none from CARMEN, the vehicle logs,
    KITTI or the camera world, a log's as it recorded them). Where the one that gives them cannot tell before the
    data (None: a plugin's), the first step without ids stops the run instead (the scheduler's RunError)."""
    if cfg.filter.association.method != "known":
        return
    if sensor is not None:
        gives = type(sensor).gives_ids
        why = f"sensor.kind: {cfg.sensor.kind} gives observations without landmark ids"
    else:
        with contained(describe(source, "source"), "carries_ids"):
            gives = source.carries_ids()
        hidden = getattr(source.options, "hide_ids", False) is True
        why = ("source.hide_ids: true drops the landmark ids" if hidden
               else f"source.kind: {cfg.source.kind} gives observations without landmark ids")
    if gives is False:
        fix = "; set filter.association.method: ml" + (", or source.hide_ids: false" if "hide_ids" in why else "")
        raise ConfigError(f"filter.association.method: known needs landmark ids, but {why}{fix}")


QUIET_STEPS = 20  # steps without a sensor's data before the run says so
# the host set, FB5's resampled copy and a backend's own; on the dev VM numpy peaked at 342 MB for a 156 MB set
# (`/usr/bin/time -f %M slamcore run /dev/null --set filter.particles=20000 --set steps=30`, 2026-12-17)
COPIES = 3


def check_memory(spec: FilterSpec, best_path_steps: int | None = None, available: int | None = None) -> int:
    """The run's estimated peak memory; one line (exit 2) before anything is allocated when it exceeds what this
    process can have (`memory_limit`: MemAvailable, RLIMIT_AS, cgroup limits), naming which limit. Returns the
    estimate in bytes."""
    one = set_bytes(spec.particles, spec.capacity, spec.dim, anchor_dim=spec.anchor_dim, desc_dim=spec.desc_dim)
    need = COPIES * one + (28 * spec.particles * best_path_steps if best_path_steps else 0)
    limit = memory_limit() if available is None else (available, "MemAvailable")
    have, what = limit if limit is not None else (None, "")
    if have is not None and need > have:
        raise ConfigError(f"filter.particles={spec.particles} with filter.map_capacity={spec.capacity} needs about "
                          f"{size(need)} ({COPIES} copies of a {size(one)} particle set"
                          f"{' and the best path' if best_path_steps else ''}); this process can have "
                          f"{size(have)}, set by {what}; lower filter.particles or filter.map_capacity")
    return need


def check_step(k: int, t: float, last_t: float, controls: np.ndarray, z: np.ndarray,
               ids: np.ndarray | None = None) -> None:
    """One line naming the step for input a filter cannot use: time going back, NaN or infinite values, landmark
    ids that do not pair with the observations, and a step at the previous step's time that carries odometry.
    A step's duration is t - last_t; its odometry readings (u1, u2, dt) span time, so a step of zero duration
    with readings of positive dt contradicts itself (a repeated time stamp, or times cut to too few digits) and is
    refused. A step at the same time without odometry (more observations at that time) is allowed."""
    if not np.isfinite(t) or t < last_t:
        raise RunError(f"step {k}: time {t} is before the previous step's {last_t}; sort the input by time")
    if not np.all(np.isfinite(controls)):
        raise RunError(f"step {k} (t={t:.3f}): NaN or infinite odometry; clean the input or drop those readings")
    span = float(np.sum(np.asarray(controls, float).reshape(-1, 3)[:, 2])) if np.size(controls) else 0.0
    if t == last_t and span > 0:
        raise RunError(f"step {k} (t={t:.3f}): the same time as the previous step, yet its odometry spans "
                       f"{span:.3g} s; a step of zero duration cannot carry odometry: give each step its own time, "
                       "or merge the two steps")
    if not np.all(np.isfinite(z)):
        raise RunError(f"step {k} (t={t:.3f}): NaN or infinite observation; clean the input or drop it")
    if ids is not None and np.shape(ids) != (len(z),):
        raise RunError(f"step {k} (t={t:.3f}): {len(z)} observations but {np.size(ids)} landmark ids; each "
                       "observation needs one id (or give none)")


def check_sinks_write(out: str | Path, wanted: list[type[Sink]]) -> None:
    """Refuse (ConfigError, exit 2) an output folder that no sink would write a file into: the built-in sinks (the
    `sinks` plugin) left out by SLAMCORE_PLUGINS, or only sinks of a third party's that write none."""
    if any(cls.writes_files for cls in wanted):
        return
    import os

    chosen = os.environ.get("SLAMCORE_PLUGINS", "").strip()
    why = f"SLAMCORE_PLUGINS={chosen} leaves out" if chosen else "no loaded plugin is"
    raise ConfigError(f"--out {out}: no sink writes files, so the folder would stay empty ({why} the `sinks` "
                      "plugin, which writes summary.json, the trajectories and run.mcap); add sinks to "
                      "SLAMCORE_PLUGINS, or leave --out out")


class Session:
    """One run's parts, built from a validated config. `assignment` (block -> backend instance) replaces the
    config's backends (a lockstep run of two schedulers); `source` shares another session's source."""

    def __init__(self, config: RunConfig, registry: Registry | None = None,
                 assignment: dict[str, Backend] | None = None, source: Source | None = None):
        self.registry = registry or get_registry()
        self.backends = assignment or build_backends(config, self.registry)
        self.source = source or open_source(config, self.registry)
        self._source_who = describe(self.source, "source")
        #: a source hook, a sensor's constructor or a backend's bind that failed before the first step (contained):
        #: the run stops before its first step, its outputs finished with the error (`slamcore.run.run_session`)
        self.start_failure: PluginError | None = None
        self._length: list[int | None] = []
        self.config = config = self.source_hook("resolve_config", config, config)
        self.spec = build_spec(config)
        try:  # a sensor whose constructor fails: the run stops before its first step, its outputs finished
            self.sensor = open_sensor(config, self.registry)
        except PluginError as exc:
            self.sensor, self.start_failure = None, self.start_failure or exc
        if self.sensor is not None or config.sensor.kind == "none":
            check_association(config, self.source, self.sensor)
        spec = self.spec
        check_memory(spec, self.expected_steps() if config.output.best_path else None)
        self.state = ParticleSet(spec.particles, spec.capacity, spec.dim, anchor_dim=spec.anchor_dim,
                                 desc_dim=spec.desc_dim)
        #: the source's initial pose, checked once (the particles and the evaluator's dead reckoning start there)
        self.initial_pose = self.source_hook("initial_pose", np.zeros(3))
        self.state.set_initial_pose(self.initial_pose)
        self.dead_reckoning = np.asarray(self.initial_pose, float).copy()  # the controls integrated, a step
        self.scheduler = Scheduler(spec, self.backends, self.state, sync=config.backends.sync, bind=False,
                                   uniform=PERSISTENT)  # as ParticleSet and set_initial_pose made them
        try:
            self.scheduler.bind()
        except PluginError as exc:
            self.start_failure = self.start_failure or exc
        self._last_t = -np.inf
        self.output: OutputFolder | None = None
        self._with_data = self._without_data = 0  # steps with and without the sensor's raw data
        #: what the sinks read the particle set through (read-only host copies)
        self.particles = ParticleView(self.scheduler)
        self.health = Health(self.scheduler)
        f = config.filter  # the continuous answer's state (`filter.estimate_follow`), None without it
        self.follow = BoundedFollow(f.estimate_follow_m, np.radians(f.estimate_follow_deg)) \
            if f.estimate_follow else None

    def source_hook(self, hook: str, fallback: Any, *args: Any) -> Any:
        """A source hook called before the first step (`slamcore.boundary.source_call`: contained, its return
        checked). One that fails gives `fallback` and is kept as `start_failure` (the first such failure), so the
        run stops before its first step with its outputs finished, 0 steps and the error in summary.json, instead of
        failing before its sinks exist."""
        try:
            return source_call(self.source, hook, *args)
        except PluginError as exc:
            self.start_failure = self.start_failure or exc
            return fallback

    def steps(self) -> Iterator[tuple[int, Step]]:
        """The source's steps with their index, `config.steps` at most (none read beyond it); each of the
        source's own steps is a contained call (`slamcore.boundary`)."""
        end = object()
        with contained(self._source_who, "steps"):
            steps = iter(self.source.steps())
        k = 0
        while self.config.steps is None or k < self.config.steps:
            with contained(self._source_who, f"steps (reading step {k})"):
                step = next(steps, end)
            if step is end:
                return
            yield k, step
            k += 1

    def expected_steps(self) -> int | None:
        """The steps the run will take, when known before the first: `steps` and the source's length."""
        if not self._length:  # asked once: a failure is kept as the run's start_failure (`source_hook`)
            self._length.append(self.source_hook("length", None))
        length = self._length[0]
        known = [n for n in (self.config.steps, length) if n is not None]
        return min(known) if known else None

    def inputs(self, k: int, step: Step) -> StepInputs:
        """Step k's inputs as the filter takes them, checked: shapes and types at the boundary
        (`slamcore.boundary.step_arrays`), then time order and finite values (`check_step`)."""
        t, controls, z, ids, desc = step_arrays(self._source_who, k, step, self.spec.measurement.obs_dim)
        check_step(k, t, self._last_t, controls, z, ids)
        self._last_t = t
        self._k = k
        return StepInputs(k, t, controls, z, ids, desc)

    def step(self, k: int, step: Step) -> StepRecord:
        """One step of the filter on the source's step k: `predict`, then `update` (observe, association and
        FB2-FB5, estimate, health). A step that fails stops with one line (RunError, or a PluginError naming the
        plugin); the record is read-only. Without a sensor nothing observes between FB1 and the rest, so the
        scheduler may hand the whole step to one backend in one call (`Scheduler.step`)."""
        if self.sensor is None:
            inputs = self.inputs(k, step)
            return self._record(step, inputs, None, self.scheduler.step(inputs))
        return self.update(step, self.predict(k, step))

    def records(self, reads: Callable[[int], bool] = lambda k: True,
                stop: Callable[[], bool] = lambda: False) -> Iterator[StepRecord]:
        """Every step's record, in order: a step at a time (`step`), or under `backends.chunk` in chunks of steps
        (`step_chunk`), each ending at the chunk's size or at a step `k` where `reads(k)` (a sink reads the
        particle set there). A chunk that ended at its size has its records made once the next chunk is issued,
        so that the device runs the next while the host makes them, unless `stop()` (a stop was asked for): then
        they are made at once, the last one holding the particle set, and no more steps run. A step whose inputs
        fail their check, or a source that fails, first lets the steps before it run and be handed out, then
        raises."""
        chunk = self.config.backends.chunk
        if chunk == 1 or self.sensor is not None:
            for k, step in self.steps():
                yield self.step(k, step)
            return
        held = None  # a chunk that ran, whose records wait for the next chunk's issue
        try:
            for batch, by_read in self._batches(chunk, reads):
                if held is not None and stop():
                    ready, held = held, None
                    yield from self._chunk_records(*ready)
                    return
                started = None
                if held is not None and len(batch) > 1 and self.scheduler.can_chunk():
                    started = self.scheduler.start_steps([inp for _, inp in batch])
                if held is not None:
                    ready, held = held, None
                    yield from self._chunk_records(*ready, held=True)
                if started is None:
                    held = yield from self.step_chunk(batch, hold=not by_read)
                elif by_read:
                    yield from self._chunk_records(batch, self.scheduler.end_steps(started))
                else:
                    held = (batch, self.scheduler.end_steps(started))
        except SlamcoreError:
            if held is not None:
                ready, held = held, None
                yield from self._chunk_records(*ready, held=True)
            raise
        if held is not None:  # the run's last chunk: nothing was issued after it
            yield from self._chunk_records(*held)

    def _batches(self, chunk: int, reads: Callable[[int], bool]) -> Iterator[tuple[list, bool]]:
        """The source's steps with their inputs checked, in batches of `chunk` that end early at a step where
        `reads`, each with whether it ended so (the run's last batch, and one cut short by a failure, count as
        read: nothing runs after them). A failure first hands out the batch before it."""
        batch: list[tuple[Step, StepInputs]] = []
        try:
            for k, step in self.steps():
                batch.append((step, self.inputs(k, step)))
                read = reads(k)
                if read or len(batch) == chunk:
                    ready, batch = batch, []
                    yield ready, read
        except SlamcoreError:
            if batch:
                yield batch, True
            raise
        if batch:
            yield batch, True

    def step_chunk(self, batch: list[tuple[Step, StepInputs]], hold: bool = False):
        """Steps whose inputs are checked (`inputs`), in one call to the backend where it runs them so
        (`Scheduler.steps`, `backends.chunk`), else one at a time; their records, in order, each as it is made
        (a step that fails its health check leaves those before it handed out). With `hold`, a chunk's records
        are not made: it is returned, as (its steps, `Scheduler.end_steps`' answer), for `_chunk_records`."""
        while batch:
            chunk = self.scheduler.steps([inp for _, inp in batch]) if (
                len(batch) > 1 and self.scheduler.can_chunk()) else None
            if chunk is None:
                (step, inputs), batch = batch[0], batch[1:]
                yield self._record(step, inputs, None, self.scheduler.step(inputs))
                continue
            if hold:
                return batch, chunk
            yield from self._chunk_records(batch, chunk)
            batch = []
        return None

    def _chunk_records(self, batch: list[tuple[Step, StepInputs]], chunk: list, held: bool = False
                       ) -> Iterator[StepRecord]:
        """A chunk's records, in order. A step inside it holds no particle set (`slamcore.results.NotKept`), nor
        does its last one when `held` (the next chunk was issued first); else the last one holds the backend's."""
        last = batch[-1][1].step
        for j, (step, inputs) in enumerate(batch):
            self.scheduler.enter(j, chunk, held)
            kept = not held and j == len(batch) - 1
            view = self.particles if kept else NotKept(self.scheduler, inputs.step, last, self.config.backends.chunk)
            record = self._record(step, inputs, None, self.scheduler.outputs, view)
            self.scheduler.chunk_steps += 1
            self.scheduler.chunks += j == 0
            yield record

    def predict(self, k: int, step: Step) -> StepInputs:
        """The first half of `step`: the step's inputs, checked (`inputs`), with FB1 run on them."""
        inputs = self.inputs(k, step)
        self.scheduler.predict(inputs)
        return inputs

    def update(self, step: Step, inputs: StepInputs, seen: Observations | None = None) -> StepRecord:
        """The second half of `step`: the sensor observes the step's raw data on the best particle's prediction
        (unless `seen`, a sensor's output, is given: a lockstep run of two sessions on one source observes once),
        association and FB2-FB5 run on those observations, the estimate is taken (and followed, under
        filter.estimate_follow: the record's `pose_raw` and `events`) and the health checked."""
        if seen is None:
            seen = self.observe(step, lambda: best_particle_prediction(self.scheduler))
        inputs = observed(inputs, seen)
        return self._record(step, inputs, seen, self.scheduler.update(inputs))

    def _record(self, step: Step, inputs: StepInputs, seen: Observations | None, outputs,
                particles: ParticleView | None = None) -> StepRecord:
        """A step's end once its blocks ran: the estimate (followed, under filter.estimate_follow), the health
        check and the record (whose particle set is `particles`, the session's own view unless given: a step
        inside a chunk keeps none, and its health check reads none)."""
        particles = self.particles if particles is None else particles
        answer, moved = self.estimate(), self.config.motion.displacement(inputs.controls)
        raw, events = None, ()
        if self.follow is not None:
            raw = answer.pose
            pose, jump = self.follow.follow(raw, *moved)
            answer = replace(answer, pose=pose)
            if jump is not None:
                events = ({"step": inputs.step, "t": inputs.t, "kind": "hypothesis_change", **jump},)
        self.health.check(inputs.step, inputs, answer, particles=particles is self.particles, ds=moved[0])
        self.dead_reckoning = integrate(self.dead_reckoning, *moved)
        return StepRecord(step, inputs, seen, outputs, answer.pose, step_timing(self.scheduler), particles,
                          answer.cov, self.dead_reckoning.copy(), raw, events)

    def estimate(self) -> PoseEstimate:
        """The step's estimate as `filter.estimate` says: `cluster` (the dominant cluster: from the particle summary
        where a device backend reduces one and it shows a single cluster, else from one readback of pose and
        log_weight) or `mean` (the weighted mean of all particles, reduced on the device where the backend can)."""
        cfg = self.config.filter
        if cfg.estimate == "mean":
            return PoseEstimate(self.scheduler.mean_pose(), None, 1.0)
        summary = self.scheduler.summary()  # the particles' moments where they are (a device backend's)
        answer = summary.estimate(cfg.estimate_link_m) if summary is not None else None
        if answer is not None:
            return answer
        f = self.scheduler.fetch("pose", "log_weight")
        return dominant_cluster(f["pose"], f["log_weight"], cfg.estimate_link_m)

    def observe(self, step: Step, predicted) -> Observations | None:
        """The sensor's observations of the step's raw data (None without a sensor). A source whose first
        `QUIET_STEPS` steps carry none of the data the sensor reads is said once, on stderr: the run would observe
        nothing."""
        if self.sensor is None:
            return None
        modality = type(self.sensor).modality
        if step.raw.get(modality) is None:
            self._without_data += 1
            if self._without_data == QUIET_STEPS and not self._with_data:
                warn_once(f"sensor.kind: {self.config.sensor.kind} reads {modality} data, and the first "
                          f"{QUIET_STEPS} steps of source.kind: {self.config.source.kind} carry none, so the filter "
                          "observes nothing; choose a source that records it, or sensor.kind: none")
        else:
            self._with_data += 1
        who = describe(self.sensor, "sensor")
        with contained(who, "observe"):
            seen = self.sensor.observe(step, predicted)
        k = getattr(self, "_k", 0)
        z, ids, desc = sensor_arrays(who, k, float(step.t), seen, self.spec.measurement.obs_dim)
        annotations = getattr(seen, "annotations", None)
        return Observations(z, ids, annotations if isinstance(annotations, dict) else {}, desc)

    def sinks(self, out: str | Path | None, progress: bool | None = None, owned: bool = False) -> list[Sink]:
        """The sinks this run wants: every registered sink class whose `wants(cfg, out)` holds. They write into
        the output folder's `.partial` twin, which `close` renames to `out` (`slamcore.outdir`); `owned` as there.
        An output folder is never silently empty: with `out` and no wanted sink that writes files
        (`Sink.writes_files`), the run is refused (exit 2) before the folder is made (`check_sinks_write`).

        Every sink's options (`output.sinks.NAME`, `Sink.options_in`) are checked first, and a name no sink holds is
        refused (exit 2) unless the section only leaves it out (`false`). Each sink's `wants(cfg, out)` is asked
        once (`out` the folder as given, None without one), and a sink whose `wants` or constructor fails is left
        out as a sink that failed: the others are made, the run stops before its first step (`run_session` raises
        the first such failure) and they finish, so summary.json holds the error and run.mcap is whole."""
        cfg = self.config
        if progress is not None and "progress" in self.registry.sinks:  # --progress / --no-progress
            sinks = {**cfg.output.sinks, "progress": {"enabled": progress}}
            cfg = cfg.model_copy(update={"output": cfg.output.model_copy(update={"sinks": sinks})})

        def failed(exc: RunError) -> None:
            self.sink_failure = getattr(self, "sink_failure", None) or exc

        def wants(cls: type[Sink]) -> bool:
            try:
                with contained(describe(cls, "sink"), "wants"):
                    return bool(cls.wants(cfg, None if out is None else Path(out)))
            except RunError as exc:
                failed(exc)
                return False

        check_sink_options(cfg, self.registry)
        wanted = [cls for cls in self.registry.sinks.values() if wants(cls)]
        out_dir = None
        if out is not None:
            check_sinks_write(out, wanted)
            self.output = OutputFolder(out, owned, inputs=[getattr(self.config.source, "path", None)])
            out_dir = self.output.path
        made = []
        for cls in wanted:  # one that cannot be made leaves the others (run_session says so)
            try:
                with contained(describe(cls, "sink"), "__init__"):
                    made.append(cls(cfg, out_dir))
            except RunError as exc:
                failed(exc)
        return made

    def close(self) -> None:
        """Release the backends (their fields stay readable on the host) and put the output folder in place."""
        self.scheduler.close()
        if self.output is not None:
            self.output.commit()


def step_timing(scheduler: Scheduler) -> StepTiming:
    """The last step's per-block figures (`Scheduler.ONE_CALL` for blocks that went in one call)."""
    stats = {b: scheduler.stats[b] for b in scheduler.timed}
    return StepTiming({b: s.compute_s[-1] for b, s in stats.items()},
                      {b: s.transfer_s[-1] for b, s in stats.items()},
                      {b: s.transfer_bytes[-1] for b, s in stats.items()})


def check_sink_options(cfg: RunConfig, registry: Registry) -> None:
    """Every registered sink's `output.sinks.NAME` section validated by its `Options`, and every name there one
    that a sink holds, unless its section only leaves the sink out (`false`): a config may turn off an optional
    sink that is not installed. A bad one is one line (ConfigError, exit 2); `slamcore run` and every job of
    `slamcore sweep` check it before anything runs."""
    def off(section: Any) -> bool:
        return section is False or (isinstance(section, dict) and section.get("enabled") is False)

    unknown = [name for name, section in cfg.output.sinks.items() if name not in registry.sinks and not off(section)]
    if unknown:
        raise ConfigError(f"output.sinks: {registry.unknown('sink', unknown[0], registry.sinks)}")
    for cls in registry.sinks.values():
        with contained(describe(cls, "sink"), "Options"):
            cls.options_in(cfg)


def observed(inputs: StepInputs, seen: Observations | None) -> StepInputs:
    """The step's inputs with a sensor's observations (the source's own without a sensor)."""
    if seen is None:
        return inputs
    return replace(inputs, z=seen.z, ids=seen.ids, desc=seen.descriptors)


__all__ = ["Session", "available_memory", "build_backends", "build_spec", "check_association", "check_memory",
           "check_sink_options", "check_sinks_write",
           "check_step", "memory_limit", "observed",
           "open_sensor", "open_source", "step_timing"]
