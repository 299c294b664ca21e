"""The benchmark of the paper's Table 1: per-block times of `steps` steps, per backend and particle count.

Each (backend, particles) pair first runs a few steps untimed (kernel compilation and first-launch costs), then runs
the simulator `repeats` times; a block's figure is the median over repeats of its summed compute time over the steps
(ms for `steps` steps, as Table 1 reports 100 steps). CPP, the paper's
section 4 figure, is f * t / M with f the CPU clock, t the total time of one step and M the particle count.
"""

from __future__ import annotations

import copy
import json
import os
import platform
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from slamcore.blocks import BLOCK_NAMES, FB5
from slamcore.config import RunConfig, apply_override, parse_config
from slamcore.errors import ConfigError
from slamcore.plugins import Registry, get_registry
from slamcore.run import run_session
from slamcore.scheduler import ONE_CALL, READBACK
from slamcore.session import Session
from slamcore.state import PERSISTENT

#: The benchmark world: the simulator driven faster, so that 100 steps cover half the loop and the maps hold
#: about 50 landmarks, with about 10 observations a step.
BENCH_OVERRIDES = ("source.kind=sim", "source.dt=0.25", "source.speed=2.0", "source.readings_per_step=4",
                   "source.landmarks=80", "filter.map_capacity=64", "output.sinks.plot=false")
WARMUP_STEPS = 5
TIMED = (*BLOCK_NAMES, ONE_CALL)  # the stats rows of what a step ran


@dataclass
class BenchCell:
    backend: str
    particles: int
    steps: int
    block_ms: dict[str, float]  # block -> median ms over `steps` steps; "total" and "transfer" included
    transfer_bytes_per_step: float  # after the first step (which carries the initial state up)
    observations_per_step: float
    landmarks_best_map: float  # landmarks in the best particle's final map
    launches_per_step: float = 0.0
    wall_ms: float = 0.0  # median over repeats of the steps' summed wall time (step_wall_s) and the estimate's
    device_ms: float | None = None  # the same of the device backends' own kernel time, where they report it
    sync: str = "block"  # backends.sync of the runs
    resample_bytes: int = 0  # what FB5's gathers read and write a step when they copy every particle's state
    resample_device_ms: float | None = None  # FB5's own device time a step (median over steps), where reported
    chunk: int = 1  # backends.chunk of the runs (1 under backends.sync: block, where no chunk forms)
    chunks: int = 0  # the compute_steps calls a run made (its summary's chunks), the last repeat's

    @property
    def resample_gbps(self) -> float | None:
        """FB5's achieved bandwidth: its gathers' bytes over its device time (the scans' few bytes left out). Only
        pipelined (`sync: step`), where the gathers copy every particle each step; synchronised, FB5 gathers only
        in the steps that resample, so its median step's time holds no gather."""
        if not self.resample_device_ms or self.sync != "step":
            return None
        return self.resample_bytes / (self.resample_device_ms * 1e-3) / 1e9

    @property
    def time_ms(self) -> float:
        """The figure CPP and speedups use: the blocks' total when each was finished (block), else the wall."""
        return self.block_ms["total"] if self.sync == "block" else self.wall_ms


def cpu_clock_hz() -> tuple[float, str]:
    """The CPU clock, read from the machine: cpufreq's maximum, else /proc/cpuinfo's 'cpu MHz'."""
    p = Path("/sys/devices/system/cpu/cpu0/cpufreq/cpuinfo_max_freq")
    if p.exists():
        return float(p.read_text()) * 1e3, str(p)
    try:
        m = re.search(r"cpu MHz\s*:\s*([\d.]+)", Path("/proc/cpuinfo").read_text())
        if m:
            return float(m.group(1)) * 1e6, "/proc/cpuinfo"
    except OSError:
        pass
    return float("nan"), "unknown"


def print_table(lines: list[str], json_path: str | None = None, **records) -> None:
    """A benchmark's table, with the machine's line last, printed and (with `json_path`) saved beside its
    `records` as JSON ({**records, "table": lines})."""
    lines = [*lines, f"machine: {machine_description()}"]
    print("\n".join(lines))
    if json_path:
        Path(json_path).write_text(json.dumps({**records, "table": lines}, indent=1) + "\n")


