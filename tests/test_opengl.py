"""The OpenGL backend on Mesa llvmpipe, in both modes: conformance of every block (fragment mode also for particle
counts that are not powers of two, and with tiles wrapped over several rows), the design card's mix (FB4 on OpenGL,
the rest on OpenCL) and every single-block swap both ways in lockstep with the reference, FB5's reductions at 2^18
particles, and whole runs."""

import os

import pytest
from slamcore_opengl.backend import OpenGLBackend  # noqa: I001

from conftest import lockstep
from slamcore.blocks import BLOCK_NAMES
from slamcore.config import load_config
from slamcore.conformance import assert_conforms
from slamcore.state import PERSISTENT


@pytest.fixture(scope="module", autouse=True)
def gl_present():
    a = OpenGLBackend.availability()
    if not a.ok:
        if os.environ.get("CI"):
            pytest.fail(f"no OpenGL 4.3 through EGL in CI: {a.reason}")
        pytest.skip(a.reason)


def test_conformance_of_the_compute_shaders():
    assert_conforms("opengl")


@pytest.mark.parametrize("particles,options", [(64, {}), (37, {"max_texture_size": 64}), (1000, {})],
                         ids=["64", "37 particles, tiles wrapped over rows", "1000 particles"])
def test_conformance_of_the_fragment_pipeline(particles, options):
    """37 particles are a 7 x 6 grid with 5 padding texels; a 64-texel texture cap puts 9 slots a row of tiles (16
    slots: 2 rows; 320: 16) and 64 step inputs a row of the data textures."""
    from slamcore.conformance import make_cases

    assert_conforms("opengl", options={"mode": "fragment", **options}, cases=make_cases(particles=particles))


def test_the_fragment_shaders_are_glsl_330():
    """Mode fragment needs only OpenGL 3.3 core: every shader it compiles says #version 330 core (and nothing
    later), so the compiler refuses any later feature (compute shaders, storage buffers, umulExtended, doubles)."""
    from slamcore_opengl.fragment import PROGRAMS

    from slamcore.conformance import make_cases

    for case in make_cases()[::5]:
        b = OpenGLBackend({"mode": "fragment"})
        b.bind(case.spec, case.before.copy())
        assert set(b.sources) == set(PROGRAMS)
        for text in b.sources.values():
            assert [line for line in text.splitlines() if line.lstrip().startswith("#version")] == ["#version 330 core"]
        b.close()


GL_BLOCKS = list(BLOCK_NAMES)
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


CAMERA_MIXES = {
    "sim_camera_points, all opengl": ("configs/sim_camera_points.yaml", {b: "opengl" for b in BLOCK_NAMES}),
    "sim_camera, FB4 opengl, the rest opencl": (
        "configs/sim_camera.yaml", {"FB4": "opengl", **{b: "opencl" for b in BLOCK_NAMES if b != "FB4"}}),
}


@pytest.mark.parametrize("config,mixed", list(CAMERA_MIXES.values()), ids=list(CAMERA_MIXES))
def test_the_camera_model_on_opengl_matches_the_reference_step_by_step(config, mixed):
    if "opencl" in mixed.values():
        pytest.importorskip("pyopencl")
    worst, flipped = lockstep(load_config(config, ["source.steps=30", "filter.particles=64"]), mixed, 30)
    assert worst < 2e-3 and flipped < 0.01, (worst, flipped)



def test_an_unknown_mode_or_option_is_one_line(cli):
    r = cli("run", "configs/sim.yaml", "--set", "backends.FB4=opengl", "--set", "backends.options.opengl.mode=vertex",
            "--set", "source.steps=3")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "backends.options.opengl.mode: Input should be 'compute' or 'fragment' (got 'vertex')" in r.stderr
    r = cli("conformance", "opengl", "--mode", "fragment", "--option", "max_texture_size=0")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "backends.options.opengl.max_texture_size: Input should be greater than or equal to 1 (got 0)" in r.stderr
    r = cli("conformance", "opengl", "--mode", "fragment", "--option", "work_group=32")
    assert r.returncode == 2 and "work_group has no meaning in mode fragment" in r.stderr


FRAGMENT_MIXES = {
    "FB4 opengl-fragment, the rest opencl": ("configs/sim.yaml",
                                             {"FB4": "opengl", **{b: "opencl" for b in BLOCK_NAMES if b != "FB4"}}),
    "sim, all opengl-fragment": ("configs/sim.yaml", {b: "opengl" for b in BLOCK_NAMES}),
    "sim_camera_points, all opengl-fragment": ("configs/sim_camera_points.yaml", {b: "opengl" for b in BLOCK_NAMES}),
    **{f"{b} opengl-fragment": ("configs/sim.yaml", {b: "opengl"}) for b in GL_BLOCKS},
    **{f"all but {b} opengl-fragment": ("configs/sim.yaml", {x: "opengl" for x in GL_BLOCKS if x != b})
       for b in GL_BLOCKS},
}


