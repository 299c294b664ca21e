"""Models are plugins: a third-party motion model is one package of two files (docs/examples/slamcore-example-motion)
that installs, is listed, passes conformance on every backend and runs a config, with no core file touched."""

import json
import re
import subprocess

import numpy as np
import pytest
from test_plugins import installed

from conftest import ROOT

EXAMPLE = ROOT / "docs" / "examples" / "slamcore-example-motion"
#: the conformance of each backend, as `slamcore conformance` is asked for it
BACKENDS = {"numpy": [], "opencl": [], "opengl-compute": ["--mode", "compute"]}


@pytest.fixture(scope="module")
def example_installed():
    import importlib

    from slamcore.plugins import get_registry

    for _ in installed(EXAMPLE, "slamcore-example-motion"):
        importlib.invalidate_caches()  # the module is importable in this process too
        yield
    get_registry(reload=True)  # uninstalled: later tests in this process see the registry without it


@pytest.fixture
def registry(example_installed):
    """The in-process registry with the example loaded, loaded again without it after."""
    from slamcore.plugins import get_registry

    yield get_registry(reload=True)
    get_registry(reload=True)


def docstring_config(tmp_path, steps: int, *overrides: str) -> str:
    """The config the example's docstring gives, written to a file (with `steps` and `key: value` lines changed)."""
    import slamcore_example_motion

    text = re.search(r"\n\n(    seed: 1\n.*?)\n\n", slamcore_example_motion.__doc__, re.S)[1]
    text = "\n".join(line[4:] for line in text.splitlines()).replace("steps: 300", f"steps: {steps}")
    path = tmp_path / "bicycle.yaml"
    path.write_text(text + "\n" + "\n".join(overrides) + "\n")
    return str(path)


def read_tum(path) -> np.ndarray:
    return np.loadtxt(path, ndmin=2)


def test_the_example_is_one_package_of_two_files():
    """What its author writes: the files of the folder that git keeps (a build's output is ignored)."""
    files = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard", "."], cwd=EXAMPLE,
                           capture_output=True, text=True, check=True).stdout.split()
    assert sorted(files) == ["pyproject.toml", "slamcore_example_motion.py"]


def test_the_example_installs_and_is_listed(cli, example_installed):
    listing = json.loads(cli("plugins", "--json").stdout)
    example = next(p for p in listing if p["plugin"] == "example_motion")
    assert example["loaded"] and not example["builtin"] and example["models"] == ["motion/bicycle_slip"]
    builtin = next(p for p in listing if p["plugin"] == "models")
    assert builtin["builtin"] and builtin["models"] == ["motion/diff_drive", "motion/unicycle", "motion/ackermann",
                                                        "measurement/range_bearing", "measurement/camera"]
    assert "  model motion/bicycle_slip" in cli("plugins").stdout


def test_its_float64_math_is_the_closed_form(example_installed):
    """delta_s = v_g dt, delta_theta = v_g dt tan(delta) / (L (1 + K v_g^2)), v_g = (1 - slip) v, by hand; the
    Jacobian against central differences; the inverse (the simulator's readings) gives the readings back."""
    from slamcore_example_motion import BicycleSlip

    m = BicycleSlip(wheelbase=2.5, slip=0.1, understeer=0.01)
    ds, dth = m.displacement(np.array([2.0, np.arctan(0.5), 0.5]))
    assert ds == pytest.approx(0.9, rel=1e-15)  # 0.9 * 2 * 0.5
    assert dth == pytest.approx(0.9 * 0.5 / (2.5 * (1 + 0.01 * 1.8**2)), rel=1e-14)
    cal = BicycleSlip(slip=0.15, understeer=0.02, scale=(1.02, 0.97))
    u = np.array([[3.0, 0.12, 0.05], [2.0, -0.3, 0.1], [0.5, 0.4, 0.02]])
    J = cal.displacement_jacobian(u)
    for k in range(2):
        step = np.zeros(3)
        step[k] = 1e-6
        numeric = (np.array(cal.displacement(u + step)) - np.array(cal.displacement(u - step))) / 2e-6
        np.testing.assert_allclose(J[:, :, k], numeric.T, atol=1e-8)
    np.testing.assert_allclose(cal.controls(*cal.displacement(u), u[:, 2]), u, rtol=1e-12)