def machine_description() -> str:
    model = platform.processor() or platform.machine()
    try:
        m = re.search(r"model name\s*:\s*(.+)", Path("/proc/cpuinfo").read_text())
        model = m.group(1).strip() if m else model
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}"


def variant(name: str, registry: Registry) -> tuple[str, str | None]:
    """A bench column's backend and mode: a registered name as it is, else `backend-mode` for a backend whose
    options have a `mode` (`opengl-compute`: backend `opengl` with `backends.options.opengl.mode: compute`)."""
    if name in registry.backends or "-" not in name:
        registry.backend(name)  # an unknown name stops here, with the names there are
        return name, None
    backend, mode = name.rsplit("-", 1)
    if "mode" not in registry.backend(backend).Options.model_fields:
        raise ConfigError(f"--backends {name}: backend '{backend}' has no modes (its options: "
                          f"{', '.join(registry.backend(backend).Options.model_fields) or 'none'})")
    return backend, mode


def default_baseline(names: list[str], registry: Registry | None = None) -> str:
    """The column speedups are quoted against: the first whose backend is a `speedup_baseline` (the paper's
    multi-core CPU), else the first."""
    registry = registry or get_registry()

    def is_baseline(name: str) -> bool:
        try:
            return registry.backend(variant(name, registry)[0]).speedup_baseline
        except ConfigError:  # saved records of a backend not installed here
            return False

    return next((n for n in names if is_baseline(n)), names[0])


def bench_config(base: dict, name: str, particles: int, steps: int, registry: Registry,
                 sync: str = "block") -> RunConfig:
    data = copy.deepcopy(base)
    # the default world unless the base config brings its own source (e.g. configs/sim_camera.yaml)
    for o in BENCH_OVERRIDES if "source" not in data else ("output.sinks.plot=false",):
        apply_override(data, o)
    apply_override(data, f"filter.particles={particles}")
    if "estimate" not in data.get("filter", {}):  # Table 1's answer a step: the weighted mean, on the device
        apply_override(data, "filter.estimate=mean")
    apply_override(data, f"steps={steps}")
    apply_override(data, f"source.steps={steps}")
    backend, mode = variant(name, registry)
    cls = registry.backend(backend)
    if mode is not None:
        apply_override(data, f"backends.options.{backend}.mode={mode}")
    apply_override(data, "backends.default=numpy")
    apply_override(data, f"backends.sync={sync}")
    for block in BLOCK_NAMES:
        if block in cls.blocks:
            apply_override(data, f"backends.{block}={backend}")
    return parse_config(data, "bench config")


def bench(backends: list[str], particles: list[int], steps: int = 100, repeats: int = 3, base: dict | None = None,
          registry: Registry | None = None, sync: str = "block") -> list[BenchCell]:
    """Table 1's cells. `sync` is `backends.sync`: `block` finishes every block (its time is its whole cost);
    `step` finishes once a step, and the cells also carry the device's own time where backends report it."""
    registry = registry or get_registry()
    cells = []
    for name in backends:
        variant(name, registry)  # an unknown name stops here, before any run
        for m in particles:
            cfg = bench_config(base or {}, name, m, steps, registry, sync)
            per_rep: dict[str, list[float]] = {b: [] for b in [*TIMED, "transfer", "total", "wall", "device"]}
            fb5_device: list[float] = []
            chunks = 0
            _measure(cfg.model_copy(update={"steps": WARMUP_STEPS}), registry)
            for _ in range(repeats):
                res, sched, landmarks = _measure(cfg, registry)
                stats = sched.stats
                total = 0.0
                for b in TIMED:
                    ms = 1e3 * float(np.sum(stats[b].compute_s))
                    per_rep[b].append(ms)
                    total += ms
                tr = 1e3 * sum(float(np.sum(stats[b].transfer_s)) for b in [*TIMED, READBACK])
                per_rep["transfer"].append(tr)
                per_rep["total"].append(total + tr)
                # the estimate follows each step (on the device, or from downloaded poses): part of a step's cost
                per_rep["wall"].append(1e3 * (float(np.sum(sched.step_wall_s))
                                              + float(np.sum(stats[READBACK].transfer_s))))
                dev = [s for st in stats.values() for s in st.device_s]  # fused launches included
                if dev:
                    per_rep["device"].append(1e3 * float(np.sum(dev)))
                fb5_device += stats[FB5.name].device_s
                chunks = res.summary.chunks
            n_steps = max(res.summary.steps, 1)
            launches = sum(b.launches for b in sched.instances)
            wall, device = per_rep.pop("wall"), per_rep.pop("device")
            cells.append(BenchCell(
                name, m, n_steps, {k: float(np.median(v)) for k, v in per_rep.items()},
                steady_bytes(sched, n_steps), res.summary.observations / n_steps,
                float(landmarks), launches / n_steps, float(np.median(wall)),
                float(np.median(device)) if device else None, sync, resample_bytes(sched),
                1e3 * float(np.median(fb5_device)) if fb5_device else None,
                cfg.backends.chunk if sync == "step" else 1, chunks,
            ))
    return cells


