"""The OpenGL backend's compute shaders on Mesa llvmpipe: conformance of the blocks it has (FB1-FB4, association),
the design card's mix (FB4 on OpenGL, the rest on OpenCL) and every single-block swap both ways, in lockstep with
the reference (FB5 stays on numpy: it has no shader yet)."""

import os

import pytest

from conftest import lockstep
from plugins.opengl.backend import OpenGLBackend  # noqa: I001
from slamcore.blocks import BLOCK_NAMES
from slamcore.config import load_config
from slamcore.conformance import assert_conforms


@pytest.fixture(scope="module", autouse=True)
def gl_present():
    a = OpenGLBackend.availability()
    if not a.ok:
        if os.environ.get("CI"):
            pytest.fail(f"no OpenGL 4.3 through EGL in CI: {a.reason}")
        pytest.skip(a.reason)


def test_conformance_of_the_compute_shaders():
    assert_conforms("opengl")


GL_BLOCKS = [b for b in BLOCK_NAMES if b != "FB5"]
MIXES = {
    "FB4 opengl, the rest opencl": {"FB4": "opengl", **{b: "opencl" for b in BLOCK_NAMES if b != "FB4"}},
    **{f"{b} opengl": {b: "opengl"} for b in GL_BLOCKS},
    **{f"all but {b} opengl": {x: "opengl" for x in GL_BLOCKS if x != b} for b in GL_BLOCKS},
}


@pytest.mark.parametrize("mixed", list(MIXES.values()), ids=list(MIXES))
def test_mixes_match_the_reference_step_by_step(mixed):
    if "opencl" in mixed.values():
        pytest.importorskip("pyopencl")
    worst, flipped = lockstep(load_config("configs/sim.yaml", ["source.steps=40"]), mixed, 40)
    assert worst < 2e-3 and flipped < 0.01, (worst, flipped)


def test_a_mode_that_is_not_built_is_refused(cli):
    r = cli("run", "configs/sim.yaml", "--set", "backends.FB4=opengl", "--set", "backends.options.opengl.mode=fragment",
            "--set", "source.steps=3")
    assert r.returncode == 2 and "mode 'fragment' is not built yet" in r.stderr and "Traceback" not in r.stderr