@pytest.mark.parametrize("config,mixed", list(FRAGMENT_MIXES.values()), ids=list(FRAGMENT_MIXES))
def test_the_fragment_pipeline_matches_the_reference_step_by_step(config, mixed):
    if "opencl" in mixed.values():
        pytest.importorskip("pyopencl")
    cfg = load_config(config, ["source.steps=30", "filter.particles=64", "backends.options.opengl.mode=fragment"])
    worst, flipped = lockstep(cfg, mixed, 30)
    assert worst < 2e-3 and flipped < 0.01, (worst, flipped)


def test_weights_neff_and_resampling_at_2_to_the_18_particles():
    import numpy as np

    from slamcore import rng
    from slamcore.backend import FilterSpec
    from slamcore.blocks import StepInputs
    from slamcore.models import DiffDrive, RangeBearing
    from slamcore.reference.resample import ancestors, effective_sample_size, normalize
    from slamcore.state import ParticleSet

    M = 2**18
    spec = FilterSpec(particles=M, capacity=1, motion=DiffDrive(), measurement=RangeBearing(),
                      resampling_threshold=1.0)
    st = ParticleSet(M, 1)
    b = OpenGLBackend({})
    b.bind(spec, st)
    lw = np.random.default_rng(2).normal(0, 8, M).astype(np.float32).astype(np.float64)
    b.upload("log_weight", lw)
    inp = StepInputs(3, 0.0, np.zeros((0, 3)), np.zeros((0, 2)))
    b.begin_step(inp)
    out = b.compute("FB5", inp)
    w = np.exp(normalize(lw))
    assert out["resampled"] and abs(out["neff"] / effective_sample_size(w) - 1) < 1e-4
    u = rng.uniforms(0, 3, "FB5", np.zeros(1, np.uint32))[:, 0]
    assert np.mean(b.download("ancestor") == ancestors("systematic", w, u)) > 0.999


@pytest.mark.parametrize("mode", ["compute", "fragment"])
def test_a_whole_simulator_run_on_opengl_beats_dead_reckoning(cli, tmp_path, mode):
    import json

    r = cli("run", "configs/sim.yaml", "--out", str(tmp_path), "--set", "backends.default=opengl",
            "--set", f"backends.options.opengl.mode={mode}", "--set", "output.sinks.plot=false", "--set",
            "output.sinks.mcap=false")
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["backends"]["FB5"] == "opengl" and s["ate_rmse_m"] < 0.25 * s["dead_reckoning_ate_rmse_m"]


@pytest.mark.parametrize("backend,options", [("opengl", {}), ("opengl", {"mode": "fragment"}), ("opencl", {})],
                         ids=["opengl-compute", "opengl-fragment", "opencl"])
def test_the_device_estimate_is_the_weighted_mean_of_the_device_particles(backend, options):
    """From 4096 particles the estimate is reduced where the particles are; it must equal the host's weighted mean
    (circular for the heading) of the same particles, downloaded."""
    import numpy as np

    from slamcore.backend import FilterSpec
    from slamcore.models import DiffDrive, RangeBearing
    from slamcore.plugins import get_registry
    from slamcore.pose_estimate import weighted_mean_pose
    from slamcore.state import ParticleSet

    if backend == "opencl":
        pytest.importorskip("pyopencl")
    M = 8191  # a 91 x 91 grid with padding: the pyramid must leave the padding out
    r = np.random.default_rng(5)
    b = get_registry().backend(backend)(options)
    b.bind(FilterSpec(particles=M, capacity=1, motion=DiffDrive(), measurement=RangeBearing()), ParticleSet(M, 1))
    pose = np.column_stack([r.normal(3, 0.5, M), r.normal(-2, 0.5, M), r.normal(3.1, 0.1, M)])  # heading near pi
    b.upload("pose", pose)
    b.upload("log_weight", r.normal(0, 2, M))
    want = weighted_mean_pose(b.download("pose"), b.download("log_weight"))
    got = b.mean_pose()
    assert got is not None and np.allclose(got[:2], want[:2], atol=1e-4)
    assert abs(np.angle(np.exp(1j * (got[2] - want[2])))) < 1e-4


