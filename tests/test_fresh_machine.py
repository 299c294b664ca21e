"""A fresh machine of another CPU (issue 27, rule 8): an OpenCL runtime that lists a device but cannot compile for
it is skipped with its cause, a kernel that does not build is one line, and Intel's CPU runtime installed from
PyPI is found without an ICD file or LD_LIBRARY_PATH."""

import sys

import pytest
from fuzz import invoke

pytest.importorskip("pyopencl")
from slamcore_opencl import device as cldevice  # noqa: E402

# What PoCL 3.0 (LLVM 14) prints for an AMD Zen 5 CPU, as pyopencl raises it (seen on the development VM,
# 2026-12-24): the status name first, the cause inside the log, then the compiler's options.
POCL_ZEN5 = ("clBuildProgram failed: BUILD_PROGRAM_FAILURE - clBuildProgram failed: BUILD_PROGRAM_FAILURE - "
             "clBuildProgram failed: BUILD_PROGRAM_FAILURE\n\nBuild on <pyopencl.Device 'pthread-AMD EPYC' on "
             "'Portable Computing Language'>:\n\nerror: unknown target CPU 'generic'\nDevice pthread-AMD EPYC "
             "failed to build the program\n\n(options: -DM=64 -I /x/pyopencl/cl)")


def test_the_cause_of_a_failed_build_is_the_line_that_says_it():
    assert cldevice.build_failure(POCL_ZEN5) == "error: unknown target CPU 'generic'"
    assert cldevice.build_failure("") == "the build failed"


@pytest.fixture
def nothing_builds(monkeypatch):
    monkeypatch.setattr(cldevice, "builds", lambda label: "error: unknown target CPU 'generic'")


def test_a_runtime_that_cannot_compile_is_unavailable_with_its_cause(nothing_builds):
    if not cldevice.devices():
        pytest.skip("no OpenCL device listed here at all")
    a = cldevice.availability()
    assert not a.ok and "cannot build a kernel (error: unknown target CPU 'generic')" in a.reason
    assert "intel-opencl-rt" in a.reason  # what to install


def test_a_run_that_names_an_opencl_that_cannot_compile_is_one_line(nothing_builds):
    if not cldevice.devices():
        pytest.skip("no OpenCL device listed here at all")
    code, err = invoke(["run", "configs/sim.yaml", "--set", "backends.default=opencl", "--set", "steps=2"])
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert "opencl" in lines[0] and "unknown target CPU 'generic'" in lines[0]


def test_a_kernel_that_does_not_build_is_one_line_with_the_compilers_cause():
    import pyopencl as cl
    from slamcore_opencl.backend import OpenCLBackend

    from slamcore.errors import ConfigError

    if not cldevice.availability().ok:
        pytest.skip(cldevice.availability().reason)
    platform, dev = cldevice.choose()
    b = OpenCLBackend({})
    b.device_name = cldevice.label(platform, dev)
    with pytest.raises(ConfigError) as err:
        b._build(cl.Context([dev]), "__kernel void k(__global float *x) { x[0] = undeclared_name; }", ())
    line = str(err.value)
    assert "\n" not in line and "BUILD_PROGRAM_FAILURE" not in line and "undeclared_name" in line


def test_intels_runtime_from_pypi_is_named_to_the_icd_loader(tmp_path, monkeypatch):
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "libintelocl.so").write_bytes(b"")
    monkeypatch.setattr(sys, "prefix", str(tmp_path))
    monkeypatch.setenv("OCL_ICD_FILENAMES", "/opt/mine/libvendor.so")
    cldevice.register_pip_runtimes()
    cldevice.register_pip_runtimes()  # once only
    assert cldevice.os.environ["OCL_ICD_FILENAMES"] == f"/opt/mine/libvendor.so:{lib / 'libintelocl.so'}"