def _measure(cfg: RunConfig, registry: Registry):
    """One run without sinks: its result, its scheduler (for the timings) and the landmarks of the best
    particle's map (the run's end reads back that map alone, as a run with outputs does)."""
    session = Session(cfg, registry)
    try:
        result = run_session(session, [])
        if result.interrupted:  # Ctrl-C, SIGTERM or SIGHUP (slamcore.signals) end the benchmark, not only this
            raise KeyboardInterrupt  # run: the command says so in one line, exit 130, and prints no table
        return result, session.scheduler, len(result.particles.best_map()[2])
    finally:
        session.close()


def resample_bytes(sched) -> int:
    """The bytes FB5 moves a step when it copies every particle (as the pipelined mode's gathers always do):
    each persistent field but the weights, read once and written once, as the resampling backend stores it."""
    backend = sched.assignment[FB5.name]
    return 2 * sum(backend.device_nbytes(n, sched.state) for n in PERSISTENT if n != "log_weight")


def steady_bytes(sched, n_steps: int) -> float:
    """Bytes a step moves once running: the median over steps of the step's moves (`Scheduler.step_bytes`), plus
    the median fetch (the first step uploads the initial state to device backends, and the run's end fetches the
    maps)."""
    fetches = sched.stats[READBACK].transfer_bytes
    return float(np.median(sched.step_bytes[:n_steps])) + (float(np.median(fetches)) if fetches else 0.0)


def records(cells: list[BenchCell]) -> list[dict]:
    """The JSON records: {"backend", "particles", "steps", "block", "median_ms", "bytes_per_step",
    "launches_per_step", "clock_hz", "sync"} (blocks "total", "wall" and, where reported, "device" included;
    clock_hz is the CPU's, for CPP; sync is backends.sync; resample_bytes_per_step and, where reported,
    resample_device_ms_per_step give FB5's bandwidth; chunk is backends.chunk and chunks the compute_steps calls
    of a run)."""
    hz, _ = cpu_clock_hz()
    out = []
    for c in cells:
        ms = {**c.block_ms, "wall": c.wall_ms, **({"device": c.device_ms} if c.device_ms is not None else {})}
        for block, v in ms.items():
            out.append({"backend": c.backend, "particles": c.particles, "steps": c.steps, "block": block,
                        "median_ms": v, "bytes_per_step": c.transfer_bytes_per_step,
                        "launches_per_step": c.launches_per_step, "clock_hz": hz, "sync": c.sync,
                        "resample_bytes_per_step": c.resample_bytes,
                        "resample_device_ms_per_step": c.resample_device_ms, "chunk": c.chunk, "chunks": c.chunks})
    return out


