"""The base of both modes of the `opengl` backend (compute.py, fragment.py): what they share."""


from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import Field

from slamcore import (
    BLOCK_NAMES,
    FIELDS,
    ID_STRIDE,
    Availability,
    BackendOptions,
    ConfigError,
    Deferred,
    FilterSpec,
    ParticleSet,
    RunError,
    StepInputs,
)
from slamcore.device import DeviceBackend

from .gl import context, current

MODES = ("compute", "fragment")
NEEDS = {"compute": 430, "fragment": 330}  # the OpenGL version each mode needs


class OpenGLOptions(BackendOptions):
    mode: Literal["compute", "fragment"] = Field("compute", description="compute shaders (OpenGL 4.3), or the "
                                                 "paper's fragment pipeline on textures (OpenGL 3.3 core)")
    work_group: int | None = Field(None, ge=1, strict=True, description="mode compute: invocations a work group "
                                   "for the per-particle shaders (default: 64)")
    max_texture_size: int | None = Field(None, ge=1, strict=True, description="mode fragment: the largest texture "
                                         "side to use (default: the renderer's GL_MAX_TEXTURE_SIZE)")

    def only_for(self, mode: str, keys: tuple[str, ...]) -> None:
        """Refuse options set for the other mode (one line naming them)."""
        other = sorted(self.model_fields_set - {"mode", *keys})
        if other:
            raise ConfigError(f"backends.options.opengl: {', '.join(other)} has no meaning in mode {mode} "
                              f"(known: mode, {', '.join(keys)})")


class OpenGLBase(DeviceBackend):
    """What both modes share: the registered name, blocks, options and availability, the GL context, the
    int32 checks of landmark ids, and deferred reads with the context current."""

    name = "opengl"
    blocks = frozenset(BLOCK_NAMES)
    description = "GLSL through moderngl (EGL), float32: compute shaders, or the paper's fragment pipeline"
    Options = OpenGLOptions

    @classmethod
    def availability(cls) -> Availability:
        try:
            ctx = context()
        except Exception as exc:  # no EGL, no GL 3.3: the driver's own words
            return Availability(False, f"no OpenGL 3.3 context through EGL ({type(exc).__name__}: {exc})")
        modes = [m for m in MODES if ctx.version_code >= NEEDS[m]]
        return Availability(True, f"{ctx.info['GL_RENDERER']}, OpenGL {ctx.info['GL_VERSION']} "
                                  f"(modes: {', '.join(modes)})")

    def refuses(self, block: str, spec: FilterSpec) -> str | None:
        if (reason := super().refuses(block, spec)) is not None:
            return reason
        mode = self.options.mode
        version = context().version_code
        if version < NEEDS[mode]:
            return (f"mode {mode} needs OpenGL {NEEDS[mode] / 100:.1f}; this renderer has {version / 100:.1f} "
                    "(use mode: fragment)")
        return None

    def bind(self, spec: FilterSpec, state: ParticleSet) -> None:
        super().bind(spec, state)
        self.ctx = context()
        with self.ctx:
            self._build(spec, state)

    def _build(self, spec: FilterSpec, state: ParticleSet) -> None:
        """The mode's programs and device copies of the fields (with the context current)."""
        raise NotImplementedError

    def close(self) -> None:
        """Release every GL object this backend made (programs, textures, framebuffers, buffers); the context is
        the process's and stays. Without this each bind's compiled shaders stay in the driver for the life of the
        process (llvmpipe: some 15 MB a fragment-mode bind)."""
        ctx = getattr(self, "ctx", None)
        if ctx is None:
            return
        with ctx:
            for obj in gl_objects(vars(self)):
                obj.release()
        for name, value in list(vars(self).items()):
            if name != "ctx" and any(True for _ in gl_objects({name: value})):
                setattr(self, name, None)
        self.ctx = None

    def device_nbytes(self, name: str, state: ParticleSet) -> int:
        return int(np.prod(FIELDS[name].resolve(state.dims))) * 4  # float32 and int32 on the device

    @current
    def compute(self, block: str, inputs: StepInputs) -> dict[str, Any]:
        return super().compute(block, inputs)

    @current
    def upload(self, name: str, array: np.ndarray) -> None:
        self._send(name, np.asarray(array))

    def _send(self, name: str, a: np.ndarray) -> None:
        """`upload` with the context current: a non-empty array's ids checked to fit int32, then `_upload`."""
        if a.size:
            check_int32(name, a)
            self._upload(name, a)

    def _upload(self, name: str, a: np.ndarray) -> None:
        """Write a non-empty host array (ids checked to fit int32) to the mode's device copy of field `name`."""
        raise NotImplementedError

    @current
    def finish(self) -> None:
        self.ctx.finish()

    def later(self, read):
        """A Deferred output read back with this backend's context current (the scheduler resolves it outside
        the backend's methods; the context cannot be entered twice)."""

        def value():
            with self.ctx:
                return read()

        return Deferred(value)

    def _check_new_ids(self, inp: StepInputs) -> None:
        """FB4 under maximum likelihood numbers new landmarks step * ID_STRIDE + k: int32 in GLSL."""
        if self.spec.association == "ml" and inp.step * ID_STRIDE + inp.K > np.iinfo(np.int32).max:
            raise RunError(f"opengl: landmark ids of step {inp.step} pass 2^31 (int32 in GLSL); run FB4 on another "
                           "backend for runs this long")


def check_int32(name: str, a: np.ndarray) -> None:
    """Landmark ids are int32 in GLSL (no 64-bit integers without an extension)."""
    if FIELDS[name].dtype == "i64" and (a.max() > np.iinfo(np.int32).max or a.min() < np.iinfo(np.int32).min):
        raise RunError(f"opengl: field {name} holds values beyond int32 (landmark ids past 2^31); run FB1 and "
                       "FB4 on another backend")


def gl_objects(value: Any, seen: set[int] | None = None):
    """The moderngl objects (anything with `release` but the context) held in a value, its dicts, lists and
    tuples, each once."""
    import moderngl

    seen = set() if seen is None else seen
    if id(value) in seen:
        return
    seen.add(id(value))
    if isinstance(value, dict):
        for v in value.values():
            yield from gl_objects(v, seen)
    elif isinstance(value, (list, tuple)):
        for v in value:
            yield from gl_objects(v, seen)
    elif not isinstance(value, moderngl.Context) and type(value).__module__.startswith("moderngl") \
            and hasattr(value, "release"):
        yield value
