"""`mode: compute` of the `opengl` backend: the blocks as GLSL 4.30 compute shaders (shaders/compute/*.glsl) on
storage buffers, the particle state resident in buffers between blocks and steps.

Fields are laid out as the OpenCL backend's (particle fastest), float32 and int32: landmark ids are int32 in GLSL (no
64-bit integers without an extension), so a run whose ids pass 2^31 (unknown association past step 32767) stops with
a clear error. FB5's cumulative weights are scanned exactly, quantised to 64-bit integers as uvec2 (GLSL has none
of its own), as the OpenCL backend's and the fragment mode's (slamcore/device/resample.h). Options: `work_group`
(invocations a group, default 64).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from slamcore import (
    FIELDS,
    ID_STRIDE,
    PERSISTENT,
    SCHEMA,
    FilterSpec,
    ParticleSet,
    ParticleSummary,
    RunError,
    StepInputs,
)
from slamcore.device import (
    COUNTERS_RESET,
    DEVICE_MEAN_POSE,
    SCHEMES,
    SUMMARY_OUT,
    from_particle_fastest,
    mean_pose_of_sums,
    observation_arrays,
    reading_terms,
    summary_of_partials,
    to_particle_fastest,
    uniform_runs,
)
from slamcore.rng import seed_key

from .base import OpenGLBase, check_int32
from .gl import (
    DEVICE_DTYPE,
    LOOP_BUDGET,
    LOOP_CAPPED,
    MAX_GROUPS,
    current,
    defines,
    source,
)

#: the storage buffer bound at each binding point of a GL context (`ComputeMode._bind`), by id(context)
_BOUND: dict[int, dict[int, object]] = {}
BLOCK_SHADERS = {"FB1": "predict.glsl", "association": "associate.glsl", "FB2": "proposal.glsl",
                 "FB3": "estimate.glsl", "FB4": "initialize.glsl"}  # in shaders/compute/
REDUCE_WG = 256  # invocations a group of FB5's reductions and scans
GATHER_FIELDS = 7  # fields a gather dispatch copies at most (15 storage buffers; GL guarantees 8 a compute shader)


class ComputeMode(OpenGLBase):
    """FB1-FB5 and association as OpenGL 4.3 compute shaders (float32), for every motion and measurement model."""

    def _build(self, spec: FilterSpec, state: ParticleSet) -> None:
        self.options.only_for("compute", ("work_group",))
        self.wg = self.options.work_group or 64
        self.M = spec.particles
        self.groups = -(-self.M // self.wg)
        if self.groups > MAX_GROUPS:
            raise RunError(f"opengl: {self.M} particles need {self.groups} work groups of {self.wg}, more than a "
                           f"dispatch allows ({MAX_GROUPS}); raise backends.options.opengl.work_group")

        def program(name: str, wg: int, extra: str = ""):
            head = "#version 430\n" + defines(spec, WG=wg) + extra + source("common.glsl", spec)
            head += source("compute/header.glsl", spec)
            return self.ctx.compute_shader(head + source("compute/" + name, spec))

        self.programs = {b: program(f, self.wg) for b, f in BLOCK_SHADERS.items()}
        # FB5: the reductions, scans and ancestors in work-groups of REDUCE_WG, one program a stage
        self.stages = [program("resample.glsl", REDUCE_WG, f"#define STAGE {k}\n") for k in range(13)]
        # FB5's gathers: as many fields a dispatch as storage-buffer bindings allow (a source and a destination
        # each, and the ancestors)
        self.nf = nf = max(1, min(GATHER_FIELDS, (int(self.ctx.info["GL_MAX_COMPUTE_SHADER_STORAGE_BLOCKS"]) - 1) // 2))
        self.gathers = {t: program("gather.glsl", self.wg, f"#define T {t}\n#define NF {nf}\n#define NF2 {2 * nf}\n")
                        for t in ("float", "int")}
        self.rows = {t: program("row.glsl", self.wg, f"#define T {t}\n") for t in ("float", "int")}
        self.row_buf = None
        self.rgroups = min(-(-self.M // REDUCE_WG), 1024)
        self.sgroups = -(-self.M // REDUCE_WG)
        self.partials = self.ctx.buffer(reserve=4 * max(5 * self.rgroups, SUMMARY_OUT * self.rgroups + 3))
        self.stats = self.ctx.buffer(reserve=4 * 8)
        self.q = self.ctx.buffer(reserve=8 * self.M)
        self.q2 = self.ctx.buffer(reserve=8 * self.M)
        self.tot = self.ctx.buffer(reserve=8 * (self.sgroups + 1))  # the groups' offsets and the total
        self.scratch: dict[str, Any] = {}
        self.inputs: dict[str, Any] = {}
        self.key = seed_key(spec.seed)
        self.dims = dict(state.dims)
        self.buf = {f.name: self._alloc(f.name, self.dims) for f in SCHEMA
                    if f.lifetime == "persistent" or f.name == "ancestor"}
        self.buf["assoc"] = self._alloc("assoc", {**self.dims, "K": 1})
        self.counters = self.ctx.buffer(reserve=16)
        renderer = self.ctx.info["GL_RENDERER"].lower()
        self.loop_budget = LOOP_BUDGET if any(r in renderer for r in LOOP_CAPPED) else None
        D, A = spec.dim, spec.anchor_dim
        self.slot_cost = 4 + 2 * D + 2 * D * D + max(A, 1)  # loop iterations of one slot's prediction, unrolled or not

    def _alloc(self, name: str, dims: dict[str, int]):
        n = int(np.prod(FIELDS[name].resolve(dims)))
        return self.ctx.buffer(reserve=max(n, 1) * 4)

    @current
    def begin_step(self, inputs: StepInputs) -> None:
        self.dims["K"] = inputs.K
        self.sent = None
        # FB3 counts freed slots in counters[0], FB4 new landmarks past the free slots in [1], the first particle
        # with one in [2]; read back when their outputs are
        self.counters.write(COUNTERS_RESET.tobytes())
        need = max(self.M * inputs.K, 1) * 4
        if self.buf["assoc"].size < need:
            self.buf["assoc"].orphan(need)
            self._unbind(self.buf["assoc"])  # a binding keeps the size it was made with: bind it again

    def _upload(self, name: str, a: np.ndarray) -> None:
        self.buf[name].write(to_particle_fastest(a, DEVICE_DTYPE[FIELDS[name].dtype]).tobytes())

    @current
    def upload_uniform(self, name: str, array: np.ndarray) -> int | None:
        """One particle's value, repeated on the GPU by a buffer clear per run of equal elements (`uniform_runs`)."""
        a = np.asarray(array)
        runs = uniform_runs(a[0], DEVICE_DTYPE[FIELDS[name].dtype]) if len(a) else None
        if runs is None:
            self._send(name, a)
            return None
        check_int32(name, a[:1])
        step = self.M * 4  # bytes of one element of every particle (particle-fastest, 4-byte elements)
        for first, stop, value in runs:
            self.buf[name].clear(size=(stop - first) * step, offset=first * step, chunk=value.tobytes())
        return len(runs) * 4

    @current
    def download(self, name: str) -> np.ndarray:
        f = FIELDS[name]
        shape = f.resolve(self.dims)
        host = np.dtype(f.numpy_dtype())
        if int(np.prod(shape)) == 0:
            return np.zeros(shape, host)
        n = int(np.prod(shape))
        return from_particle_fastest(np.frombuffer(self.buf[name].read(size=n * 4), DEVICE_DTYPE[f.dtype]), shape, host)

    @current
    def download_particle(self, name: str, m: int) -> np.ndarray:
        """One particle's entries, copied together on the GPU (row.glsl) and read back in one piece."""
        f = FIELDS[name]
        shape = f.resolve(self.dims)[1:]
        R = int(np.prod(shape))
        if R == 0:
            return np.zeros(shape, f.numpy_dtype())
        if self.row_buf is None or self.row_buf.size < 4 * R:
            self.row_buf = self.ctx.buffer(reserve=4 * R)
        prog = self.rows["float" if f.dtype == "f" else "int"]
        self._bind([self.buf[name], self.row_buf])
        prog["R"].value = R
        prog["particle"].value = m
        prog.run(-(-R // self.wg))
        self.ctx.memory_barrier()
        self.launches += 1
        row = np.frombuffer(self.row_buf.read(size=4 * R), DEVICE_DTYPE[f.dtype])
        return row.reshape(shape).astype(f.numpy_dtype())

    def _input(self, name: str, a: np.ndarray):
        """A step input in its own storage buffer, kept between steps and grown when too small."""
        a = np.ascontiguousarray(a)
        self.io_bytes += a.nbytes
        buf = self.inputs.get(name)
        if buf is None or buf.size < a.nbytes:
            buf = self.inputs[name] = self.ctx.buffer(reserve=max(a.nbytes, 64, 2 * (buf.size if buf else 0)))
        if a.size:
            buf.write(a.tobytes())
        return buf

    def _bind(self, bindings) -> None:
        """Storage buffers onto binding points 0, 1, ...: each one only where another is bound there now. The
        bindings are the context's (one a process, `gl.context`), so every binding of this backend goes through
        here, and the record of them is kept with the context."""
        bound = _BOUND.setdefault(id(self.ctx), {})
        for i, b in enumerate(bindings):
            if bound.get(i) is not b:
                b.bind_to_storage_buffer(i)
                bound[i] = b

    def _unbind(self, buffer) -> None:
        """Forget where `buffer` is bound (its storage was made again), so that `_bind` binds it anew."""
        bound = _BOUND.get(id(self.ctx), {})
        for i in [i for i, b in bound.items() if b is buffer]:
            del bound[i]

    def _dispatch(self, block: str, bindings: list, **uniforms) -> None:
        prog = self.programs[block]
        self._bind(bindings)
        for k, v in uniforms.items():
            if k in prog:
                prog[k].value = v
        prog.run(self.groups)
        self.ctx.memory_barrier()  # storage writes are incoherent: make them visible to the next dispatch
        self.launches += 1

    def _chunks(self, block: str, K: int, per_obs: int, fixed: int = 0) -> list[tuple[int, int]]:
        """The observation ranges [k_begin, k_end) of a block's dispatches: all K at once, unless the renderer caps
        a shader's loop iterations (LOOP_CAPPED), then as many a dispatch as fit in LOOP_BUDGET."""
        if self.loop_budget is None or K * per_obs + fixed <= self.loop_budget:
            return [(0, K)]
        n = (self.loop_budget - fixed) // per_obs
        if n < 1:
            raise RunError(f"opengl on {self.ctx.info['GL_RENDERER']}: {block} needs about {per_obs + fixed} loop "
                           f"iterations a particle for one observation, more than this renderer runs in a shader "
                           f"({self.loop_budget}); run {block} on another backend or lower filter.map_capacity")
        return [(k, min(k + n, K)) for k in range(0, K, n)]

    def _stage(self, k: int, dispatch: int, **uniforms) -> None:
        prog = self.stages[k]
        self._bind([self.buf["log_weight"], self.partials, self.stats, self.q, self.tot, self.buf["ancestor"], self.q2,
                    self.buf["pose"]])
        for name, v in uniforms.items():
            if name in prog:
                prog[name].value = v
        prog.run(dispatch)
        self.ctx.memory_barrier()
        self.launches += 1

    def _pose_reduction(self, stage: int, n: int) -> np.ndarray | None:
        """`stage`'s per-group partials over pose and log_weight (after the weights' max), `n` floats read back;
        None below DEVICE_MEAN_POSE particles, where downloading pose and log weight costs less than the dispatches."""
        if self.M < DEVICE_MEAN_POSE:
            return None
        rg = self.rgroups
        self._stage(0, rg, n=self.M)
        self._stage(2, 1, groups=rg, sums=0)
        self._stage(stage, rg)
        part = np.frombuffer(self.partials.read(size=4 * n), np.float32)
        self.io_bytes += part.size * 4
        return part

    @current
    def mean_pose(self) -> np.ndarray | None:
        """The weighted mean pose, reduced on the GPU (stage 11: 20 bytes a work-group come back)."""
        part = self._pose_reduction(11, 5 * self.rgroups)
        return None if part is None else mean_pose_of_sums(part)

    @current
    def particle_summary(self) -> ParticleSummary | None:
        """The particle summary, reduced on the GPU (stage 12: SUMMARY_OUT floats a work-group come back)."""
        part = self._pose_reduction(12, SUMMARY_OUT * self.rgroups + 3)
        return None if part is None else summary_of_partials(part)

    def _scan(self, second: int) -> None:
        """Inclusive scan of q (second=0) or q2 (second=1), 64-bit integers; the total to tot[sgroups]."""
        g = self.sgroups
        self._stage(4, g, n=self.M, sums=second)
        self._stage(5, 1, groups=g)
        self._stage(6, g, n=self.M, sums=second)

    def _resample(self, inp: StepInputs) -> dict:
        M, rg = self.M, self.rgroups
        self._stage(0, rg, n=M)
        self._stage(2, 1, groups=rg, sums=0)
        self._stage(1, rg, n=M)
        self._stage(2, 1, groups=rg, sums=1)
        self._stage(3, -(-M // REDUCE_WG))
        out, neff_min = self.resample_decision(lambda: self._stats()[4])
        if neff_min is None:
            return out
        rng_args = {"step": inp.step & 0xFFFFFFFF, "k0": self.key[0], "k1": self.key[1], "neff_min": neff_min}
        groups = -(-M // REDUCE_WG)
        if self.spec.resampling == "residual":
            self.ctx.copy_buffer(self.q2, self.q)
            self._scan(1)  # the weights' total, T
            self._stage(8, groups, groups=self.sgroups)  # copies to q2, residuals in place
            self._scan(1)
            self._scan(0)
            self._stage(9, groups, **rng_args)
        else:
            self._scan(0)
            self._stage(7, groups, scheme=SCHEMES[self.spec.resampling], **rng_args)
        self._gather()
        self._stage(10, groups, fill_value=float(-np.log(M)), neff_min=neff_min)
        return out

    def _gather(self) -> None:
        """Every persistent field (but log_weight) copied from its ancestors' rows into its scratch buffer, which
        then swaps with it: one dispatch a type for up to `self.nf` fields."""
        by_type: dict[str, list[tuple[str, int]]] = {"float": [], "int": []}
        for name in PERSISTENT:
            f = FIELDS[name]
            R = int(np.prod(f.resolve(self.dims)[1:]))
            if R == 0 or name == "log_weight":
                continue
            if name not in self.scratch:
                self.scratch[name] = self._alloc(name, self.dims)
            by_type["float" if f.dtype == "f" else "int"].append((name, R))
        nf = self.nf
        for t, fields in by_type.items():
            for i in range(0, len(fields), nf):
                chunk = fields[i:i + nf]
                names = [chunk[j][0] if j < len(chunk) else chunk[0][0] for j in range(nf)]  # unused: the first
                self._bind([*(self.buf[n] for n in names), *(self.scratch[n] for n in names), self.buf["ancestor"]])
                prog = self.gathers[t]
                prog["R"].value = [r for _, r in chunk] + [0] * (nf - len(chunk))
                prog.run(self.groups)
                self.ctx.memory_barrier()
                self.launches += 1
                for name, _ in chunk:
                    self.buf[name], self.scratch[name] = self.scratch[name], self.buf[name]

    def _stats(self) -> list[float]:
        self.io_bytes += 32
        return [float(v) for v in np.frombuffer(self.stats.read(), np.float32)]

    def _observations(self, inp: StepInputs) -> None:
        """Send the step's observations (and ids, descriptors) once, when the first block that needs them runs."""
        if getattr(self, "sent", None) == inp.step:
            return
        z, ids, desc = observation_arrays(self.spec, inp)
        self.z, self.ids, self.desc = (self._input("z", z), self._input("ids", ids.astype(np.int32)),
                                       self._input("desc", desc))
        self.sent = inp.step

    def _associate(self, inp: StepInputs) -> dict:
        if inp.K == 0:
            return {}
        self._observations(inp)
        b = self.buf
        L, K = self.spec.capacity, inp.K
        if self.spec.association == "ml":
            chunks = self._chunks("association", K, L * (self.slot_cost + 1), K + L // 32 + 1)
        else:
            chunks = self._chunks("association", K, L + self.slot_cost)
        for k0, k1 in chunks:
            self._dispatch("association", [b["pose_pred"], b["pose_cov"], b["lm_mean"], b["lm_cov"], b["lm_anchor"],
                                           b["lm_id"], b["lm_desc"], b["assoc"], self.z, self.ids, self.desc],
                           K=K, k_begin=k0, k_end=k1)
        return {}

    def _propose(self, inp: StepInputs) -> dict:
        if inp.K == 0:
            return {}
        self._observations(inp)
        b = self.buf
        self._chunks("FB2", 1, inp.K * (self.slot_cost + 12))  # one dispatch: the pose is conditioned in turn
        self._dispatch("FB2", [b["pose"], b["pose_pred"], b["pose_cov"], b["lm_mean"], b["lm_cov"], b["lm_anchor"],
                               b["assoc"], self.z, b["log_weight"]],
                       K=inp.K, step=inp.step & 0xFFFFFFFF, k0=self.key[0], k1=self.key[1])
        return {}

    def _estimate(self, inp: StepInputs) -> dict:
        self._observations(inp)
        b = self.buf
        D, L, K = self.spec.dim, self.spec.capacity, inp.K
        for k0, k1 in self._chunks("FB3", K, 2 * self.slot_cost + 4 * D**3 + 8, K + L * (self.slot_cost + 2)):
            self._dispatch("FB3", [b["pose"], b["pose_pred"], b["pose_cov"], b["lm_mean"], b["lm_cov"],
                                   b["lm_anchor"], b["lm_id"], b["lm_exist"], b["lm_count"], b["assoc"],
                                   b["log_weight"], self.z, self.counters], K=K, k_begin=k0, k_end=k1)
        return self.removed_output(self._counters)

    def _counters(self) -> np.ndarray:
        self.io_bytes += 16
        return np.frombuffer(self.counters.read(), np.int32)

    def _predict(self, inp: StepInputs) -> dict:
        terms = reading_terms(self.spec.motion, inp.controls)
        b = self.buf
        readings = [self._input(n, t) for n, t in zip(("u", "sd", "d0", "jac"), terms, strict=True)]
        self._dispatch("FB1", [b["pose"], b["pose_pred"], b["pose_cov"], *readings],
                       n=len(terms[0]), step=inp.step & 0xFFFFFFFF, k0=self.key[0], k1=self.key[1])
        return {}

    def _initialize(self, inp: StepInputs) -> dict:
        K = inp.K
        if K == 0:
            return {"map_drops": 0}
        self._check_new_ids(inp)
        self._observations(inp)
        if self.loop_budget is not None:  # the new landmarks a particle may place into a full map cost L each
            L, D, A = self.spec.capacity, self.spec.dim, self.spec.anchor_dim
            count = np.frombuffer(self.buf["lm_count"].read(size=4 * self.M), np.int32)
            full = max(0, K - (L - int(count.max())))
            self._chunks("FB4", 1, K * (D * D + A + 8) + 3 * L + full * L)
        b = self.buf
        self._dispatch("FB4", [b["pose"], b["lm_mean"], b["lm_cov"], b["lm_anchor"], b["lm_id"], b["lm_exist"],
                               b["lm_count"], b["lm_desc"], b["assoc"], self.z, self.ids, self.desc, self.counters],
                       K=K, id_base=int(inp.step * ID_STRIDE))
        return self.drops_output(inp.step, self._counters)


