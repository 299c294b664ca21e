"""What device backends (OpenCL, both OpenGL modes, a third party's GPU backend) share and the backend contract does
not need: the run's constants as compile-time defines, the particle-fastest layout of the fields, the step's inputs
as device arrays, and the shared per-particle kernel sources in this folder (`*.h`, docs/architecture.md
"Device math, once")."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from slamcore.backend import Backend, Deferred, FilterSpec, checked_map_drops
from slamcore.blocks import BLOCK_NAMES
from slamcore.errors import ConfigError
from slamcore.models.motion import wrap_angle
from slamcore.pose_estimate import ParticleSummary
from slamcore.state import FREE, GATED, ID_STRIDE, IGNORED, NEW

#: The folder of the shared kernel sources.
SOURCES = Path(__file__).parent
#: FB5's resampling schemes as the kernels number them.
SCHEMES = {"systematic": 0, "stratified": 1, "multinomial": 2}  # residual resampling has kernels of its own


def model_constants(spec: FilterSpec) -> dict[str, int | float]:
    """The run's constants a device backend compiles in (OpenCL -D macros, GLSL #defines), the constants host and
    device share (slot sentinels, `ID_STRIDE`, scheme codes) among them: sizes (LD the landmark dimension, LA the
    anchor's), the models' codes (MOTION, MEASUREMENT: `Registry.model_code`, from the registry) and their own
    constants (`Model.device_constants()`, e.g. TRACK_WIDTH, or the camera's CU), association and existence
    settings. SCALE0, SCALE1: the motion model's calibration; Q0, Q1: the diagonal of the observation noise Q."""
    from slamcore.plugins import get_registry

    meas, motion = spec.measurement, spec.motion
    registry = get_registry()
    q0, q1 = np.diag(meas.Q)
    core = {
        "M": spec.particles, "L": spec.capacity, "E": spec.desc_dim, "LD": meas.dim, "LA": meas.anchor_dim,
        "MOTION": registry.model_code(motion), "MEASUREMENT": registry.model_code(meas),
        "SCALE0": float(motion.scale[0]), "SCALE1": float(motion.scale[1]),
        "Q0": float(q0), "Q1": float(q1),
        "ASSOC_ML": int(spec.association == "ml"), "LOG_P0": float(np.log(spec.new_landmark_p)),
        "WEIGHTS_JOINT": int(spec.weights == "joint"),
        "HAS_GATE": int(spec.gate_chi2 is not None), "GATE_CHI2": float(spec.gate_chi2 or 0.0),
        "DESC_GATE": float(spec.descriptor_gate or 0.0),
        "EXIST_INIT": spec.existence_initial, "EXIST_MISS": spec.existence_miss,
        "FREE": FREE, "NEW": NEW, "IGNORED": IGNORED, "GATED": GATED, "ID_STRIDE": ID_STRIDE,
        **{f"SCHEME_{name.upper()}": code for name, code in SCHEMES.items()},
    }
    out = dict(core)
    for model in (motion, meas):
        for name, value in model.device_constants().items():
            if name in out:
                whose = "the core's" if name in core else "the other model's"
                raise ConfigError(f"{model.role} model '{model.name}': its device constant {name} is {whose}; "
                                  "rename it in the model's device_constants() and device_source()")
            out[name] = value
    return out


#: The include lines a model's branch is spliced at: `#include "model:motion"` (in motion.h) and
#: `#include "model:measurement"` (in measure.h).
MODEL = "model:"


#: The prefix of an include line that names a shared source of this folder (`#include "device:philox.h"`).
SHARED = "device:"


def splice(text: str, local: Path, seen: set[str] | None = None, spec: FilterSpec | None = None) -> str:
    """`text` with every `#include "file"` line replaced by that file, each file once (the first time): `device:`
    names are this folder's shared sources, `model:motion` and `model:measurement` the branch of the run's model
    (`spec`'s, `Model.device_source()`), others are relative to `local` (the backend's kernel folder). OpenCL C
    and GLSL get the same splicing, GLSL having no includes of its own."""
    seen = set() if seen is None else seen
    out = []
    for line in text.splitlines():
        if not line.startswith("#include "):
            out.append(line)
            continue
        name = line.split('"')[1]
        if name in seen:
            continue
        seen.add(name)
        if name.startswith(MODEL):
            if spec is None:
                raise ValueError(f'#include "{name}" needs the run\'s FilterSpec: pass spec= to splice')
            model = getattr(spec, name[len(MODEL):])
            out.append(splice(model.device_source(), local, seen, spec).rstrip("\n"))
            continue
        path = SOURCES / name[len(SHARED):] if name.startswith(SHARED) else local / name
        out.append(splice(path.read_text(), local, seen, spec))
    return "\n".join(out) + "\n"


def sources_of_plugins(spec: FilterSpec) -> str:
    """A build failure's hint where the run's device source is not all slamcore's: '; the motion model 'X' (plugin
    'P' of DIST) brings its own device source: check its device_source()' for each such model, else ''."""
    from slamcore.plugins import origin

    hints = []
    for model in (spec.motion, spec.measurement):
        info = origin(type(model))
        if info is not None and not info.builtin:
            hints.append(f"the {model.role} model '{model.name}' (plugin '{info.name}' of "
                         f"{info.distribution or 'an unknown distribution'}) brings its own device source: check "
                         "its device_source()")
    return "".join(f"; {h}" for h in hints)


def literals(constants: dict[str, int | float]) -> dict[str, str]:
    """Constants as C / GLSL literals: floats with an `f` suffix (single precision in both languages), negative
    integers in parentheses (so that a macro never fuses with the token before it)."""

    def lit(v: int | float) -> str:
        if isinstance(v, float):
            return repr(v) + "f"
        return f"({int(v)})" if int(v) < 0 else str(int(v))

    return {k: lit(v) for k, v in constants.items()}


UNIFORM_RUNS = 64  # `uniform_runs` gives up beyond this many fills: an upload then costs less than the launches


def uniform_runs(row: np.ndarray, dtype: type) -> list[tuple[int, int, np.generic]] | None:
    """One particle's value of a field whose particles are all equal, as the fills that write the whole field in
    the particle-fastest layout (`to_particle_fastest`): (first, stop, value) for each run of equal elements of
    `row` (flattened, in the device's `dtype`), which covers elements first * M .. stop * M - 1; None beyond
    UNIFORM_RUNS runs."""
    flat = np.asarray(row, dtype).reshape(-1)
    if not flat.size:
        return []
    bits = flat.view(np.dtype(f"u{flat.itemsize}"))  # by bit pattern: -0.0 is not 0.0, NaN is itself
    starts = np.flatnonzero(np.r_[True, bits[1:] != bits[:-1]])
    if len(starts) > UNIFORM_RUNS:
        return None
    stops = np.r_[starts[1:], flat.size]
    return [(int(a), int(b), flat[a]) for a, b in zip(starts, stops, strict=True)]


def reading_terms(motion, controls: np.ndarray) -> tuple[np.ndarray, ...]:
    """FB1's particle-independent terms of a step's control readings, as float32 arrays for a device kernel:
    the readings (n, 3), their noise std (n, 2), the noise-free (delta_s, delta_theta) (n, 2) and its Jacobian in
    the readings (n, 4), row-major."""
    u = np.asarray(controls, np.float64).reshape(-1, 3)
    if not len(u):
        return tuple(np.zeros((0, k), np.float32) for k in (3, 2, 2, 4))
    ds, dth = motion.displacement(u)
    return tuple(a.astype(np.float32) for a in (u, motion.control_std(u), np.column_stack([ds, dth]),
                                                 motion.displacement_jacobian(u).reshape(-1, 4)))


def to_particle_fastest(a: np.ndarray, dtype: type) -> np.ndarray:
    """A host field (M, r...) in the device layout of the OpenCL and OpenGL backends: (r..., M), contiguous, so
    that consecutive work-items (particles) read consecutive addresses."""
    return np.ascontiguousarray(np.moveaxis(np.asarray(a, dtype), 0, -1))


def from_particle_fastest(dev: np.ndarray, shape: tuple[int, ...], host_dtype: np.dtype) -> np.ndarray:
    """The inverse of `to_particle_fastest`: device data (any shape, r... x M elements) as the host field `shape`."""
    return np.moveaxis(np.asarray(dev).reshape(tuple(shape[1:]) + tuple(shape[:1])), -1, 0).astype(host_dtype)


def observation_arrays(spec: FilterSpec, inputs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A step's observations as a device backend sends them: z (K, 2) float32, the ids of `first_ids` (K,) int64
    under known association (empty otherwise) and the descriptors (K,) float32 under a descriptor gate (else
    empty)."""
    K = inputs.K
    z = np.asarray(inputs.z, np.float32).reshape(K, 2)
    ids = first_ids(inputs.ids, K if spec.association == "known" else 0)
    use_desc = spec.desc_dim and inputs.desc is not None
    desc = np.asarray(inputs.desc, np.float32).reshape(K) if use_desc else np.zeros(0, np.float32)
    return z, ids, desc


def first_ids(ids: np.ndarray | None, K: int) -> np.ndarray:
    """Known-id association's ids as a device kernel takes them: (K,) int64, -1 where an id repeats an earlier one
    or is negative (those observations are ignored, as the reference does)."""
    out = np.full(K, -1, np.int64)
    if ids is not None and K:
        raw = np.asarray(ids, np.int64)
        _, first = np.unique(raw, return_index=True)
        out[first] = np.where(raw[first] >= 0, raw[first], -1)
    return out


#: The method each block runs in a `DeviceBackend`.
BLOCK_METHODS = {"FB1": "_predict", "association": "_associate", "FB2": "_propose", "FB3": "_estimate",
                 "FB4": "_initialize", "FB5": "_resample"}
#: A step's counters as the kernels start them: FB3's freed slots, FB4's new landmarks past the free slots, the
#: first particle that had one (an atomic min), and a spare word.
COUNTERS_RESET = np.array([0, 0, np.iinfo(np.int32).max, 0], np.int32)
#: Particles from which a device backend reduces the mean pose itself: below it, downloading pose and log weight
#: (16 bytes a particle) costs less than the reduction's launches.
DEVICE_MEAN_POSE = 4096


class DeviceBackend(Backend):
    """What the OpenCL backend and both OpenGL modes do the same way: the dispatch from a block to its method
    (`BLOCK_METHODS`), the counters protocol (FB3's freed slots, FB4's map drops, read back as `Deferred` outputs),
    FB5's choice between reading N_eff (synchronised) and deciding on the device (pipelined), and the mean pose's
    last reduction from per-group partial sums. A subclass implements the methods of `BLOCK_METHODS` and may
    override `later` (how a deferred read runs, e.g. with a GL context current)."""

    def compute(self, block: str, inputs) -> dict:
        return getattr(self, BLOCK_METHODS[block])(inputs)

    def compute_step(self, inputs) -> dict[str, dict] | None:
        """Pipelined, the step's blocks issued one after the other with no scheduler between them (their launches
        as `compute` makes them); synchronised, None (each block is timed on its own)."""
        if not self.pipelined:
            return None
        return {block: self.compute(block, inputs) for block in BLOCK_NAMES}

    def refuses(self, block: str, spec: FilterSpec) -> str | None:
        """The device math decides a particle's observations in their order (`associate.h`); best-first order
        and joint compatibility run on the numpy and cpu_mp backends only."""
        if block != "association" or spec.association != "ml":
            return None
        if spec.association_order != "sequential":
            return (f"filter.association.order: {spec.association_order} is not implemented on {self.name} (its "
                    "kernels assign in observation order); use order: sequential, or backends.association: numpy")
        if spec.association_joint:
            return (f"filter.association.joint is not implemented on {self.name}; use joint: false, or "
                    "backends.association: numpy")
        return None

    def later(self, read) -> Deferred:
        """An output read back once the device has run what produced it."""
        return Deferred(read)

    def removed_output(self, counters) -> dict:
        """FB3's output: the slots freed this step, from `counters()` (the step's counters, read back)."""
        return {"removed": self.later(lambda: int(counters()[0]))}

    def drops_output(self, step: int, counters) -> dict:
        """FB4's output: the new landmarks beyond the free slots (one line, exit 1, under `map_full: error`)."""
        spec = self.spec

        def drops() -> int:
            c = counters()
            return checked_map_drops(spec, step, int(c[1]), int(c[2]))

        return {"map_drops": self.later(drops)}

    def resample_decision(self, read_neff) -> tuple[dict, float | None]:
        """FB5's outputs and the N_eff bound the resampling kernels get: synchronised, N_eff is read now and a
        step that keeps its particles returns bound None (nothing more to launch), else +inf (the kernels always
        resample); pipelined, the kernels compare N_eff with the threshold themselves and the outputs are
        deferred."""
        threshold = self.spec.resampling_threshold * self.spec.particles
        if self.pipelined:
            neff = self.later(read_neff)
            return {"neff": neff, "resampled": Deferred(lambda: not neff.value() >= threshold)}, threshold
        value = float(read_neff())
        if value >= threshold:
            return {"neff": value, "resampled": False}, None
        return {"neff": value, "resampled": True}, float("inf")


#: the floats a work-group of the particle summary hands back (`summary_of_partials`): its SUMMARY_SUMS sums
#: (resample.h), the box's three minima and three maxima, the count of non-finite particles, its highest log weight
#: and that particle
SUMMARY_SUMS = 12
SUMMARY_OUT = SUMMARY_SUMS + 9


def summary_of_partials(partials: np.ndarray) -> ParticleSummary:
    """The particle summary (`slamcore.pose_estimate.ParticleSummary`) from per-group partials (float32,
    SUMMARY_OUT a group, the particle as int32 bits, then the reference pose): the sums added in float64, the box
    and the count folded, the best particle that of the highest of the groups' log weights (the first of equal
    ones, as numpy's argmax over all particles)."""
    p = np.asarray(partials, np.float32)
    groups = (len(p) - 3) // SUMMARY_OUT
    g = p[:groups * SUMMARY_OUT].reshape(groups, SUMMARY_OUT)
    S = SUMMARY_SUMS
    top, m = g[:, S + 7], g[:, S + 8].copy().view(np.int32)
    best = int(m[top == top.max()].min()) if np.any(np.isfinite(top)) else -1
    return ParticleSummary(ref=p[groups * SUMMARY_OUT:].astype(np.float64), sums=g[:, :S].astype(np.float64).sum(0),
                           low=g[:, S:S + 3].min(0).astype(np.float64),
                           high=g[:, S + 3:S + 6].max(0).astype(np.float64), bad=int(g[:, S + 6].sum()), best=best)


def mean_pose_of_sums(partials: np.ndarray) -> np.ndarray:
    """The weighted mean pose from per-group partial sums (groups, 5) of w x, w y, w sin theta, w cos theta and w,
    added in float64."""
    sx, sy, ss, sc, sw = np.asarray(partials, np.float64).reshape(-1, 5).sum(0)
    return np.array([sx / sw, sy / sw, wrap_angle(np.arctan2(ss, sc))])
