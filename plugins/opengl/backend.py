"""The `opengl` backend: FastSLAM 2.0's blocks in GLSL through moderngl, headless on EGL, in one of two modes
(`backends.options.opengl.mode`):

- `compute` (the default; compute.py): OpenGL 4.3 compute shaders on storage buffers (shaders/compute/);
- `fragment` (fragment.py): the paper's pipeline on OpenGL 3.3 core: the state in float and integer textures, one
  full-screen pass a block stage with multiple render targets and ping-pong, FB5's reduction pyramid
  (shaders/fragment/).

Both run every block (FB1-FB5, association) for both measurement models, with the core's shared math
(slamcore/device/*.h); what both modes share on the host is base.py. `backends.FB4: opengl` with
`backends.default: opencl` is the design card's mix.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from slamcore import BackendOptions, hookimpl

from .base import OpenGLBase
from .compute import ComputeMode
from .fragment import FragmentMode


class OpenGLBackend(OpenGLBase):
    """FB1-FB5 and association in GLSL (float32), for every motion and measurement model; `mode` picks the
    implementation: OpenGLBackend(options) is a ComputeMode or a FragmentMode (both OpenGLBase subclasses)."""

    def __new__(cls, options: Mapping[str, Any] | BackendOptions | None = None):
        mode = options.mode if isinstance(options, BackendOptions) else (options or {}).get("mode")
        impl = FragmentMode if mode == "fragment" else ComputeMode
        instance = object.__new__(impl)
        instance.__init__(options)  # not an OpenGLBackend instance, so Python does not call it
        return instance


@hookimpl
def register_backends(register):
    register(OpenGLBackend)
