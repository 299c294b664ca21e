"""`slamcore import`: a dataset folder, read by its source plugin, written as a slamcore MCAP of inputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from slamcore import __version__
from slamcore.blocks import StepInputs
from slamcore.config import RunConfig, dump_config
from slamcore.plugins import get_registry
from slamcore.record.writer import RunRecorder


def import_source(cfg: RunConfig, output: str | Path) -> int:
    """Write every step of the configured source into `output`; returns the number of steps."""
    from slamcore.run import open_source

    source = open_source(cfg, get_registry())
    landmarks = source.landmarks()
    meta = {"kind": cfg.source.kind, "initial_pose": np.asarray(source.initial_pose(), float).tolist(),
            "landmarks": None if landmarks is None else np.asarray(landmarks, float).tolist()}
    rec = RunRecorder(output, dump_config(cfg), cfg.output, meta, __version__)
    n = 0
    for k, step in enumerate(source.steps()):
        inp = StepInputs(k, step.t, np.asarray(step.controls, float).reshape(-1, 3),
                         np.asarray(step.z, float).reshape(-1, 2), step.ids)
        rec.inputs(inp, step.truth)
        n += 1
    rec.finish()
    return n
