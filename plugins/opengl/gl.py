"""What both modes of the OpenGL backend share: the process's headless GL context, shader sources with their
includes and the run's #defines, and the limits of the renderer."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import numpy as np

from slamcore import FilterSpec
from slamcore.device import literals, model_constants, splice

SHADERS = Path(__file__).with_name("shaders")
DEVICE_DTYPE = {"f": np.float32, "i32": np.int32, "i64": np.int32}
MAX_GROUPS = 65535  # per dispatch dimension; larger dispatches fail silently
# Mesa's software renderers stop a shader invocation's loops after 65535 iterations in all (gallivm's
# LP_MAX_TGSI_LOOP_ITERATIONS), silently: there the observations of a step are split over several dispatches
LOOP_CAPPED = ("llvmpipe", "softpipe", "lavapipe")
LOOP_BUDGET = 65535
_CONTEXT: list[Any] = []


def context():
    """The process's headless GL context (EGL), made on first use: OpenGL 4.3 where the driver gives it (compute
    mode), else 3.3 (fragment mode). A driver may answer exactly the version asked for (NVIDIA 580 answers a 3.3
    request with 3.3), so 4.3 is asked for first."""
    if not _CONTEXT:
        import moderngl

        try:
            _CONTEXT.append(moderngl.create_standalone_context(backend="egl", require=430))
        except Exception:  # no 4.3 here: the fragment mode's 3.3 (the driver's own error if not even that)
            _CONTEXT.append(moderngl.create_standalone_context(backend="egl", require=330))
    return _CONTEXT[0]


def current(method):
    """Run a backend method with the backend's GL context current (a rendering source has its own context), and
    the previous one current again after."""

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        with self.ctx:
            return method(self, *args, **kwargs)

    return wrapper


def source(name: str, spec: FilterSpec | None = None, seen: set[str] | None = None) -> str:
    """A shader's text with its `#include "file"` lines replaced by those files, each once (GLSL has no includes;
    `device:` names are the core's shared sources, `model:` ones the branches of `spec`'s models,
    slamcore.device.splice)."""
    return splice((SHADERS / name).read_text(), SHADERS, seen, spec)


def defines(spec: FilterSpec, **extra: int) -> str:
    """The #define lines of a run: slamcore's model constants and a mode's own (the work-group size, the layout)."""
    return "".join(f"#define {k} {v}\n" for k, v in literals({**model_constants(spec), **extra}).items())


