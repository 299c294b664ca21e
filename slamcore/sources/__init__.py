"""Data sources: anything that yields the time steps of a run.

A source is a plugin (hook `register_sources`); `source.kind` in the config picks it, and its `Options` model
validates the rest of the `source` section.
"""

from slamcore.sources.base import (
    CAMERA,
    LASER,
    POINTS,
    Scan,
    Source,
    SourceOptions,
    Step,
    check_start,
    piecewise_controls,
    raw,
    sensor_at_mount,
    step_times,
)

__all__ = ["CAMERA", "LASER", "POINTS", "Scan", "Source", "SourceOptions", "Step",
           "check_start", "piecewise_controls", "raw", "sensor_at_mount", "step_times"]