def format_table(cells: list[BenchCell], repeats: int, baseline: str | None = None) -> str:
    """Table 1's layout: one row per block, one column per (backend, particles); with a baseline backend, a row
    of each column's speedup over it at the same particle count (the paper's Fig. 4 in numbers)."""
    if not cells:
        raise ConfigError("nothing to benchmark")
    hz, clock_src = cpu_clock_hz()
    cols = [f"{c.backend} {c.particles}" for c in cells]
    width = max(12, *(len(c) + 2 for c in cols))
    steps = cells[0].steps
    lines = [f"FastSLAM 2.0 block times (ms for {steps} steps, median of {repeats} runs)",
             "block".ljust(12) + "".join(c.rjust(width) for c in cols)]
    labels = {"association": "assoc", "transfer": "transfers", "total": "Total (ms)"}
    one_call = [ONE_CALL] if any(c.block_ms.get(ONE_CALL) for c in cells) else []
    for row in [*BLOCK_NAMES, *one_call, "transfer", "total"]:
        lines.append(labels.get(row, row).ljust(12) + "".join(f"{c.block_ms[row]:{width}.2f}" for c in cells))
    lines.append("wall (ms)".ljust(12) + "".join(f"{c.wall_ms:{width}.2f}" for c in cells))
    timed = any(c.device_ms is not None for c in cells)
    if timed:
        lines.append("device (ms)".ljust(12) + "".join(
            f"{c.device_ms:{width}.2f}" if c.device_ms is not None else " " * width for c in cells))
        lines.append("host/step us".ljust(12) + "".join(
            f"{1e3 * (c.wall_ms - c.device_ms) / c.steps:{width}.1f}" if c.device_ms is not None else " " * width
            for c in cells))
    if any(c.resample_gbps for c in cells):
        lines.append("FB5 dev ms".ljust(12) + "".join(
            f"{c.resample_device_ms:{width}.3f}" if c.resample_gbps else " " * width for c in cells))
        lines.append("FB5 GB/s".ljust(12) + "".join(
            f"{c.resample_gbps:{width}.1f}" if c.resample_gbps else " " * width for c in cells))
    lines.append("CPP".ljust(12) + "".join(
        f"{hz * c.time_ms * 1e-3 / c.steps / c.particles:{width}.0f}" for c in cells))
    base = {c.particles: c.time_ms for c in cells if c.backend == baseline}
    if base:
        lines.append(f"x {baseline}".ljust(12) + "".join(
            (f"{base[c.particles] / c.time_ms:{width}.2f}" if c.particles in base else " " * width)
            for c in cells))
    lines.append("bytes/step".ljust(12) + "".join(f"{c.transfer_bytes_per_step:{width}.0f}" for c in cells))
    lines.append("launch/step".ljust(12) + "".join(f"{c.launches_per_step:{width}.1f}" for c in cells))
    lines.append("obs/step".ljust(12) + "".join(f"{c.observations_per_step:{width}.1f}" for c in cells))
    lines.append("lm/best map".ljust(12) + "".join(f"{c.landmarks_best_map:{width}.1f}" for c in cells))
    chunked = any(c.chunk > 1 and c.sync == "step" for c in cells)
    if chunked:
        lines.append("chunks".ljust(12) + "".join(f"{c.chunks:{width}d}" for c in cells))
    lines += _notes(cells, bool(one_call), timed, chunked, baseline if base else None)
    lines.append(f"machine: {machine_description()}")
    return "\n".join(lines)


def _notes(cells: list[BenchCell], one_call: bool, timed: bool, chunked: bool, baseline: str | None) -> list[str]:
    """The table's footnotes for the rows it has."""
    hz, clock_src = cpu_clock_hz()
    lines = ["Total: the blocks' and transfers' times summed; wall: the steps' wall time (blocks, transfers, the "
             "scheduler's own work) and the estimate's"]
    if one_call:
        lines.append(f"{ONE_CALL}: the steps whose blocks went in one call (Backend.compute_step, or under "
                     "backends.chunk a chunk's Backend.compute_steps shared evenly among its steps; the blocks' rows "
                     "hold the steps they ran on their own: the first, which uploads the initial state)")
    if timed:
        lines.append("device: the kernels' own time (profiling events; blank for a backend that reports none, as "
                     "OpenGL); host/step: wall - device a step, the time the device waits on the host")
    if chunked:
        lines.append("chunks: a run's compute_steps calls (backends.chunk: "
                     f"{', '.join(sorted({str(c.chunk) for c in cells}))}; 0: its steps went a step at a time); a "
                     "chunk's bytes/step count each step's results read back with the chunk's one wait")
    if any(c.resample_gbps for c in cells):
        lines.append("FB5 dev ms: FB5's device time a step (median); FB5 GB/s: the bytes its gathers read and write "
                     "(every persistent field but the weights, twice) over that time (backends.sync: step only, where "
                     "the gathers run every step)")
    t = "Total" if all(c.sync == "block" for c in cells) else "wall (backends.sync: step)"
    lines.append(f"CPP = f * t_step / M (t: {t}), cycles per particle per step, f = {hz / 1e9:.2f} GHz "
                 f"({clock_src})")
    if baseline:
        lines.append(f"x {baseline}: speedup over {baseline} at the same particle count (> 1: faster)")
    return lines
