"""The `opencl` backend: every block as an OpenCL C kernel (kernels/*.cl), the particle state resident on the device.

One program is built per run with the run's constants (particles, map slots, models) as macros. Fields are
float32 / int32 / int64 device buffers laid out particle-fastest (see kernels/common.cl); the scheduler moves a
field only when a block on another backend needs it. Per step the host sends the step's inputs (the control
readings' noise-free terms, the observations, their ids) and reads back a few counters (landmarks removed, map
drops) and FB5's N_eff.

Options (`backends.options.opencl`): see `OpenCLOptions`.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import Field
from slamcore_opencl import device as cldevice

from slamcore import (
    BLOCK_NAMES,
    FIELDS,
    ID_STRIDE,
    KEPT_ROWS,
    PERSISTENT,
    SCHEMA,
    Availability,
    BackendOptions,
    ConfigError,
    FilterSpec,
    KeptStep,
    ParticleSet,
    ParticleSummary,
    StepInputs,
    hookimpl,
)
from slamcore.device import (
    COUNTERS_RESET,
    DEVICE_MEAN_POSE,
    SCHEMES,
    SUMMARY_OUT,
    DeviceBackend,
    from_particle_fastest,
    literals,
    mean_pose_of_sums,
    model_constants,
    observation_arrays,
    reading_terms,
    sources_of_plugins,
    splice,
    summary_of_partials,
    to_particle_fastest,
    uniform_runs,
)
from slamcore.rng import seed_key

KERNELS = Path(__file__).with_name("kernels")
SOURCES = ("common.cl", "predict.cl", "associate.cl", "proposal.cl", "estimate.cl", "initialize.cl",
           "resample.cl", "rows.cl")
DEVICE_DTYPE = {"f": np.float32, "i32": np.int32, "i64": np.int64}
REDUCE_WG = 256  # WG of resample.cl
#: the most particles a pipelined FB5 can run as one work-group's launch (resample_one_group: ONE_GROUP_GROUPS x WG)
FB5_ONE_GROUP = 64 * REDUCE_WG
#: FB5's gather_all shares each particle's rows among up to GATHER_ROWS_ITEMS work-items, so that a launch has
#: about GATHER_ITEMS of them (fewer particles, more work-items each; from 2^17 particles one each)
GATHER_ROWS_ITEMS, GATHER_ITEMS = 32, 1 << 17
ROWS_AHEAD = 8  # the most fields of the best particle read ahead with a step's end (two launches of rows.cl)
FUSED = BLOCK_NAMES[:-1]  # what fused_step runs (kernels/step.cl): each block touches its own particle only
#: (device, build options, the models' device sources) -> (context, queue, program): one build each per process
_PROGRAMS: dict[tuple, Any] = {}


def build_options(spec: FilterSpec) -> list[str]:
    """The -D macros of a run: slamcore's model constants."""
    return [f"-D{k}={v}" for k, v in literals(model_constants(spec)).items()]


def program_source(files: tuple[str, ...], spec: FilterSpec) -> str:
    """One program's source: the kernel files in order, their includes spliced with the run's models' branches
    (slamcore.device.splice)."""
    return splice("\n".join(f'#include "{f}"' for f in files), KERNELS, spec=spec)


class OpenCLOptions(BackendOptions):
    platform: str = Field("", description="a substring of the platform's name as `slamcore plugins` prints it "
                          "(default: any)")
    device: str = Field("", description="a substring of the device's name (default: the first GPU, else the first "
                        "device)")
    work_group: int = Field(64, ge=1, strict=True, description="work-items a group for the per-particle kernels")
    fuse: bool = Field(True, description="under `backends.sync: step`, launch FB1-FB4 as one fused kernel "
                       "(kernels/step.cl)")
    fb5_one_group: int = Field(FB5_ONE_GROUP, ge=0, le=FB5_ONE_GROUP, strict=True,
                               description="under `backends.sync: step`, run FB5 as one work-group's launch up to "
                               "this many particles (not residual resampling; 0: never), instead of its ten "
                               "launches over the whole device")
    gather_rows: int = Field(0, ge=0, le=GATHER_ROWS_ITEMS, strict=True,
                             description="work-items a particle in FB5's gather (gather_all), each copying every "
                             f"so-many-th row of its maps; 0: enough for about {GATHER_ITEMS} work-items in all (up "
                             f"to {GATHER_ROWS_ITEMS} a particle)")


