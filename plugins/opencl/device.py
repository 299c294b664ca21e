"""Finding an OpenCL device: what the machine has, which of its devices can build a kernel, and the one a config
asks for."""

from __future__ import annotations

import os
import sys
import warnings
from functools import cache
from pathlib import Path
from typing import Any

from slamcore import Availability, ConfigError

INSTALL_HINT = ("pip install intel-opencl-rt for a CPU device (Intel's runtime, which runs on Intel and AMD CPUs; "
                "in the test extra), or install a GPU driver's OpenCL ICD")
PROBE = "__kernel void probe(__global float *x) { x[get_global_id(0)] = sqrt(x[get_global_id(0)]) + 1.0f; }"


def register_pip_runtimes() -> None:
    """Name the CPU runtimes installed from PyPI into this environment to the ICD loader, before its first query.

    `intel-opencl-rt` puts `libintelocl.so` in the environment's `lib/`, but its ICD file names a path of the
    machine it was built on, so the loader would never find it; `OCL_ICD_FILENAMES` (read by the ocl-icd loader
    that pyopencl bundles, in addition to its vendor folder) names it. A path the user set already is kept."""
    for prefix in dict.fromkeys((sys.prefix, sys.base_prefix)):
        lib = Path(prefix) / "lib" / "libintelocl.so"
        names = [n for n in os.environ.get("OCL_ICD_FILENAMES", "").split(":") if n]
        if lib.is_file() and str(lib) not in names:
            os.environ["OCL_ICD_FILENAMES"] = ":".join([*names, str(lib)])


def devices() -> list[tuple[Any, Any]]:
    """Every (platform, device) pyopencl reports, or [] when there is no platform."""
    register_pip_runtimes()
    import pyopencl as cl

    try:
        platforms = cl.get_platforms()
    except cl.Error:
        return []
    found = []
    for p in platforms:
        try:
            found += [(p, d) for d in p.get_devices()]
        except cl.Error:  # a platform with no device of its own
            continue
    return found


def label(platform: Any, device: Any) -> str:
    return f"{platform.name.strip()}: {device.name.strip()}"


def build_failure(log: str) -> str:
    """The first line of a build log that says what went wrong (`error: unknown target CPU 'generic'`), not the
    status name `BUILD_PROGRAM_FAILURE` nor the compiler's options."""
    lines = [ln.strip() for ln in str(log).splitlines() if ln.strip()]
    for ln in lines:
        if "error" in ln.lower() and not ln.startswith("(options"):
            return ln[:200]
    return (lines[0] if lines else "the build failed")[:200]


@cache
def builds(device_label: str) -> str | None:
    """Why the device of that label cannot build a small kernel, or None when it can. One probe per device and
    process: a runtime that lists a device but cannot compile for it (PoCL 3.0 on AMD Zen 5 CPUs) is skipped."""
    import pyopencl as cl

    for p, d in devices():
        if label(p, d) != device_label:
            continue
        try:
            ctx = cl.Context([d])
            with warnings.catch_warnings():  # a runtime's remarks on the probe are not the user's business
                warnings.simplefilter("ignore")
                cl.Program(ctx, PROBE).build()
            return None
        except Exception as exc:  # any runtime's failure to build (cl.Error, RuntimeError) makes it unusable
            return build_failure(str(exc))
    return "not found"


def usable() -> tuple[list[tuple[Any, Any]], list[str]]:
    """The devices that build a kernel, and a reason for each that does not."""
    ok, refused = [], []
    for p, d in devices():
        why = builds(label(p, d))
        if why is None:
            ok.append((p, d))
        else:
            refused.append(f"'{label(p, d)}' cannot build a kernel ({why})")
    return ok, refused


def availability() -> Availability:
    try:
        import pyopencl  # noqa: F401
    except ImportError as exc:
        return Availability(False, f"pyopencl is not installed ({exc}); {INSTALL_HINT}")
    if not devices():
        return Availability(False, f"no OpenCL platform or device found; {INSTALL_HINT}")
    ok, refused = usable()
    if not ok:
        return Availability(False, f"no OpenCL device here can build a kernel: {'; '.join(refused)}; {INSTALL_HINT}")
    skipped = f" (skipped: {'; '.join(refused)})" if refused else ""
    return Availability(True, "; ".join(label(p, d) for p, d in ok) + skipped)


def choose(platform: str = "", device: str = "") -> tuple[Any, Any]:
    """The first device that builds a kernel and whose platform and device names contain the given substrings
    (case-insensitive); without them, the first GPU, else the first device."""
    import pyopencl as cl

    found = devices()
    if not found:
        raise ConfigError(f"backend opencl: no OpenCL platform or device found; {INSTALL_HINT}")
    match = [(p, d) for p, d in found if platform.lower() in p.name.lower() and device.lower() in d.name.lower()]
    if not match:
        names = ", ".join(f"'{label(p, d)}'" for p, d in found)
        raise ConfigError(f"backends.options.opencl: no device matches platform '{platform}' and device '{device}' "
                          f"(found {names})")
    good = [(p, d) for p, d in match if builds(label(p, d)) is None]
    if not good:
        why = "; ".join(f"'{label(p, d)}': {builds(label(p, d))}" for p, d in match)
        raise ConfigError(f"backend opencl: no matching OpenCL device can build a kernel ({why}); {INSTALL_HINT}")
    if not platform and not device:
        gpus = [(p, d) for p, d in good if d.type & cl.device_type.GPU]
        good = gpus or good
    return good[0]