@pytest.mark.parametrize("backend", list(BACKENDS))
def test_it_passes_conformance_on_every_backend(cli, example_installed, backend):
    """`slamcore conformance` checks every block on the suite, the example's cases among them, against the float64
    reference."""
    name = backend.split("-")[0]
    r = cli("conformance", name, *BACKENDS[backend], "--particles", "16", "--json")
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr
    result = json.loads(r.stdout)
    assert result["passed"] and [b["block"] for b in result["blocks"]] == ["FB1", "association", "FB2", "FB3", "FB4",
                                                                           "FB5"]
    from slamcore.conformance import SUITE_CASES
    from slamcore.models import Ackermann, Camera, DiffDrive, RangeBearing, Unicycle

    builtin = len(SUITE_CASES) + sum(len(c.conformance_cases()) for c in (DiffDrive, Unicycle, Ackermann,
                                                                             RangeBearing, Camera))
    assert all(b["passed"] and b["cases"] == builtin + 2 and not b["refused"] for b in result["blocks"])


@pytest.mark.parametrize("backend, options", [("opencl", {}), ("opengl", {"mode": "compute"})])
def test_a_wrong_device_branch_fails_fb1_on_the_example_cases(registry, monkeypatch, backend, options):
    """The check can fail: a device branch that leaves out the understeer fails FB1 on the example's cases only."""
    from slamcore_example_motion import BicycleSlip

    from slamcore.conformance import make_cases, run_suite

    monkeypatch.setattr(BicycleSlip, "device_source", lambda self: "    float vg = BS_GROUND * u0;\n"
                        "    d.ds = vg * dt; d.dth = vg * dt * tan(u1) / BS_WHEELBASE;\n")
    if backend == "opencl":
        from slamcore_opencl import backend as opencl

        monkeypatch.setattr(opencl, "_PROGRAMS", {})  # build from the changed source, not the process's cache
    cases = [c for c in make_cases(0, particles=16, registry=registry) if c.name.startswith("bicycle")]
    assert [c.name for c in cases] == ["bicycle_slip", "bicycle_slip_hard"]
    fb1 = next(r for r in run_suite(backend, registry, options=options, cases=cases) if r.block == "FB1")
    assert not fb1.passed and {f.split(":")[0] for f in fb1.failures} == {"bicycle_slip", "bicycle_slip_hard"}


def test_a_device_source_that_does_not_build_names_the_model(registry, monkeypatch, tmp_path):
    """OpenCL's one line for a program that does not build names the plugin model whose device_source() is in it,
    not only the device."""
    from slamcore_example_motion import BicycleSlip

    from slamcore.config import load_config
    from slamcore.errors import ConfigError
    from slamcore.session import Session

    monkeypatch.setattr(BicycleSlip, "device_source", lambda self: "    d.ds = u0 * ;\n")
    cfg = load_config(docstring_config(tmp_path, 5), ["backends.default=opencl"])
    with pytest.raises(ConfigError) as err:
        Session(cfg, registry)
    line = str(err.value)
    assert "the kernels do not build" in line and "\n" not in line
    assert "the motion model 'bicycle_slip' (plugin 'example_motion' of slamcore-example-motion) brings its own " \
           "device source: check its device_source()" in line


@pytest.mark.parametrize("backend", ["numpy", "opencl"])
def test_its_config_runs_and_without_noise_dead_reckons_the_truth(cli, tmp_path, example_installed, backend):
    """The docstring's config on the simulator: without motion noise every particle follows the readings, which the
    simulator made from its own path through the model's inverse, so the estimate is the simulator's ground truth
    (to float32 on the device)."""
    config = docstring_config(tmp_path, 100, "output: {sinks: {plot: {enabled: false}}}")
    out = tmp_path / "run"
    r = cli("run", config, "--out", str(out), "--set", f"backends.default={backend}", "--set",
            "motion.noise_abs=[0,0]", "--set", "motion.noise_rel=[0,0]", "--no-progress")
    assert r.returncode == 0, r.stderr
    recorded = (out / "config.yaml").read_text()
    assert "model: bicycle_slip" in recorded and "understeer: 0.01" in recorded and "slip: 0.05" in recorded
    est, truth = read_tum(out / "trajectory.tum"), read_tum(out / "groundtruth.tum")
    assert len(est) == len(truth) == 100 and np.array_equal(est[:, 0], truth[:, 0])
    assert np.abs(est[:, 1:3] - truth[:, 1:3]).max() < (1e-6 if backend == "numpy" else 2e-3)
    assert np.hypot(*(truth[-1, 1:3] - truth[0, 1:3])) > 5.0  # it went somewhere