class ChunkSlots:
    """A chunk of n steps' own results on the device (`OpenCLBackend.compute_steps`), each step's at the device's
    base-address alignment: first every step's small ones (stats, counters, the summary's partials, the best
    particle's KEPT_ROWS, read with the chunk's wait), then every step's pose and log_weight (read with it
    below DEVICE_MEAN_POSE particles, else a step's when first asked for); `host` the views of each step's into
    `raw`, the host copy; `init` what starts the small ones (COUNTERS_RESET in each step's counters)."""

    def __init__(self, ctx, n: int, M: int, partial_words: int, align: int, row_parts: tuple[list[tuple], int]):
        import pyopencl as cl

        def up(b: int) -> int:
            return -(-b // align) * align

        self.row_parts = row_parts  # the best particle's rows kept a step (`_row_parts`: parts, words)
        small = [up(4 * 8), up(4 * 4), up(4 * partial_words), up(4 * max(row_parts[1], 1))]
        big = [up(4 * 3 * M), up(4 * M)]
        per_small, per_big = sum(small), sum(big)
        self.n, self.small_words = n, n * per_small // 4
        self.whole = cl.Buffer(ctx, cl.mem_flags.READ_WRITE, n * (per_small + per_big))
        self.raw = np.zeros(n * (per_small + per_big) // 4, np.float32)
        self.init = np.zeros(self.small_words, np.float32)
        # the kernels' and copies' sub-buffers; reads and the reset go through `whole` at offsets
        self.subs, self.host, self.particles_words, self.rows_sub = [], [], [], []
        for j in range(n):
            at = [j * per_small + sum(small[:i]) for i in range(3)]
            at += [n * per_small + j * per_big + sum(big[:i]) for i in range(2)]
            self.subs.append([self.whole.get_sub_region(o, c) for o, c in zip(at, small[:3] + big, strict=True)])
            rows_at = j * per_small + sum(small[:3])
            self.rows_sub.append(self.whole.get_sub_region(rows_at, small[3]))
            self.particles_words.append((at[3] // 4, (at[3] + per_big) // 4))
            w = [o // 4 for o in at]
            r = self.raw
            self.host.append({"stats": r[w[0]:w[0] + 8], "counters": r[w[1]:w[1] + 4].view(np.int32),
                              "summary_partial": r[w[2]:w[2] + partial_words],
                              "pose": r[w[3]:w[3] + 3 * M].reshape(3, M).T, "log_weight": r[w[4]:w[4] + M],
                              "rows": r[rows_at // 4:rows_at // 4 + row_parts[1]].view(np.uint32)})
            self.init[w[1]:w[1] + 4] = COUNTERS_RESET.view(np.float32)
        self.particles_read = [False] * n


class OpenCLBackend(DeviceBackend):
    """FB1-FB5 and association as OpenCL kernels (float32), for every motion and measurement model."""

    name = "opencl"
    blocks = frozenset(BLOCK_NAMES)
    description = "OpenCL C kernels through pyopencl, float32, state resident on the device"
    Options = OpenCLOptions

    @classmethod
    def availability(cls) -> Availability:
        return cldevice.availability()

    def _build(self, ctx: Any, source: str, options: tuple[str, ...]) -> Any:
        """The program built for this run's constants; a runtime that cannot build it is one line (exit 2) with
        the build log's cause, not pyopencl's page of options."""
        import pyopencl as cl

        try:
            with warnings.catch_warnings():  # a runtime's remarks (Intel's: "Kernel was 16-way vectorized")
                warnings.simplefilter("ignore", cl.CompilerWarning)
                return cl.Program(ctx, source).build(options=list(options))
        except cl.Error as exc:
            spec = getattr(self, "spec", None)
            plugins = sources_of_plugins(spec) if spec is not None else ""
            raise ConfigError(f"backend opencl: the kernels do not build on '{self.device_name}': "
                              f"{cldevice.build_failure(str(exc))}{plugins}; "
                              f"{'or ' if plugins else ''}choose another device with "
                              "backends.options.opencl.platform/device (slamcore plugins lists them)") from exc

    def bind(self, spec: FilterSpec, state: ParticleSet) -> None:
        import pyopencl as cl

        super().bind(spec, state)
        platform, dev = cldevice.choose(self.options.platform, self.options.device)
        self.device_name = f"{platform.name.strip()}: {dev.name.strip()}"
        # the models' device sources are part of the program: two plugin models of equal constants differ
        models = (spec.motion.device_source(), spec.measurement.device_source())
        key = (self.device_name, tuple(build_options(spec)), models)
        if key not in _PROGRAMS:
            ctx = cl.Context([dev])
            source = program_source(SOURCES, spec)
            queue = cl.CommandQueue(ctx, properties=cl.command_queue_properties.PROFILING_ENABLE)
            _PROGRAMS[key] = (ctx, queue, self._build(ctx, source, key[1]))
        self.ctx, self.queue, self.prg = _PROGRAMS[key]
        self.read_queue = None  # a held chunk's kept particles (`_kept_particles`) come through it
        self.fused = None
        if self.pipelined and self.options.fuse:
            fkey = (*key, "fused")
            if fkey not in _PROGRAMS:
                source = program_source((*SOURCES, "step.cl"), spec)
                _PROGRAMS[fkey] = cl.Kernel(self._build(self.ctx, source, key[1]), "fused_step")
            self.fused = _PROGRAMS[fkey]
        self.k = {kn.function_name: kn for kn in self.prg.all_kernels()}
        self.typed: set[str] = set()  # the kernels whose scalar arguments' types pyopencl has (`_enqueue`)
        self.M = spec.particles
        self.wg = self.options.work_group
        self.global_m = -(-self.M // self.wg) * self.wg
        self.key = seed_key(spec.seed)
        self.dims = dict(state.dims)
        self.buf: dict[str, Any] = {}
        for f in SCHEMA:
            if f.lifetime == "persistent" or f.name == "ancestor":
                self.buf[f.name] = self._alloc(f.name, self.dims)
        self.k_cap = -1
        self._ensure_assoc(0)
        groups = min(-(-self.M // REDUCE_WG), 1024)
        self.groups = groups
        mf = cl.mem_flags
        self.partials = cl.Buffer(self.ctx, mf.READ_WRITE, 4 * max(5 * groups, SUMMARY_OUT * groups + 3))
        self.stats = cl.Buffer(self.ctx, mf.READ_WRITE, 4 * 8)
        self.counters = cl.Buffer(self.ctx, mf.READ_WRITE, 4 * 4)
        scan_groups = -(-self.M // REDUCE_WG)
        self.scan_groups = scan_groups
        self.q = cl.Buffer(self.ctx, mf.READ_WRITE, 8 * self.M)
        self.q2 = cl.Buffer(self.ctx, mf.READ_WRITE, 8 * self.M)
        self.q3 = cl.Buffer(self.ctx, mf.READ_WRITE, 8 * self.M)
        self.tot = cl.Buffer(self.ctx, mf.READ_WRITE, 8 * scan_groups)
        self.scratch: dict[str, Any] = {}
        self.row_buf: Any = None  # particle_row's staging buffer (`download_particle_fields`), grown when too small
        self.sent: int | None = None  # the step whose observations are on the device
        self.inputs: dict[str, Any] = {}  # the step inputs' buffers, kept and grown, written without waiting
        self.in_flight: list[np.ndarray] = []  # host arrays of copies not yet known to be done
        self.events: list[tuple[str, Any]] = []  # (block, kernel event), for take_device_seconds
        self.block = ""
        self.pending: list[tuple[str, str, tuple]] = []  # pipelined: (block, kernel, args) held for fusing
        self.read_cache: dict[str, np.ndarray] = {}  # counters, stats, partials read back since the last launch
        self.resampled_here = False  # this step's FB5 ran here: the step's end reads its summary ahead (`finish`)
        self.top_current = False  # stats[0] is the max of the log weights on the device (resample_one_group's)
        self.best_here = False  # stats[5] is the best particle of this step's weights (resample_one_group's)
        self.rows_ahead: tuple[str, ...] = ()  # the best particle's fields asked for: read ahead (`_read_ahead`)
        self.rows_unserved: list[tuple] = []  # the rows read ahead this step that no one has asked for (their bytes)
        self._write_back: ChunkSlots | None = None  # a chunk's slots to read with its wait (`compute_steps`)
        self.chunk_read: ChunkSlots | None = None  # the last chunk's slots, read back (`kept_steps`)
        self.slot_turn = 0  # which of the two ChunkSlots of a size the next chunk uses (`_slots`)

    # --- fields -------------------------------------------------------------------------------------------
    def _shape(self, name: str, dims: dict[str, int]) -> tuple[int, ...]:
        return FIELDS[name].resolve(dims)

    def _alloc(self, name: str, dims: dict[str, int]):
        import pyopencl as cl

        dtype = np.dtype(DEVICE_DTYPE[FIELDS[name].dtype])
        n = math.prod(self._shape(name, dims))
        return cl.Buffer(self.ctx, cl.mem_flags.READ_WRITE, max(n, 1) * dtype.itemsize)

    def _ensure_assoc(self, K: int) -> None:
        if self.k_cap < K:
            self.k_cap = max(K, 2 * self.k_cap, 8)
            self.buf["assoc"] = self._alloc("assoc", {**self.dims, "K": self.k_cap})
        self.dims["K"] = K

    def begin_step(self, inputs: StepInputs) -> None:
        self._flush()
        self._ensure_assoc(inputs.K)
        self.sent = None
        self.resampled_here = self.best_here = False
        self.io_bytes += sum(4 * p[5] for p in self.rows_unserved)  # read ahead last step, asked for by no one
        self.rows_unserved = []
        # FB3 counts freed slots in counters[0], FB4 new landmarks past the free slots in [1] and the first
        # particle with one in [2]; read back when their outputs are
        self._write(self.counters, COUNTERS_RESET.copy())

    def _observations(self, inp: StepInputs) -> None:
        """Send the step's observations once, when the first block that needs them runs."""
        if self.sent != inp.step:
            self._send_inputs(inp)
            self.sent = inp.step

    def device_nbytes(self, name: str, state: ParticleSet) -> int:
        return math.prod(self._shape(name, state.dims)) * np.dtype(DEVICE_DTYPE[FIELDS[name].dtype]).itemsize

    def upload(self, name: str, array: np.ndarray) -> None:
        import pyopencl as cl

        self._flush()
        self.read_cache, self.top_current = {}, False
        if np.size(array):
            cl.enqueue_copy(self.queue, self.buf[name], to_particle_fastest(array, DEVICE_DTYPE[FIELDS[name].dtype]))

    def upload_uniform(self, name: str, array: np.ndarray) -> int | None:
        """One particle's value, repeated on the device by a fill per run of equal elements (`uniform_runs`)."""
        import pyopencl as cl

        dtype = np.dtype(DEVICE_DTYPE[FIELDS[name].dtype])
        runs = uniform_runs(array[0], dtype) if len(array) else None
        if runs is None:
            self.upload(name, array)
            return None
        self._flush()
        self.read_cache, self.top_current = {}, False
        step = self.M * dtype.itemsize  # bytes of one element of every particle (particle-fastest)
        for first, stop, value in runs:
            cl.enqueue_fill_buffer(self.queue, self.buf[name], value, first * step, (stop - first) * step)
        return len(runs) * dtype.itemsize

    def download(self, name: str) -> np.ndarray:
        import pyopencl as cl

        f = FIELDS[name]
        shape = self._shape(name, self.dims)
        host = np.dtype(f.numpy_dtype())
        if math.prod(shape) == 0:
            return np.zeros(shape, host)
        self._flush()
        dev = self.read_cache.get(f"field {name}")  # read ahead with the step's end (`_read_ahead`)
        if dev is None:
            dev = np.empty(shape[1:] + shape[:1], DEVICE_DTYPE[f.dtype])
            cl.enqueue_copy(self.queue, dev, self.buf[name])
        return from_particle_fastest(dev.reshape(shape[1:] + shape[:1]), shape, host)

    def download_particle(self, name: str, m: int) -> np.ndarray:
        return self._particle_rows(m, (name,))[name]

    def download_particle_fields(self, m: int, names: tuple[str, ...]) -> dict[str, np.ndarray]:
        return self._particle_rows(m, names)

    def _particle_rows(self, m: int, names: tuple[str, ...]) -> dict[str, np.ndarray]:
        """One particle's entries of each field, gathered on the device into one staging buffer (rows.cl, a launch
        for four fields) and read back in one copy; the best particle's, when read ahead with the step's end
        (`_read_ahead`), from what came back then."""

        self._flush()
        best = self._device_best()
        if best is not None and m == best:
            parts, rows = self.read_cache.get("best rows", ([], None))
            if set(names) <= {p[0] for p in parts}:
                self.rows_unserved = [p for p in self.rows_unserved if p[0] not in names]  # the scheduler counts these
                return self._rows_of([p for p in parts if p[0] in names], rows)
            self.rows_ahead = tuple(dict.fromkeys((*self.rows_ahead, *names)))[:ROWS_AHEAD]
        return self._rows_of(*self._gather_rows(m, names, blocking=True))

    def _device_best(self) -> int | None:
        """The particle of the highest final weight as this step's FB5 left it on the device (stats[5], read with
        the step's end), or None where FB5 did not run in one work-group this step or that read is not back."""
        stats = self.read_cache.get("stats") if self.best_here else None
        if stats is None:
            return None
        m = int(stats[5:6].view(np.int32)[0])
        return m if 0 <= m < self.M else None

    def _row_parts(self, names: tuple[str, ...]) -> tuple[list[tuple], int]:
        """Where each field's row lies in the staging buffer: (name, shape, device dtype, host dtype, first word,
        words) each, and the words of them all."""
        parts, first = [], 0
        for name in names:
            f = FIELDS[name]
            shape, dtype = self._shape(name, self.dims)[1:], np.dtype(DEVICE_DTYPE[f.dtype])
            words = math.prod(shape) * dtype.itemsize // 4
            parts.append((name, shape, dtype, f.numpy_dtype(), first, words))
            first += words
        return parts, first

    def _gather_rows(self, m: int, names: tuple[str, ...], blocking: bool) -> tuple[list[tuple], np.ndarray]:
        """Particle m's rows of `names` (m < 0: stats[5]'s particle) gathered into `row_buf` by rows.cl and copied
        into a host array (waiting, or with the queue's next wait): their parts (`_row_parts`) and that array."""
        import pyopencl as cl

        parts, words = self._row_parts(names)
        if words and (self.row_buf is None or self.row_buf.size < 4 * words):
            self.row_buf = cl.Buffer(self.ctx, cl.mem_flags.READ_WRITE, 4 * max(words, 1024))
        self._launch_rows(m, parts, self.row_buf)
        host = np.empty(words, np.uint32)
        if words:
            cl.enqueue_copy(self.queue, host, self.row_buf, is_blocking=blocking)
        return parts, host

    def _launch_rows(self, m: int, parts: list[tuple], out) -> None:
        """rows.cl's launches (four fields each) gathering particle m's rows `parts` (`_row_parts`) into `out`
        (m < 0: stats[5]'s particle)."""
        import pyopencl as cl

        for i in range(0, len(parts), 4):
            four = [p for p in parts[i:i + 4] if p[5]]
            if not four:
                continue
            four += [four[0][:4] + (0, 0)] * (4 - len(four))  # unused slots read nothing
            per = [p[2].itemsize // 4 for p in four]
            vec = [np.array(v, np.int32).view(cl.cltypes.int4)[0]
                   for v in ([p[5] // w for p, w in zip(four, per, strict=True)], [p[4] for p in four], per)]
            size = max(p[5] for p in four)
            self._enqueue("particle_rows", self.k["particle_rows"], (-(-size // self.wg) * self.wg,), (self.wg,),
                          (*(self.buf[p[0]] for p in four), *vec, np.int32(m), self.stats, out))
            self.launches += 1

    @staticmethod
    def _rows_of(parts: list[tuple], host: np.ndarray) -> dict[str, np.ndarray]:
        """The rows `parts` (`_row_parts`) of a staging buffer's words read back, as host arrays."""
        return {name: host[start:start + words].view(dtype).reshape(shape).astype(numpy_dtype)
                for name, shape, dtype, numpy_dtype, start, words in parts}

    # --- inputs ---------------------------------------------------------------------------------------------
    def _inputs(self, group: str, arrays: list[np.ndarray]) -> list:
        """A group of step inputs (FB1's readings; the observations) in one device buffer kept between steps,
        written in one copy without waiting; returns a sub-buffer for each array. Regions start at the device's
        base-address alignment and grow (the buffer is made again) when an array outgrows its region."""
        import pyopencl as cl

        arrays = [np.ascontiguousarray(a) for a in arrays]
        self.io_bytes += sum(a.nbytes for a in arrays)
        have = self.inputs.get(group)
        if have is None or any(a.nbytes > cap for a, cap in zip(arrays, have[0], strict=True)):
            align = max(self.ctx.devices[0].mem_base_addr_align // 8, 64)
            caps = [-(-max(a.nbytes, 2 * (have[0][i] if have else 0), 64) // align) * align
                    for i, a in enumerate(arrays)]
            buf = cl.Buffer(self.ctx, cl.mem_flags.READ_ONLY, sum(caps))
            offsets = np.cumsum([0, *caps[:-1]]).tolist()
            subs = [buf.get_sub_region(o, cap) for o, cap in zip(offsets, caps, strict=True)]
            have = self.inputs[group] = (caps, offsets, buf, subs)
        caps, offsets, buf, subs = have
        host = np.zeros(offsets[-1] + max(a.nbytes for a in arrays[-1:]) if arrays else 0, np.uint8)
        for a, o in zip(arrays, offsets, strict=True):
            host[o: o + a.nbytes] = a.view(np.uint8).ravel()
        if host.size:
            self._write(buf, host)
        return subs

    def _write(self, buf, a: np.ndarray) -> None:
        """Host to device without waiting (the host array is kept until the queue next finishes)."""
        import pyopencl as cl

        cl.enqueue_copy(self.queue, buf, a, is_blocking=False)
        self.in_flight.append(a)

    def _send_inputs(self, inp: StepInputs) -> None:
        z, ids, desc = observation_arrays(self.spec, inp)
        self.z, self.ids, self.desc = self._inputs("observations", [z, ids, desc])

    # --- blocks ---------------------------------------------------------------------------------------------
    def _launch(self, kernel: str, *args, rows: int = 1) -> None:
        """A per-particle launch (work-groups of `work_group` particles); `rows` work-items a particle where the
        kernel shares a particle's rows among them (gather_all)."""
        k = self.fused if kernel == "fused_step" else self.k[kernel]
        size, local = ((self.global_m, rows), (self.wg, 1)) if rows > 1 else ((self.global_m,), (self.wg,))
        self.events.append((self.block, self._enqueue(kernel, k, size, local, args)))
        self.launches += 1
        self.read_cache = {}

    def _enqueue(self, name: str, k, size: tuple[int], local: tuple[int], args: tuple):
        """`k` enqueued on `args`; its scalar arguments' types are given to pyopencl at its first launch (from the
        numpy scalars passed; each kernel is always passed the same types), so later launches pack them directly:
        an untyped scalar argument costs about 10 us of host time a launch, a typed one well under 1."""
        if name not in self.typed:
            k.set_scalar_arg_dtypes([a.dtype if isinstance(a, np.generic) else None for a in args])
            self.typed.add(name)
        return k(self.queue, size, local, *args)

    def _queue(self, kernel: str, *args) -> None:
        """A per-particle block's launch: now, or (pipelined, fused_step built) held until something needs its
        results, so that FB1-FB4 can go in one launch."""
        if self.fused is None:
            self._launch(kernel, *args)
        else:
            self.pending.append((self.block, kernel, args))

    def _flush(self) -> None:
        """Launch the held blocks: in one fused_step when they are FB1, association, FB2, FB3, FB4 (or FB1 and FB3
        of a step without observations), else one by one."""
        if not self.pending:
            return
        held, self.pending = self.pending, []
        blocks = [b for b, _, _ in held]
        K = self.dims["K"]
        if blocks == list(FUSED) or (blocks == ["FB1", "FB3"] and K == 0):
            self._launch_fused(held[0][2], K, held[-1][2][13] if blocks[-1] == "FB4" else np.int64(0))
            return
        for block, kernel, args in held:
            self.block = block
            self._launch(kernel, *args)

    def _launch_fused(self, fb1_args: tuple, K: int, id_base: np.int64) -> None:
        """FB1-FB4 as one fused_step launch: FB1's arguments (`_fb1_args`), then the map, the step's observations
        and FB4's first landmark id."""
        b = self.buf
        self.block = "FB1-FB4"
        self._launch("fused_step", *fb1_args, b["lm_mean"], b["lm_cov"], b["lm_anchor"], b["lm_id"], b["lm_desc"],
                     b["lm_exist"], b["lm_count"], b["assoc"], b["log_weight"], self.z, self.ids, self.desc,
                     np.int32(K), id_base, self.counters)

    def _read(self, name: str, buf, n: int, dtype) -> np.ndarray:
        """A few numbers read back (counters, stats, partials), once until the next launch."""
        import pyopencl as cl

        self._flush()
        if name not in self.read_cache:
            out = np.empty(n, dtype)
            cl.enqueue_copy(self.queue, out, buf)
            self.io_bytes += out.nbytes
            self.read_cache[name] = out
        return self.read_cache[name]

    def _read_ahead(self) -> dict[str, np.ndarray]:
        """Pipelined, at the step's end: what the step's outputs and its estimate will read (the counters, the
        stats with N_eff, and the estimate's input from what this step's FB5 left: the particle summary from
        DEVICE_MEAN_POSE particles, pose and log_weight below), enqueued without waiting, so that the step's one
        wait (`finish`) brings them all; they are `read_cache`'s once it has."""
        import pyopencl as cl

        wanted = [("counters", self.counters, 4, np.int32), ("stats", self.stats, 8, np.float32)]
        if self.resampled_here and self.M >= DEVICE_MEAN_POSE:
            self._reduce_poses("summary", "summary_partial")
            wanted.append(("summary_partial", self.partials, SUMMARY_OUT * self.groups + 3, np.float32))
        elif self.resampled_here:
            wanted += [(f"field {n}", self.buf[n], math.prod(self._shape(n, self.dims)), np.float32)
                       for n in ("pose", "log_weight")]
        ahead = {}
        if self.best_here and self.rows_ahead:  # the best particle's rows the last steps asked for, stats[5]'s
            parts, rows = self._gather_rows(-1, self.rows_ahead, blocking=False)
            ahead["best rows"] = (parts, rows)
            self.rows_unserved = parts
        for name, buf, n, dtype in wanted:
            if name not in self.read_cache:
                ahead[name] = np.empty(n, dtype)
                cl.enqueue_copy(self.queue, ahead[name], buf, is_blocking=False)
                if not name.startswith("field "):  # a field's download is counted by the scheduler
                    self.io_bytes += ahead[name].nbytes
        return ahead

    def _launch_groups(self, kernel: str, groups: int, *args) -> None:
        """A launch of `groups` work-groups of REDUCE_WG (the reductions and scans)."""
        self.events.append((self.block, self._enqueue(kernel, self.k[kernel], (groups * REDUCE_WG,), (REDUCE_WG,),
                                                      args)))
        self.launches += 1

    def take_device_seconds(self) -> dict[str, float]:
        """Each block's kernel time since the last call, from the queue's profiling events."""
        import pyopencl as cl

        out: dict[str, float] = {}
        start, end = cl.profiling_info.START, cl.profiling_info.END  # get_profiling_info: a third of .profile's cost
        for block, ev in self.events:
            out[block] = out.get(block, 0.0) + 1e-9 * (ev.get_profiling_info(end) - ev.get_profiling_info(start))
        self.events = []
        return out

    def compute(self, block: str, inputs: StepInputs) -> dict[str, Any]:
        if block not in FUSED:
            self._flush()
        self.block = block
        self.top_current = False
        return super().compute(block, inputs)

    def _fast_step(self) -> bool:
        """Whether a step goes straight through (`compute_step`, `compute_steps`): fused FB1-FB4, FB5 in one
        work-group, nothing held."""
        return not (self.fused is None or self.spec.resampling == "residual" or self.options.fb5_one_group < self.M
                    or self.pending)

    def compute_steps(self, steps: list[StepInputs]) -> list[dict[str, dict]] | None:
        """Several steps in one call (`Backend.compute_steps`, `backends.chunk`) where a step goes straight through
        (`_fast_step`): every step's inputs in one copy, then each step's launches as `compute_step` makes them,
        its particle summary's reduction, and copies of its pose, log_weight and best particle's KEPT_ROWS, each
        step's in a slot of its own (`_slots`); the slots come back with the chunk's wait (`finish`)."""
        import pyopencl as cl

        if not self._fast_step():
            return None
        n = len(steps)
        self._ensure_assoc(max(inp.K for inp in steps))
        arrays, terms_n = [], []
        for inp in steps:
            terms = reading_terms(self.spec.motion, inp.controls)
            terms_n.append((len(terms), len(terms[0])))
            arrays += [*terms, *observation_arrays(self.spec, inp)]
        subs = self._inputs(f"chunk {n}", arrays)
        slots = self._slots(n)
        host = slots.host
        self._write(slots.whole, slots.init)  # every slot's counters reset, in one copy (the small ones lead)
        outs, first = [], 0
        for j, inp in enumerate(steps):
            (T, readings_n), K, step = terms_n[j], inp.K, inp.step
            *readings, self.z, self.ids, self.desc = subs[first:first + T + 3]
            first += T + 3
            # the step's kernels write its own slot; after the chunk these stay the last step's, as its end reads them
            self.stats, self.counters, self.partials = slots.subs[j][:3]
            self.dims["K"], self.sent = K, step
            self._launch_fused(self._fb1_args(readings, readings_n, step), K, np.int64(step * ID_STRIDE if K else 0))
            self.block = "FB5"
            self.top_current = False

            def counters(j=j):
                return host[j]["counters"]

            fb5 = self._resample(inp, lambda j=j: host[j]["stats"][4])
            if self.M >= DEVICE_MEAN_POSE:  # the summary where a step's own end would reduce one
                self._reduce_poses("summary", "summary_partial")
            for i, name in ((3, "pose"), (4, "log_weight")):
                cl.enqueue_copy(self.queue, slots.subs[j][i], self.buf[name])
            self._launch_rows(-1, slots.row_parts[0], slots.rows_sub[j])  # the best particle's KEPT_ROWS
            outs.append({"FB1": {}, "association": {}, "FB2": {}, "FB3": self.removed_output(counters),
                         "FB4": self.drops_output(step, counters) if K else {"map_drops": 0}, "FB5": fb5})
        self._write_back = slots
        return outs

    def _slots(self, n: int) -> ChunkSlots:
        """A chunk of n steps' slots on the device and their host copies (`ChunkSlots`), made once for each n, two
        of them used in turn: a chunk's records may be made (and its steps' particles read from its slots) after
        the next chunk was issued."""
        self.slot_turn ^= 1
        key = f"slots {n} {self.slot_turn}"
        if key not in self.inputs:
            align = max(self.ctx.devices[0].mem_base_addr_align // 8, 64)
            self.inputs[key] = ChunkSlots(self.ctx, n, self.M, SUMMARY_OUT * self.groups + 3, align,
                                          self._row_parts(KEPT_ROWS))
        return self.inputs[key]

    def kept_steps(self) -> list[KeptStep] | None:
        """After `finish` of `compute_steps`: each step's particle summary (from DEVICE_MEAN_POSE particles, as a
        step's own end), and its pose and log_weight from its slot (read with the chunk below DEVICE_MEAN_POSE
        particles, where there is no summary; else when first asked for)."""
        slots = self.chunk_read
        if slots is None:
            return None
        device = self.M >= DEVICE_MEAN_POSE
        out = []
        for j, h in enumerate(slots.host):
            best = int(h["stats"][5:6].view(np.int32)[0])
            out.append(KeptStep(summary_of_partials(h["summary_partial"]) if device else None,
                                lambda j=j: self._kept_particles(slots, j), best,
                                self._rows_of(slots.row_parts[0], h["rows"])))
        return out

    def _kept_particles(self, slots: ChunkSlots, j: int) -> dict[str, np.ndarray]:
        """Step j's pose and log_weight from its slot (`KeptStep.particles`), read once, through a queue of their
        own: the chunk's slots were finished (`finish`), and on the step queue the read would wait for the chunk
        issued after it (a chunk ahead), so that the device's next chunk and the host's records of this one no
        longer overlap."""
        import pyopencl as cl

        if not slots.particles_read[j]:
            if self.chunk_read is not slots:
                raise RuntimeError("a chunk's kept particles asked for after the backend's next chunk")
            if self.read_queue is None:
                self.read_queue = cl.CommandQueue(self.ctx)
            lo, hi = slots.particles_words[j]
            cl.enqueue_copy(self.read_queue, slots.raw[lo:hi], slots.whole, src_offset=4 * lo)
            self.io_bytes += 4 * (hi - lo)
            slots.particles_read[j] = True
        h = slots.host[j]
        return {"pose": h["pose"], "log_weight": h["log_weight"]}

    def compute_step(self, inputs: StepInputs) -> dict[str, dict] | None:
        """The whole step in one call (`Backend.compute_step`), pipelined, where it is the fused FB1-FB4 and FB5's
        one work-group: the step's inputs (the readings' terms and the observations) in one copy, then the three
        launches `compute` would make block by block (fused_step, resample_one_group, gather_all) with the same
        arguments, written out without the blocks' dispatch. Elsewhere (residual resampling, more particles than
        `fb5_one_group`, `fuse: false`) the blocks one after the other, as DeviceBackend issues them."""
        if not self._fast_step():
            return super().compute_step(inputs)
        K, step = inputs.K, inputs.step
        terms = reading_terms(self.spec.motion, inputs.controls)
        *readings, self.z, self.ids, self.desc = self._inputs("step", [*terms, *observation_arrays(self.spec, inputs)])
        self.sent = step
        self._launch_fused(self._fb1_args(readings, len(terms[0]), step), K, np.int64(step * ID_STRIDE if K else 0))
        self.block = "FB5"
        self.top_current = False
        fb5 = self._resample(inputs)
        return {"FB1": {}, "association": {}, "FB2": {}, "FB3": self.removed_output(self._counters),
                "FB4": self.drops_output(step, self._counters) if K else {"map_drops": 0}, "FB5": fb5}

    def _fb1_args(self, readings: list, n: int, step: int) -> tuple:
        """fb1_predict's arguments (fused_step's first ones): the poses, the readings' terms' device buffers, their
        count and the step's random-number words."""
        b = self.buf
        return (b["pose"], b["pose_pred"], b["pose_cov"], *readings, np.int32(n), np.uint32(step & 0xFFFFFFFF),
                np.uint32(self.key[0]), np.uint32(self.key[1]))

    def _predict(self, inp: StepInputs) -> dict:
        terms = reading_terms(self.spec.motion, inp.controls)
        self._queue("fb1_predict", *self._fb1_args(self._inputs("readings", list(terms)), len(terms[0]), inp.step))
        return {}

    def _associate(self, inp: StepInputs) -> dict:
        if inp.K == 0:
            return {}
        self._observations(inp)
        b = self.buf
        self._queue("associate", b["pose_pred"], b["pose_cov"], b["lm_mean"], b["lm_cov"], b["lm_anchor"],
                     b["lm_id"], b["lm_desc"], b["assoc"], self.z, self.ids, self.desc, np.int32(inp.K))
        return {}

    def _propose(self, inp: StepInputs) -> dict:
        if inp.K == 0:
            return {}
        self._observations(inp)
        b = self.buf
        self._queue("fb2_proposal", b["pose"], b["pose_pred"], b["pose_cov"], b["lm_mean"], b["lm_cov"],
                     b["lm_anchor"], b["assoc"], self.z, b["log_weight"], np.int32(inp.K),
                     np.uint32(inp.step & 0xFFFFFFFF),
                     np.uint32(self.key[0]), np.uint32(self.key[1]))
        return {}

    def _estimate(self, inp: StepInputs) -> dict:
        self._observations(inp)
        b = self.buf
        self._queue("fb3_estimate", b["pose"], b["pose_pred"], b["pose_cov"], b["lm_mean"], b["lm_cov"],
                    b["lm_anchor"], b["lm_id"], b["lm_exist"], b["lm_count"], b["assoc"], b["log_weight"], self.z,
                    np.int32(inp.K), self.counters)
        return self.removed_output(self._counters)

    def _initialize(self, inp: StepInputs) -> dict:
        if inp.K == 0:
            return {"map_drops": 0}
        self._observations(inp)
        b = self.buf
        self._queue("fb4_initialize", b["pose"], b["lm_mean"], b["lm_cov"], b["lm_anchor"], b["lm_id"],
                    b["lm_exist"], b["lm_count"], b["lm_desc"], b["assoc"], self.z, self.ids, self.desc,
                    np.int32(inp.K), np.int64(inp.step * ID_STRIDE), self.counters)
        return self.drops_output(inp.step, self._counters)

    def _counters(self) -> np.ndarray:
        return self._read("counters", self.counters, 4, np.int32)

    def _resample(self, inp: StepInputs, read_neff=None) -> dict:
        """N_eff and the normalised weights on the device, then the ancestors and gathers. Not pipelined, N_eff
        is read back and decides; pipelined, the kernels decide (N_eff >= threshold M keeps every particle: the
        gathers copy them in place), and neff / resampled are read back with the step's end. Pipelined up to
        `fb5_one_group` particles (not residual), the weights, the scan and the ancestors are one launch."""
        import pyopencl as cl

        M, b = self.M, self.buf
        g = self.groups
        self.resampled_here = True
        scheme = self.spec.resampling
        one = self.pipelined and scheme != "residual" and self.options.fb5_one_group >= M
        if not one:
            self._weights_max()
            self._launch_groups("lw_sums_partial", g, b["log_weight"], self.stats, self.partials, np.int32(M))
            self._launch_groups("lw_finish", 1, self.partials, self.stats, np.int32(g), np.int32(1))
            self._launch("lw_normalize", b["log_weight"], self.stats, self.q, b["ancestor"])
        out, bound = self.resample_decision(read_neff or (lambda: self._read("stats", self.stats, 8, np.float32)[4]))
        if bound is None:
            return out
        neff_min = np.float32(bound)
        step, k0, k1 = np.uint32(inp.step & 0xFFFFFFFF), np.uint32(self.key[0]), np.uint32(self.key[1])
        if one:
            self._launch_groups("resample_one_group", 1, b["log_weight"], self.stats, self.q, b["ancestor"], step,
                                k0, k1, np.int32(SCHEMES[scheme]), neff_min, np.float32(-np.log(M)))
        elif scheme == "residual":
            cl.enqueue_copy(self.queue, self.q2, self.q)
            self._scan(self.q2)  # the weights' total, T
            self._launch("residual_split", self.q, self.q2, self.q3, self.q)  # copies to q3, residuals in place
            self._scan(self.q3)
            self._scan(self.q)
            self._launch("residual_ancestors", self.q3, self.q, b["ancestor"], step, k0, k1, self.stats, neff_min)
        else:
            self._scan(self.q)
            self._launch("ancestors", self.q, b["ancestor"], step, k0, k1, np.int32(SCHEMES[scheme]), self.stats,
                         neff_min)
        gathered = [n for n in PERSISTENT if n != "log_weight"]  # the order of gather_all's arguments
        for name in gathered:
            if name not in self.scratch:
                self.scratch[name] = self._alloc(name, self.dims)
        self._launch("gather_all", b["ancestor"], *(x for n in gathered for x in (b[n], self.scratch[n])),
                     rows=self.options.gather_rows or max(1, min(GATHER_ROWS_ITEMS, GATHER_ITEMS // self.M)))
        for name in gathered:
            b[name], self.scratch[name] = self.scratch[name], b[name]
        if one:
            self.top_current = self.best_here = True  # the kernel left stats[0] the weights' max, stats[5] their argmax
        else:
            self._launch("fill_f", b["log_weight"], np.float32(-np.log(M)), self.stats, neff_min)
        return out

    def _weights_max(self) -> None:
        g = self.groups
        self._launch_groups("lw_max_partial", g, self.buf["log_weight"], self.partials, np.int32(self.M))
        self._launch_groups("lw_finish", 1, self.partials, self.stats, np.int32(g), np.int32(0))

    def _pose_reduction(self, block: str, kernel: str, n: int) -> np.ndarray | None:
        """`kernel`'s per-group partials over pose and log_weight (after the weights' max), `n` floats read back
        (or read ahead with the step's end, `_read_ahead`); None below DEVICE_MEAN_POSE particles, where
        downloading pose and log_weight (16 bytes a particle) costs less than the launches."""
        if self.M < DEVICE_MEAN_POSE:
            return None
        if kernel not in self.read_cache:
            self._flush()
            self._reduce_poses(block, kernel)
        return self._read(kernel, self.partials, n, np.float32)

    def _reduce_poses(self, block: str, kernel: str) -> None:
        """Launch `kernel` over pose and log_weight into `partials` (what any other reduction read of it is stale)."""
        self.block = block
        if not self.top_current:
            self._weights_max()
        self._launch_groups(kernel, self.groups, self.buf["pose"], self.buf["log_weight"], self.stats, self.partials)
        for other in ("estimate_partial", "summary_partial"):
            self.read_cache.pop(other, None)

    def mean_pose(self) -> np.ndarray | None:
        """The weighted mean pose, reduced on the device (20 bytes a work-group come back)."""
        part = self._pose_reduction("mean_pose", "estimate_partial", 5 * self.groups)
        return None if part is None else mean_pose_of_sums(part)

    def particle_summary(self) -> ParticleSummary | None:
        """The particle summary, reduced on the device (SUMMARY_OUT floats a work-group come back)."""
        part = self._pose_reduction("summary", "summary_partial", SUMMARY_OUT * self.groups + 3)
        return None if part is None else summary_of_partials(part)

    def _scan(self, a) -> None:
        M, g = self.M, self.scan_groups
        self._launch_groups("scan_groups", g, a, self.tot, np.int32(M))
        self._launch_groups("scan_totals", 1, self.tot, np.int32(g))
        self._launch_groups("scan_add", g, a, self.tot, np.int32(M))

    def finish(self) -> None:
        import pyopencl as cl

        self._flush()
        written, self._write_back, self.chunk_read = self._write_back, None, None
        if written is not None:  # a chunk's slots (`compute_steps`) in one copy: below DEVICE_MEAN_POSE all of them
            whole = self.M < DEVICE_MEAN_POSE
            raw = written.raw if whole else written.raw[:written.small_words]
            cl.enqueue_copy(self.queue, raw, written.whole, is_blocking=False)
            self.io_bytes += raw.nbytes
            written.particles_read = [whole] * written.n
            ahead = {k: written.host[-1][k] for k in ("stats", "counters", "summary_partial")}  # the last step's
        else:
            ahead = self._read_ahead() if self.pipelined else {}
        self.queue.finish()
        self.in_flight = []
        self.read_cache.update(ahead)
        if written is not None:
            self.chunk_read = written


@hookimpl
def register_backends(register):
    register(OpenCLBackend)
