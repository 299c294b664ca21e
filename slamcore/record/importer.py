"""`slamcore import`: a dataset folder, read by its source plugin, written as a slamcore MCAP of inputs."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from slamcore.blocks import StepInputs
from slamcore.boundary import contained, describe, source_call, step_arrays
from slamcore.config import RunConfig, dump_config
from slamcore.outdir import MCAP, check_output_file, output_file
from slamcore.record.writer import RunRecorder
from slamcore.session import check_step, open_source
from slamcore.sinks.mcap import McapSink
from slamcore.version import __version__


def import_source(cfg: RunConfig, output: str | Path) -> int:
    """Write every step of the configured source (its first `steps`, where the config sets it) into `output`;
    returns the number of steps. The steps are checked as a run checks them (time order, finite values); the file
    appears only once it is whole, and only where `slamcore.outdir.write_output`'s rule allows (never over the
    dataset or a file slamcore did not write)."""
    out = Path(output)
    # The dataset is the import's input, whatever the source: its `source.path` (a file or a folder, links resolved;
    # the one given and the one the source resolves to) is never written over or into (`check_not_input`).
    given = getattr(cfg.source, "path", None)
    check_output_file(out, MCAP, [given])  # before reading: a refused -o costs nothing
    source = open_source(cfg)
    who = describe(source, "source")  # the source is a plugin here too: each call contained, each step checked
    cfg = source_call(source, "resolve_config", cfg)  # contained, its return checked (slamcore.boundary)
    meta = source.metadata()
    with output_file(out, MCAP, [given, getattr(cfg.source, "path", None)]) as partial:
        rec = RunRecorder(partial, dump_config(cfg), McapSink.options_in(cfg), meta, __version__,
                          measurement=cfg.measurement)
        n, last_t = 0, -np.inf
        try:
            with contained(who, "steps"):
                steps = iter(source.steps())
            end = object()  # a None the source yields is refused by step_arrays, not taken for the end
            for k in itertools.count():
                if cfg.steps is not None and k == cfg.steps:  # `steps` as a run takes it: none read beyond
                    break
                with contained(who, f"steps (reading step {k})"):
                    step = next(steps, end)
                if step is end:
                    break
                inp = StepInputs(k, *step_arrays(who, k, step, cfg.measurement.obs_dim))  # nothing reshaped
                check_step(k, inp.t, last_t, inp.controls, inp.z, inp.ids)
                last_t = inp.t
                rec.inputs(inp, step.truth, step.raw)
                n += 1
        finally:
            rec.finish()
    return n
