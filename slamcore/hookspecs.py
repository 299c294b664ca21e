"""The plugin hooks of slamcore (pluggy project name "slamcore", entry-point group "slamcore").

A plugin is a module with functions decorated by `slamcore.hookimpl`, named after the specs below, listed under
`[project.entry-points.slamcore]` in its package's pyproject.toml. The built-in backends, sources and sensors are
plugins found the same way.
"""

from __future__ import annotations

from collections.abc import Callable

import pluggy

hookspec = pluggy.HookspecMarker("slamcore")
hookimpl = pluggy.HookimplMarker("slamcore")


@hookspec
def register_backends(register: Callable[[type], None]) -> None:
    """Register compute backends: call `register(cls)` with each `slamcore.Backend` subclass the plugin provides.

    The class is registered under `cls.name`; its `blocks` say which of FB1..FB5 and association it runs, and
    `cls.availability()` whether it can run on this machine, and `cls.Options` (a `slamcore.BackendOptions`
    subclass) which keys `backends.options.<name>` may hold. Two plugins registering one name is an error.
    """


@hookspec
def register_sources(register: Callable[[type], None]) -> None:
    """Register data sources: call `register(cls)` with each `slamcore.sources.Source` subclass.

    The class is registered under `cls.kind`, the value of `source.kind` in a run's config; its `Options`
    (a pydantic model) validates the rest of the `source` section.
    """


@hookspec
def register_sensors(register: Callable[[type], None]) -> None:
    """Register sensor adapters: call `register(cls)` with each `slamcore.sensor.Sensor` subclass.

    The class is registered under `cls.kind`, the value of `sensor.kind` in a run's config; its `Options`
    validates the rest of the `sensor` section. Each step the run gives it the step (with its image or scans)
    and the best particle's predictions, and takes back the observations (`slamcore.sensor.Observations`).
    """


@hookspec
def register_extractors(register: Callable[[type], None]) -> None:
    """Register feature extractors for sensor adapters: call `register(cls)` with each `slamcore.sensor.Extractor`
    subclass.

    The class is registered under (`cls.sensor`, `cls.kind`): the adapter it serves (`laser`) and the value of that
    adapter's `sensor.extractor.kind`; its `Options` validates the rest of `sensor.extractor`. An extractor turns
    one raw reading (a `slamcore.sources.Scan`) into features (range, bearing, descriptor).
    """


@hookspec
def register_sinks(register: Callable[[type], None]) -> None:
    """Register sinks: call `register(cls)` with each `slamcore.sinks.Sink` subclass.

    The class is registered under `cls.name`. Every run asks `cls.wants(config, out)` (out: the output folder or
    None) and builds those that want it with `cls(config, out)`; they then get `on_start(info)`, `on_step(record)`
    after every step and `on_finish(result)` (docs/architecture.md, "The flow of a step"). The built-in files,
    MCAP, plot and progress sinks are registered this way.
    """


@hookspec
def register_models(register: Callable[[type], None]) -> None:
    """Register motion and measurement models: call `register(cls)` with each `slamcore.models.Model` subclass.

    The class is registered under (`cls.role`, `cls.name`): `role` is "motion" or "measurement", `name` the value
    of `motion.model` / `measurement.model` in a run's config, whose section the class (a pydantic model) validates.
    One class (a `slamcore.models.MotionModel` or `MeasurementModel`) carries everything a model needs on every
    backend: its float64 math for the reference backend, its constants for the device backends
    (`device_constants()`), its branch of the device source (`device_source()`, spliced where
    `slamcore/device/motion.h` or `measure.h` says `#include "model:ROLE"`, for OpenCL and both GLSL modes) and its
    conformance cases (`conformance_cases()`, `slamcore.models.ConformanceCase`s). The built-in diff_drive,
    unicycle, ackermann, range_bearing and camera come this way (the built-in plugin `models`).
    """


@hookspec
def register_modalities(register: Callable[[type], None]) -> None:
    """Register kinds of raw sensor data: call `register(cls)` with each `slamcore.record.Modality` subclass.

    The class is registered under `cls.key`, the key of its data in `Step.raw` (the camera's `camera`, the laser's
    `laser`). It declares the log channels it writes (`channels`: topic -> schema name, a Foxglove message or one
    of its own JSON `schemas`) and the one its data is read back from (`topic`). The recorder builds one instance
    per log with the run's measurement model and calls `encode(log, t, data)` each step that has data of `key`,
    which writes it through the recorder's `LogChannels` (`log.put(topic, t, message)`); the reader rebuilds a
    step's data with `decode(message_bytes)` and `gather(items)` (or, for a modality of one message a step, its
    `step_field` of /observations). The recorder, importer and reader loop over the registered modalities, in
    registration order, and name none: the camera and laser plugins register theirs the same way.
    """


@hookspec
def register_commands(register: Callable[[type], None]) -> None:
    """Register subcommands of the `slamcore` command line: call `register(cls)` with each
    `slamcore.commands.Command` subclass.

    The class is registered under `cls.name` (`slamcore NAME ...`): `help` is its line in `slamcore --help`,
    `add_arguments(parser)` declares its arguments on an argparse parser, and `run(args) -> int` does the work and
    returns the exit code (docs/reliability.md's codes; a `slamcore.errors.SlamcoreError` it raises is one line
    with its code). The built-in run, replay, sweep, plugins and the others come this way (the plugin `commands`,
    listed first in `slamcore --help`). A third party's command is a contained plugin call with its stdout its
    own: anything else it raises, an exit, or a `run` that returns no exit code is one line naming the plugin and
    the command (exit 1).
    """
