"""`mode: fragment` of the `opengl` backend: the paper's pipeline (section 3) on OpenGL 3.3 core, no compute shaders.

The particle state is in float and integer textures, one texel a particle (shaders/fragment/header.glsl gives the
layout: a W x H grid a tile, one tile a map slot, planes of four entries). A block is one or a few full-screen
passes (shaders/fragment/*.glsl); a pass writes up to GL_MAX_DRAW_BUFFERS textures through a framebuffer with
multiple render targets, and every field has two textures that swap after the pass that writes it (ping-pong).
FB5 reduces the weights with the 2 x 2 pyramid and scans them, quantised to 64-bit integers in RG32UI, exactly.
Fragments cannot scatter, so FB3 and FB4 write the map in (particle, slot) passes: each slot finds its own
observation. Options: `mode: fragment`, `max_texture_size` (a smaller cap than the renderer's
GL_MAX_TEXTURE_SIZE, which wraps the tiles and the step inputs over more rows: for testing layouts).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from slamcore import (
    FIELDS,
    ID_STRIDE,
    PERSISTENT,
    ConfigError,
    FilterSpec,
    ParticleSet,
    RunError,
    StepInputs,
)
from slamcore.device import DEVICE_MEAN_POSE, SCHEMES, mean_pose_of_sums, observation_arrays, reading_terms
from slamcore.rng import seed_key

from .base import OpenGLBase
from .gl import DEVICE_DTYPE, LOOP_BUDGET, LOOP_CAPPED, current, defines, source

TEX_DTYPE = {"f": "f4", "i32": "i4", "i64": "i4"}
PROGRAMS = {  # name: (shader, extra #defines)
    "FB1": ("predict.glsl", {}), "association": ("associate.glsl", {}), "FB2": ("proposal.glsl", {}),
    "weight": ("weight.glsl", {}), "update": ("update.glsl", {}), "initialize": ("initialize.glsl", {}),
    "count3": ("count.glsl", {"BLOCK": 3}), "count4": ("count.glsl", {"BLOCK": 4}),
    "max": ("reduce.glsl", {"OP": 0}), "sum": ("reduce.glsl", {"OP": 1}), "isum": ("reduce.glsl", {"OP": 2}),
    "sum4": ("reduce.glsl", {"OP": 3}), "mean": ("mean.glsl", {}),
    "exp": ("normalize.glsl", {"STAGE": 0}), "normalize": ("normalize.glsl", {"STAGE": 1}), "neff": ("neff.glsl", {}),
    "scan": ("scan.glsl", {}), "ancestors": ("ancestors.glsl", {"STAGE": 0}),
    "residual_split": ("ancestors.glsl", {"STAGE": 1}), "residual": ("ancestors.glsl", {"STAGE": 2}),
    "gather_f": ("gather.glsl", {"T": "vec4", "S": "sampler2D"}),
    "gather_i": ("gather.glsl", {"T": "ivec4", "S": "isampler2D"}), "fill": ("fill.glsl", {}),
    "pick_f": ("pick.glsl", {"T": "vec4", "S": "sampler2D"}),
    "pick_i": ("pick.glsl", {"T": "ivec4", "S": "isampler2D"}),
}


@dataclass
class Planes:
    """A field's textures: `tiles` tiles of the particle grid, `entries` entries a tile in planes of four, each
    plane a [front, back] pair (front is read, back written by the next pass that writes the field)."""

    tiles: int
    entries: int
    kind: str  # moderngl dtype
    pairs: list[list[Any]] = field(default_factory=list)

    def comps(self, p: int) -> int:
        return min(4, self.entries - 4 * p)


def to_texels(a: np.ndarray, W: int, H: int, cols: int, rows: int) -> np.ndarray:
    """(M, T, c) particle-order values as the (rows H, cols W, c) texels of a tiled texture."""
    M, T, c = a.shape
    full = np.zeros((W * H, rows * cols, c), a.dtype)
    full[:M, :T] = a
    return full.reshape(H, W, rows, cols, c).transpose(2, 0, 3, 1, 4).reshape(rows * H, cols * W, c)


def from_texels(img: np.ndarray, M: int, T: int, W: int, H: int, cols: int, rows: int) -> np.ndarray:
    """The inverse of to_texels: (M, T, c)."""
    c = img.shape[-1]
    return img.reshape(rows, H, cols, W, c).transpose(1, 3, 0, 2, 4).reshape(H * W, rows * cols, c)[:M, :T]


class FragmentMode(OpenGLBase):
    """FB1-FB5 and association as full-screen fragment passes over textures (OpenGL 3.3 core, float32)."""

    def _limit(self, name: str) -> int:
        return int(self.ctx.info[name])

    def _build(self, spec: FilterSpec, state: ParticleSet) -> None:
        import moderngl

        self.mgl = moderngl
        self.options.only_for("fragment", ("max_texture_size",))
        self.M = M = spec.particles
        S = self._limit("GL_MAX_TEXTURE_SIZE")
        cap = self.options.max_texture_size or S
        if cap > S:
            raise ConfigError(f"backends.options.opengl.max_texture_size: {cap!r} is not a texture size from 1 to "
                              f"this renderer's {S}")
        self.max_size = S = cap
        self.W = min(S, math.ceil(math.sqrt(M)))
        self.H = -(-M // self.W)
        self.TXG = S // self.W
        if self.H > S:
            raise RunError(f"opengl fragment: {M} particles need a {self.W} x {self.H} texture, more than this "
                           f"renderer's GL_MAX_TEXTURE_SIZE ({S})")
        self.data_w = S
        self.key = seed_key(spec.seed)
        self.dims = dict(state.dims)
        self.planes: dict[str, Planes] = {}
        self.fbos: dict[tuple, Any] = {}
        for name in [*PERSISTENT, "ancestor"]:
            shape = FIELDS[name].resolve(self.dims)
            tiles = shape[1] if FIELDS[name].shape[1:2] == ("L",) else 1
            self._alloc(name, tiles, int(np.prod(shape[1:], dtype=int)) // tiles, TEX_DTYPE[FIELDS[name].dtype])
        self._alloc("assoc", 1, 4, "i4")
        need = 3 + (3 if spec.dim == 3 else 1) + (1 if spec.anchor_dim else 0) + (1 if spec.desc_dim else 0)
        targets = min(self._limit("GL_MAX_DRAW_BUFFERS"), self._limit("GL_MAX_COLOR_ATTACHMENTS"))
        if need > targets:
            raise RunError(f"opengl fragment: FB4 writes {need} textures in one pass; this renderer draws to "
                           f"{targets} (GL_MAX_DRAW_BUFFERS)")
        head = "#version 330 core\n" + defines(spec, GRID_W=self.W, GRID_H=self.H, TILES_X=self.TXG, DATA_W=self.data_w)
        head += source("common.glsl", spec) + source("fragment/header.glsl", spec)
        vert = "#version 330 core\n" + source("fragment/quad.vert", spec)
        units = self._limit("GL_MAX_TEXTURE_IMAGE_UNITS")
        self.programs: dict[str, Any] = {}
        self.sources: dict[str, str] = {}  # each program's fragment shader as compiled
        for key, (name, extra) in PROGRAMS.items():
            text = head + "".join(f"#define {k} {v}\n" for k, v in extra.items()) + source("fragment/" + name, spec)
            self.sources[key] = text
            try:
                prog = self.ctx.program(vertex_shader=vert, fragment_shader=text)
            except moderngl.Error as exc:  # a driver that takes less than GLSL 3.30 says so here
                lines = [x for x in str(exc).splitlines() if "error" in x.lower()]
                raise RunError(f"opengl fragment: shaders/fragment/{name} does not compile on "
                               f"{self.ctx.info['GL_RENDERER']}: {lines[0] if lines else exc}") from None
            samplers = [u for u in prog if u.startswith("t_") and isinstance(prog[u], moderngl.Uniform)]
            if len(samplers) > units:
                raise RunError(f"opengl fragment: {name} reads {len(samplers)} textures; this renderer has "
                               f"{units} texture units (GL_MAX_TEXTURE_IMAGE_UNITS)")
            for unit, u in enumerate(samplers):
                prog[u].value = unit
            self.programs[key] = (prog, samplers, self.ctx.vertex_array(prog, []))
        self.data: dict[str, Any] = {}
        self.scratch: dict[str, Any] = {}
        self.chains: dict[str, list] = {}
        self.sent = None
        renderer = self.ctx.info["GL_RENDERER"].lower()
        self.loop_budget = LOOP_BUDGET if any(r in renderer for r in LOOP_CAPPED) else None
        D, A = spec.dim, spec.anchor_dim
        self.slot_cost = 4 + 2 * D + 2 * D * D + max(A, 1)

    # -- textures ------------------------------------------------------------------------------------------------

    def _texture(self, size: tuple[int, int], comps: int, dtype: str):
        t = self.ctx.texture(size, comps, dtype=dtype)
        t.filter = (self.mgl.NEAREST, self.mgl.NEAREST)
        return t

    def _grid(self, tiles: int) -> tuple[int, int]:
        """(cols, rows) of tiles of a texture with `tiles` tiles."""
        return min(tiles, self.TXG), -(-tiles // self.TXG)

    def _alloc(self, name: str, tiles: int, entries: int, kind: str) -> None:
        if name in self.planes:  # assoc, grown: its old textures go, and the framebuffers that draw to them
            old = {t.glo for pair in self.planes[name].pairs for t in pair}
            for key in [k for k in self.fbos if old & set(k)]:
                self.fbos.pop(key).release()
            for pair in self.planes[name].pairs:
                for t in pair:
                    t.release()
        cols, rows = self._grid(max(tiles, 1))
        if rows * self.H > self.max_size:
            raise RunError(f"opengl fragment: field {name} needs {tiles} tiles of {self.W} x {self.H}, more than a "
                           f"{self.max_size} x {self.max_size} texture holds; lower filter.particles or "
                           "filter.map_capacity")
        size = (cols * self.W, rows * self.H)
        p = Planes(tiles, entries, kind)
        p.pairs = [[self._texture(size, p.comps(i), kind) for _ in range(2)] for i in range(-(-entries // 4))]
        self.planes[name] = p

    def _sampler_texture(self, sampler: str):
        """The front texture a field sampler (t_pose, t_lm_cov1, ...) reads."""
        name = sampler[2:]
        if sampler in self.data:
            return self.data[sampler]
        if name in self.planes:
            return self.planes[name].pairs[0][0] if self.planes[name].pairs else None
        pairs = self.planes[name[:-1]].pairs  # a plane: lm_cov1 (the camera's only)
        return pairs[int(name[-1])][0] if int(name[-1]) < len(pairs) else None

    @current
    def begin_step(self, inputs: StepInputs) -> None:
        self.dims["K"] = inputs.K
        self.sent = None
        tiles = max(-(-inputs.K // 4), 1)
        if self.planes["assoc"].tiles < tiles:
            self._alloc("assoc", tiles, 4, "i4")

    def _host_view(self, name: str) -> tuple[Planes, tuple[int, ...], int]:
        p = self.planes[name]
        shape = FIELDS[name].resolve(self.dims)
        tiles = -(-shape[1] // 4) if name == "assoc" else p.tiles
        return p, shape, tiles

    def _upload(self, name: str, a: np.ndarray) -> None:
        p, shape, tiles = self._host_view(name)
        a = a.astype(DEVICE_DTYPE[FIELDS[name].dtype])
        if name == "assoc":
            v = np.full((self.M, 4 * tiles), -1, np.int32)
            v[:, : shape[1]] = a
            v = v.reshape(self.M, tiles, 4)
        else:
            v = a.reshape(self.M, p.tiles, p.entries)
        cols, rows = self._grid(max(p.tiles, 1))
        for i, pair in enumerate(p.pairs):
            c = p.comps(i)
            img = to_texels(np.ascontiguousarray(v[:, :, 4 * i: 4 * i + c]), self.W, self.H, cols, rows)
            pair[0].write(np.ascontiguousarray(img).tobytes())

    @current
    def download(self, name: str) -> np.ndarray:
        f = FIELDS[name]
        p, shape, tiles = self._host_view(name)
        host = np.dtype(f.numpy_dtype())
        if int(np.prod(shape)) == 0:
            return np.zeros(shape, host)
        cols, rows = self._grid(max(p.tiles, 1))
        parts = []
        for i, pair in enumerate(p.pairs):
            c = p.comps(i)
            img = np.frombuffer(pair[0].read(), DEVICE_DTYPE[f.dtype]).reshape(rows * self.H, cols * self.W, c)
            parts.append(from_texels(img, self.M, p.tiles, self.W, self.H, cols, rows))
        v = np.concatenate(parts, axis=2)
        if name == "assoc":
            return v[:, :tiles].reshape(self.M, 4 * tiles)[:, : shape[1]].astype(host)
        return v.reshape(shape).astype(host)

    def _data(self, name: str, a: np.ndarray, dtype: str) -> None:
        """A step input as a data texture (entry i at (i mod DATA_W, i div DATA_W))."""
        flat = np.ascontiguousarray(a, DEVICE_DTYPE["f" if dtype == "f4" else "i32"]).ravel()
        n = max(flat.size, 1)
        size = (min(n, self.data_w), -(-n // self.data_w))
        buf = np.zeros(size[0] * size[1], flat.dtype)
        buf[: flat.size] = flat
        t = self.data.get(name)
        if t is None or t.size != size:
            if t is not None:
                t.release()
            t = self.data[name] = self._texture(size, 1, dtype)
        t.write(buf.tobytes())
        self.io_bytes += flat.nbytes

    def _scratch(self, name: str, size: tuple[int, int], comps: int, dtype: str):
        t = self.scratch.get(name)
        if t is None:
            t = self.scratch[name] = self._texture(size, comps, dtype)
        return t

    # -- passes --------------------------------------------------------------------------------------------------

    def _draw(self, key: str, targets: list, tiles: int = 1, textures: dict[str, Any] | None = None,
              **uniforms) -> None:
        """One full-screen pass of program `key` into `targets`: (field, plane) pairs, whose textures swap after,
        or scratch textures. Samplers read the fields' front textures and the step inputs' data textures unless
        `textures` names another."""
        prog, samplers, vao = self.programs[key]
        out = [self.planes[t[0]].pairs[t[1]][1] if isinstance(t, tuple) else t for t in targets]
        ids = tuple(t.glo for t in out)
        fbo = self.fbos.get(ids)
        if fbo is None:
            fbo = self.fbos[ids] = self.ctx.framebuffer(color_attachments=out)
        textures = textures or {}
        for unit, s in enumerate(samplers):
            tex = textures[s] if s in textures else self._sampler_texture(s)
            if tex is not None:
                tex.use(location=unit)
        for k, v in {"tiles": tiles, **uniforms}.items():
            if k in prog:
                prog[k].value = v
        fbo.use()
        fbo.viewport = (0, 0, *out[0].size)
        vao.render(self.mgl.TRIANGLES, vertices=3)
        self.launches += 1
        for t in targets:
            if isinstance(t, tuple):
                pair = self.planes[t[0]].pairs[t[1]]
                pair.reverse()

    def _all(self, name: str) -> list[tuple[str, int]]:
        return [(name, i) for i in range(len(self.planes[name].pairs))]

    def _reduce(self, op: str, src, size: tuple[int, int], comps: int, dtype: str, chain_name: str = ""):
        """The 2 x 2 pyramid from `src` (the particle grid, `size`) to its 1 x 1 top; returns the top texture. Its
        levels are kept under `chain_name` (default: `op`) for the next reduction of that name."""
        chain = self.chains.setdefault(chain_name or op, [])
        level, w, h = 0, *size
        top = src
        while (w, h) != (1, 1):
            w, h = -(-w // 2), -(-h // 2)
            if len(chain) <= level:
                chain.append(self._texture((w, h), comps, dtype))
            in_size = top.size if level else size
            self._draw(op, [chain[level]], textures={"t_in": top}, in_size=in_size, level0=int(level == 0))
            top = chain[level]
            level += 1
        return top

    @current
    def mean_pose(self) -> np.ndarray | None:
        """The weighted mean pose from DEVICE_MEAN_POSE particles up: the max pyramid, a pass of weighted poses,
        and two sum pyramids (32 bytes come back); below that, downloading pose and log weight costs less."""
        if self.M < DEVICE_MEAN_POSE:
            return None
        grid = (self.W, self.H)
        lw = self.planes["log_weight"].pairs[0][0]
        top_max = self._reduce("max", lw, grid, 1, "f4", "mean_max")
        wpose, w = self._scratch("mean_pose", grid, 4, "f4"), self._scratch("mean_w", grid, 2, "f4")
        self._draw("mean", [wpose, w], textures={"t_max": top_max})
        sums = self._read_top(self._reduce("sum4", wpose, grid, 4, "f4"), np.float32)[:4]
        sw = self._read_top(self._reduce("sum", w, grid, 2, "f4", "mean_w"), np.float32)[:1]
        return mean_pose_of_sums(np.concatenate([sums, sw]))

    @current
    def download_particle(self, name: str, m: int) -> np.ndarray | None:
        """Particle m's entries of a field: a pass a plane copies its texel of every tile into a small texture
        (shaders/fragment/pick.glsl), read in one call."""
        if name == "assoc":
            return None
        f = FIELDS[name]
        p = self.planes[name]
        shape = f.resolve(self.dims)[1:]
        if int(np.prod(shape)) == 0:
            return np.zeros(shape, f.numpy_dtype())
        tiles = max(p.tiles, 1)
        cols, rows = self._grid(tiles)
        parts = []
        for i, pair in enumerate(p.pairs):
            c = p.comps(i)
            out = self._scratch(f"pick_{cols}x{rows}x{c}{p.kind}", (cols, rows), c, p.kind)
            self._draw("pick_i" if p.kind == "i4" else "pick_f", [out], tiles=tiles, textures={"t_src": pair[0]},
                       pick_m=m)
            parts.append(np.frombuffer(out.read(), DEVICE_DTYPE[f.dtype]).reshape(cols * rows, c)[:tiles])
        return np.concatenate(parts, axis=1).reshape(shape).astype(f.numpy_dtype())

    def _read_top(self, tex, dtype) -> np.ndarray:
        data = tex.read()
        self.io_bytes += len(data)
        return np.frombuffer(data, dtype)

    def _chunks(self, block: str, K: int, per_obs: int, fixed: int = 0, group: int = 0) -> list[tuple[int, int]]:
        """Observation ranges [k_begin, k_end) of a block's passes: all at once unless the renderer caps a shader's
        loop iterations (LOOP_CAPPED); with `group`, no range crosses a multiple of it."""
        n = max(K, 1) if self.loop_budget is None else (self.loop_budget - fixed) // per_obs  # K = 0: no passes
        if n < 1:
            raise RunError(f"opengl on {self.ctx.info['GL_RENDERER']}: {block} needs about {per_obs + fixed} loop "
                           f"iterations a fragment for one observation, more than this renderer runs in a shader "
                           f"({self.loop_budget}); run {block} on another backend or lower filter.map_capacity")
        out, k = [], 0
        while k < K:
            end = min(k + n, K)
            if group:
                end = min(end, (k // group + 1) * group)
            out.append((k, end))
            k = end
        return out

    # -- blocks --------------------------------------------------------------------------------------------------

    def _rng(self, inp: StepInputs) -> dict[str, int]:
        return {"step": inp.step & 0xFFFFFFFF, "k0": self.key[0], "k1": self.key[1]}

    def _observations(self, inp: StepInputs) -> None:
        if self.sent == inp.step:
            return
        z, ids, desc = observation_arrays(self.spec, inp)
        self._data("t_z", z, "f4")
        self._data("t_ids", ids.astype(np.int32), "i4")
        self._data("t_desc", desc, "f4")
        self.sent = inp.step

    def _predict(self, inp: StepInputs) -> dict:
        terms = reading_terms(self.spec.motion, inp.controls)
        for name, t in zip(("t_u", "t_sd", "t_d0", "t_jac"), terms, strict=True):
            self._data(name, t, "f4")
        self._draw("FB1", [("pose", 0), ("pose_pred", 0), *self._all("pose_cov")],
                   n=len(terms[0]), **self._rng(inp))
        return {}

    def _associate(self, inp: StepInputs) -> dict:
        K = inp.K
        if K == 0:
            return {}
        self._observations(inp)
        L, tiles = self.spec.capacity, -(-K // 4)
        if self.spec.association == "ml":
            for k0, k1 in self._chunks("association", K, L * (self.slot_cost + 1), K + L // 32 + 1, group=4):
                self._draw("association", [("assoc", 0)], tiles=tiles, K=K, k_begin=k0,
                           k_end=k1)
        else:
            self._chunks("association", 4, L + self.slot_cost)
            self._draw("association", [("assoc", 0)], tiles=tiles, K=K)
        return {}

    def _propose(self, inp: StepInputs) -> dict:
        if inp.K == 0:
            return {}
        self._observations(inp)
        self._chunks("FB2", 1, inp.K * (self.slot_cost + 12))
        self._draw("FB2", [("pose", 0), ("log_weight", 0)], K=inp.K, **self._rng(inp))
        return {}

    def _map_targets(self) -> list[tuple[str, int]]:
        return [("lm_mean", 0), ("lm_id", 0), ("lm_exist", 0), *self._all("lm_cov")]

    def _report(self, key: str, inp: StepInputs):
        """The count pass after a map pass (lm_count, and the block's report reduced to one texel, a pyramid of its
        own so that FB3's and FB4's are both there at the step's end); returns the top texture."""
        grid = (self.W, self.H)
        report = self._scratch("report", grid, 4, "i4")
        self._draw(key, [("lm_count", 0), report], K=inp.K)
        return self._reduce("isum", report, grid, 4, "i4", key)

    def _estimate(self, inp: StepInputs) -> dict:
        self._observations(inp)
        K, D = inp.K, self.spec.dim
        for k0, k1 in self._chunks("FB3", K, 2 * self.slot_cost + 4 * D**3 + 8):
            self._draw("weight", [("log_weight", 0)], k_begin=k0, k_end=k1)
        self._draw("update", self._map_targets(), tiles=self.spec.capacity, K=K)
        top = self._report("count3", inp)
        return self.removed_output(lambda: self._read_top(top, np.int32))

    def _initialize(self, inp: StepInputs) -> dict:
        K = inp.K
        if K == 0:
            return {"map_drops": 0}
        self._check_new_ids(inp)
        self._observations(inp)
        targets = self._map_targets()
        if self.spec.anchor_dim:
            targets.append(("lm_anchor", 0))
        if self.spec.desc_dim:
            targets.append(("lm_desc", 0))
        self._draw("initialize", targets, tiles=self.spec.capacity, K=K,
                   id_base=int(inp.step * ID_STRIDE))
        top = self._report("count4", inp)
        # the pyramid's top holds (drops, first particle with one) where the counters hold them at [1], [2]
        return self.drops_output(inp.step, lambda: np.concatenate([[0], self._read_top(top, np.int32)[:2]]))

    def _scan(self, src, pair: str):
        """The inclusive scan of a u64 texture into one of two scratch textures (src is kept); returns it."""
        grid = (self.W, self.H)
        a, b = (self._scratch(f"{pair}{i}", grid, 2, "u4") for i in range(2))
        cur, offset = src, 1
        while offset < self.M:
            dst = b if cur is a else a
            self._draw("scan", [dst], textures={"t_in": cur}, offset=offset)
            cur, offset = dst, 2 * offset
        return cur

    def _resample(self, inp: StepInputs) -> dict:
        M, grid = self.M, (self.W, self.H)
        lw = self.planes["log_weight"].pairs[0][0]
        top_max = self._reduce("max", lw, grid, 1, "f4")
        e = self._scratch("e", grid, 2, "f4")
        self._draw("exp", [e], textures={"t_max": top_max})
        top_sums = self._reduce("sum", e, grid, 2, "f4")
        q = self._scratch("q", grid, 2, "u4")
        self._draw("normalize", [("log_weight", 0), ("ancestor", 0), q], textures={"t_max": top_max,
                                                                                   "t_sums": top_sums})
        neff_tex = self._scratch("neff", (1, 1), 1, "f4")
        self._draw("neff", [neff_tex], textures={"t_sums": top_sums})
        out, neff_min = self.resample_decision(lambda: self._read_top(neff_tex, np.float32)[0])
        if neff_min is None:
            return out
        keep = {"t_neff": neff_tex}
        cdf = self._scan(q, "s")
        if self.spec.resampling == "residual":
            copies, resid = (self._scratch(n, grid, 2, "u4") for n in ("copies", "resid"))
            self._draw("residual_split", [copies, resid], textures={"t_cdf": cdf, "t_q": q})
            self._draw("residual", [("ancestor", 0)], textures={"t_cdf": self._scan(copies, "s"),
                                                                "t_q": self._scan(resid, "r"), **keep},
                       neff_min=neff_min, **self._rng(inp))
        else:
            self._draw("ancestors", [("ancestor", 0)], textures={"t_cdf": cdf, **keep},
                       scheme=SCHEMES[self.spec.resampling], neff_min=neff_min, **self._rng(inp))
        for name in PERSISTENT:
            p = self.planes[name]
            if name == "log_weight" or not p.pairs:
                continue
            key = "gather_i" if p.kind == "i4" else "gather_f"
            for i, pair in enumerate(p.pairs):
                self._draw(key, [(name, i)], tiles=max(p.tiles, 1), textures={"t_src": pair[0]})
        self._draw("fill", [("log_weight", 0)], textures=keep, value=float(-np.log(M)), neff_min=neff_min)
        return out
