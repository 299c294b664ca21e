"""The device math both APIs run exists once (slamcore/device/*.h), and conformance guards it: an error put into
a shared body (FB1's motion, FB5's ancestors' search) makes OpenCL and both OpenGL modes fail conformance on the
block that uses it, and only there."""

import re
import shutil

import pytest

from conftest import ROOT
from slamcore import device
from slamcore.conformance import make_cases, run_suite

SHARED_FUNCTIONS = ("philox", "to_uniform", "box_muller", "normals", "wrap", "displacement", "predict_particle",
                    "inv_sym2", "loglik2", "quad23", "load_lm", "load_lm_point", "store_lm", "quad_lm",
                    "meas_jacobians", "meas_innovation", "meas_sees", "meas_initialize", "predicted", "assoc_ml",
                    "assoc_known", "propose_particle", "obs_log_weight", "ekf_update", "settle_exist",
                    "estimate_particle", "initialize_particle",
                    # FB5 (resample.h)
                    "kahan", "kahan_add", "weight_terms", "log_sum_exp", "neff_of", "quantise", "uniform_bits",
                    "scale_uniform", "position", "upper_bound", "draw_ancestor", "split_weight", "residual_ancestor",
                    "pose_terms", "strided_weight_sums", "GROUP_MAX", "GROUP_SUMS", "GROUP_SCAN")
#: the measurement models' interface, defined by each model's branch (slamcore/models/*.h, spliced into measure.h)
MODEL_FUNCTIONS = ("meas_jacobians", "meas_innovation", "meas_sees", "meas_initialize")
MODEL_SOURCES = sorted((ROOT / "slamcore" / "models").glob("*.h"))
KERNEL_FILES = [*(ROOT / "plugins" / "opencl" / "kernels").glob("*.cl"),
                *(ROOT / "plugins" / "opengl" / "shaders").rglob("*.glsl")]


def _defines(text: str, name: str) -> bool:
    function = rf"^\s*(?:FN\s+|inline\s+)?(?!return\b|else\b)[A-Za-z_]\w*\s+{name}\s*\("
    return re.search(rf"{function}|^\s*#define\s+{name}\(", text, re.M) is not None


@pytest.mark.parametrize("name", SHARED_FUNCTIONS)
def test_a_shared_function_is_defined_once_in_the_core_and_nowhere_else(name):
    where = [f.name for f in device.SOURCES.glob("*.h") if _defines(f.read_text(), name)]
    if name in MODEL_FUNCTIONS:  # once in each built-in measurement model's branch, never in the shared sources
        assert where == [] and [f.name for f in MODEL_SOURCES if _defines(f.read_text(), name)] == [
            "camera.h", "range_bearing.h"]
    else:
        assert len(where) == 1, where
    again = [str(f.relative_to(ROOT)) for f in KERNEL_FILES if _defines(f.read_text(), name)]
    assert again == []


def _broken(tmp_path, monkeypatch, header: str, right: str, wrong: str) -> None:
    """The shared sources with one error in `header`: `right` replaced by `wrong`."""
    for f in device.SOURCES.glob("*.h"):
        shutil.copy(f, tmp_path / f.name)
    body = (tmp_path / header).read_text()
    assert body.count(right) == 1
    (tmp_path / header).write_text(body.replace(right, wrong))
    monkeypatch.setattr(device, "SOURCES", tmp_path)
    from slamcore_opencl import backend as opencl

    monkeypatch.setattr(opencl, "_PROGRAMS", {})  # build from the broken sources, not the process's cache


@pytest.fixture
def broken_motion(tmp_path, monkeypatch):
    """FB1's body with R's yy entry scaled by 1.5."""
    _broken(tmp_path, monkeypatch, "motion.h", "o.R[4] = R11;", "o.R[4] = 1.5f * R11;")


@pytest.fixture
def broken_search(tmp_path, monkeypatch):
    """FB5's ancestors' search one index too far: every resampling scheme of every backend reads it."""
    _broken(tmp_path, monkeypatch, "resample.h", "return min(lo, M - 1);", "return min(lo + 1, M - 1);")


@pytest.mark.parametrize("backend, options", [("opencl", {}), ("opengl", {"mode": "compute"}),
                                              ("opengl", {"mode": "fragment"})])
def test_an_error_in_a_shared_body_fails_conformance_on_both_apis(broken_motion, backend, options):
    results = {r.block: r for r in run_suite(backend, options=options, cases=make_cases(0, particles=16))}
    assert not results["FB1"].passed
    assert any("pose_cov differs" in f for f in results["FB1"].failures)
    assert all(r.passed for b, r in results.items() if b != "FB1"), [r.failures[:1] for r in results.values()]


@pytest.mark.parametrize("backend, options", [("opencl", {}), ("opengl", {"mode": "compute"}),
                                              ("opengl", {"mode": "fragment"})])
def test_an_error_in_fb5s_shared_body_fails_conformance_on_every_backend(broken_search, backend, options):
    results = {r.block: r for r in run_suite(backend, options=options, cases=make_cases(0, particles=16))}
    assert not results["FB5"].passed
    assert any("ancestor" in f for f in results["FB5"].failures), results["FB5"].failures[:3]
    assert all(r.passed for b, r in results.items() if b != "FB5"), [r.failures[:1] for r in results.values()]
