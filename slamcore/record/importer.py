"""`slamcore import`: a dataset folder, read by its source plugin, written as a slamcore MCAP of inputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from slamcore import __version__
from slamcore.blocks import StepInputs
from slamcore.config import RunConfig, dump_config
from slamcore.outdir import MCAP, check_output_file, output_file
from slamcore.record.writer import RunRecorder, source_metadata
from slamcore.session import check_step, open_source
from slamcore.sources import CAMERA, LASER


def import_source(cfg: RunConfig, output: str | Path) -> int:
    """Write every step of the configured source into `output`; returns the number of steps. The steps are
    checked as a run checks them (time order, finite values); the file appears only once it is whole, and only
    where `slamcore.outdir.write_output`'s rule allows (never over the dataset or a file slamcore did not write)."""
    out = Path(output)
    check_output_file(out, MCAP, [cfg.source.path])  # before reading: a refused -o costs nothing
    source = open_source(cfg)
    cfg = source.resolve_config(cfg)
    meta = source_metadata(cfg, source)
    with output_file(out, MCAP, [cfg.source.path]) as partial:
        rec = RunRecorder(partial, dump_config(cfg), cfg.output, meta, __version__, measurement=cfg.measurement)
        n, last_t = 0, -np.inf
        try:
            for k, step in enumerate(source.steps()):
                inp = StepInputs(k, step.t, np.asarray(step.controls, float).reshape(-1, 3),
                                 np.asarray(step.z, float).reshape(-1, cfg.measurement.obs_dim), step.ids, step.desc)
                check_step(k, inp.t, last_t, inp.controls, inp.z, inp.ids)
                last_t = inp.t
                rec.inputs(inp, step.truth, step.raw.get(LASER), step.raw.get(CAMERA))
                n += 1
        finally:
            rec.finish()
    return n