def test_its_config_runs_with_noise_on_the_gpu_backends(cli, tmp_path, example_installed):
    config = docstring_config(tmp_path, 150, "output: {sinks: {plot: {enabled: false}}}")
    for backend in ("opencl", "opengl"):
        out = tmp_path / backend
        r = cli("run", config, "--out", str(out), "--set", f"backends.default={backend}", "--no-progress")
        assert r.returncode == 0, r.stderr
        summary = json.loads((out / "summary.json").read_text())
        assert summary["steps"] == 150 and summary["ate_rmse_m"] < 1.0, summary["ate_rmse_m"]


def test_an_unknown_model_is_one_line_naming_the_installed_models(cli, example_installed):
    r = cli("run", "configs/sim.yaml", "--set", "motion.model=bicycle", "--set", "steps=3")
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert ("motion.model: unknown motion model 'bicycle' (installed: ackermann, bicycle_slip, diff_drive, unicycle; "
            "see `slamcore plugins`)") in lines[0]
    r = cli("run", "configs/sim.yaml", "--set", "measurement.model=lidar", "--set", "steps=3")
    assert r.returncode == 2 and "unknown measurement model 'lidar' (installed: camera, range_bearing;" in r.stderr
    # an allowlist keeps the built-in models (no config validates without them); -models leaves them out
    r = cli("run", "configs/sim.yaml", "--set", "steps=3", env={"SLAMCORE_PLUGINS": "numpy,sim,sinks"})
    assert r.returncode == 0, r.stderr
    r = cli("run", "configs/sim.yaml", "--set", "steps=3", env={"SLAMCORE_PLUGINS": "-models"})
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert "unknown motion model 'diff_drive' (installed: bicycle_slip;" in lines[0]  # the example's only
    assert lines[0].endswith("the built-in models are the plugin `models`, which SLAMCORE_PLUGINS leaves out: "
                             "remove -models")


def test_the_example_section_is_validated_by_its_class(cli, tmp_path, example_installed):
    config = docstring_config(tmp_path, 3)
    r = cli("run", config, "--set", "motion.slip=1.5")
    assert r.returncode == 2 and r.stderr.strip().splitlines()[-1].endswith(
        "motion.slip: Input should be less than 1 (got 1.5)"), r.stderr
    r = cli("run", config, "--set", "motion.track_width=0.5")
    assert r.returncode == 2 and "unknown key 'motion.track_width' (allowed here: noise_abs, noise_rel, scale, " \
        "model, wheelbase, slip, understeer)" in r.stderr


def test_the_builtin_models_keep_their_device_codes_and_constants():
    """MOTION and MEASUREMENT number the registered models, the built-ins first as they register; a model's
    constants are its own (diff_drive's track width, ackermann's wheelbase and encoder offset)."""
    from slamcore import FilterSpec
    from slamcore.device import model_constants
    from slamcore.models import Ackermann, Camera, DiffDrive, RangeBearing, Unicycle

    def constants(motion, meas=None):
        return model_constants(FilterSpec(particles=4, capacity=2, motion=motion, measurement=meas or RangeBearing()))

    assert [constants(m)["MOTION"] for m in (DiffDrive(), Unicycle(), Ackermann())] == [1, 2, 3]
    assert constants(DiffDrive(track_width=0.7))["TRACK_WIDTH"] == 0.7
    ack = constants(Ackermann(wheelbase=2.0, encoder_offset=0.5))
    assert (ack["WHEELBASE"], ack["ENC_OFFSET"]) == (2.0, 0.5) and "TRACK_WIDTH" not in ack
    cam = constants(DiffDrive(), Camera(fku=400.0))
    assert cam["MEASUREMENT"] == 2 and cam["FKU"] == 400.0 and cam["LD"] == 3 and "OX" not in cam