@pytest.mark.parametrize("version", ["330 core", "430 core"])
def test_the_generator_in_glsl_is_the_reference_bit_for_bit(version):
    """Philox's 32 x 32 -> 64-bit products from 16-bit halves (GLSL 3.30, mode fragment) and from umulExtended
    (4.30): 100 000 counters' words against slamcore.rng."""
    import moderngl
    import numpy as np
    from slamcore_opengl.gl import context, defines, source

    from slamcore import FilterSpec, rng
    from slamcore.models import DiffDrive, RangeBearing

    ctx = context()
    r = np.random.default_rng(3)
    counters = r.integers(0, 2**32, (250, 400, 4), dtype=np.uint64).astype(np.uint32)
    counters[0, :4] = [[0, 0, 0, 0], [2**32 - 1] * 4, [5, 0, 5, 7], [1, 2, 3, 4]]
    key = rng.seed_key(0x123456789ABCDEF)
    spec = FilterSpec(particles=1, capacity=1, motion=DiffDrive(), measurement=RangeBearing())
    with ctx:
        prog = ctx.program(vertex_shader=f"#version {version}\n" + source("fragment/quad.vert"),
                           fragment_shader=f"#version {version}\n" + defines(spec) + source("common.glsl")
                           + source("fragment/rng_words.glsl"))
        src = ctx.texture((400, 250), 4, counters.tobytes(), dtype="u4")
        dst = ctx.texture((400, 250), 4, dtype="u4")
        for t in (src, dst):
            t.filter = (moderngl.NEAREST, moderngl.NEAREST)
        fbo = ctx.framebuffer(color_attachments=[dst])
        src.use(0)
        prog["t_counters"].value = 0
        prog["k0"].value, prog["k1"].value = key
        fbo.use()
        ctx.vertex_array(prog, []).render(moderngl.TRIANGLES, vertices=3)
        words = np.frombuffer(dst.read(), np.uint32).reshape(-1, 4)
    assert np.array_equal(words, rng.philox4x32_10(counters.reshape(-1, 4), key))


@pytest.mark.parametrize("mode", ["compute", "fragment"])
def test_a_pipelined_step_on_opengl_is_the_same_filter(mode):
    """backends.sync: step: no finish between blocks, FB5 decided in the shaders, outputs read back at the step's
    end; the same trajectory, maps and outputs as finishing every block."""
    import numpy as np

    from slamcore.run import run

    def one(sync: str):
        cfg = load_config("configs/sim.yaml", ["source.steps=100", "backends.default=opengl", f"backends.sync={sync}",
                                               f"backends.options.opengl.mode={mode}", "output.sinks.plot=false",
                                               "output.sinks.mcap=false"])
        return run(cfg, out=None, progress=False, keep=PERSISTENT)

    a, b = one("block"), one("step")
    assert np.array_equal(a.estimate, b.estimate) and np.array_equal(a.particles["lm_mean"], b.particles["lm_mean"])
    assert a.summary.resamples == b.summary.resamples > 0 and a.summary.map_drops == b.summary.map_drops


def test_the_gather_copies_every_field_when_they_take_several_dispatches(monkeypatch):
    """FB5's gather copies up to GATHER_FIELDS fields a dispatch; with 2 a dispatch (a renderer with few storage
    buffers) the fields are split over several, and FB5 still conforms on every case."""
    from slamcore_opengl import compute

    from slamcore.conformance import make_cases, run_suite

    monkeypatch.setattr(compute, "GATHER_FIELDS", 2)
    cases = make_cases(0, particles=64)
    fb5 = next(r for r in run_suite("opengl", cases=cases) if r.block == "FB5")
    assert fb5.passed and fb5.cases == len(cases), fb5.failures


def test_a_full_map_stops_the_run_where_the_reference_stops(cli, tmp_path):
    """filter.map_full: error with a map of 12 slots: both modes, synchronised or pipelined (the drop count read at
    the step's end), stop with the reference's line: the same step and particle."""

    def last_line(*extra: str) -> str:
        r = cli("run", "configs/sim.yaml", "--out", str(tmp_path), "--set", "filter.map_capacity=12", "--set",
                "filter.map_full=error", "--set", "output.sinks.plot=false", "--set", "output.sinks.mcap=false",
                "--set",
                "source.steps=60", *extra)
        assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
        return r.stderr.strip().splitlines()[-1]

    want = last_line()
    assert "map full at step 30" in want
    for mode in ("compute", "fragment"):
        for sync in ("block", "step"):
            got = last_line("--set", "backends.default=opengl", "--set", f"backends.options.opengl.mode={mode}",
                            "--set", f"backends.sync={sync}")
            assert got == want, (mode, sync)


@pytest.mark.parametrize("mode", ["compute", "fragment"])
def test_both_modes_conform_on_a_renderer_without_a_loop_cap(monkeypatch, mode):
    """A GPU driver runs a shader's loops without Mesa's cap (loop_budget None): every block, the steps without
    observations included, must conform there too (on an NVIDIA H200 FB3 refused a step of no observations)."""
    from slamcore_opengl import compute, fragment

    from slamcore.conformance import make_cases, run_suite

    monkeypatch.setattr(compute, "LOOP_CAPPED", ())
    monkeypatch.setattr(fragment, "LOOP_CAPPED", ())
    cases = [c for c in make_cases(0, particles=16) if c.name in ("random", "no_observations", "camera")]
    results = run_suite("opengl", options={"mode": mode}, cases=cases)
    assert all(r.passed for r in results), [(r.block, r.failures[:1]) for r in results if not r.passed]
