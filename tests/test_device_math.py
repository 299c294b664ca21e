"""The device math both APIs run exists once (slamcore/device/*.h), and conformance guards it: an error put into
a shared body makes OpenCL and both OpenGL modes fail conformance on the block that uses it, and only there."""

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
                    "estimate_particle", "initialize_particle")
#: the measurement models' interface, defined by each model's branch (slamcore/models/*.h, spliced into measure.h)
MODEL_FUNCTIONS = ("meas_jacobians", "meas_innovation", "meas_sees", "meas_initialize")
MODEL_SOURCES = sorted((ROOT / "slamcore" / "models").glob("*.h"))
KERNEL_FILES = [*(ROOT / "plugins" / "opencl" / "kernels").glob("*.cl"),
                *(ROOT / "plugins" / "opengl" / "shaders").rglob("*.glsl")]


def _defines(text: str, name: str) -> bool:
    return re.search(rf"^\s*(?:FN\s+|inline\s+)?(?!return\b)[A-Za-z_]\w*\s+{name}\s*\(", text, re.M) is not None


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


@pytest.fixture
def broken_motion(tmp_path, monkeypatch):
    """The shared sources with one error in FB1's body: R's yy entry scaled by 1.5."""
    for f in device.SOURCES.glob("*.h"):
        shutil.copy(f, tmp_path / f.name)
    body = (tmp_path / "motion.h").read_text()
    assert "o.R[4] = R11;" in body
    (tmp_path / "motion.h").write_text(body.replace("o.R[4] = R11;", "o.R[4] = 1.5f * R11;"))
    monkeypatch.setattr(device, "SOURCES", tmp_path)
    from slamcore_opencl import backend as opencl

    monkeypatch.setattr(opencl, "_PROGRAMS", {})  # build from the broken sources, not the process's cache


@pytest.mark.parametrize("backend, options", [("opencl", {}), ("opengl", {"mode": "compute"}),
                                              ("opengl", {"mode": "fragment"})])
def test_an_error_in_a_shared_body_fails_conformance_on_both_apis(broken_motion, backend, options):
    results = {r.block: r for r in run_suite(backend, options=options, cases=make_cases(0, particles=16))}
    assert not results["FB1"].passed
    assert any("pose_cov differs" in f for f in results["FB1"].failures)
    assert all(r.passed for b, r in results.items() if b != "FB1"), [r.failures[:1] for r in results.values()]
