"""Finding an OpenCL device: what the machine has, and the one a config asks for."""

from __future__ import annotations

from typing import Any

from slamcore import Availability, ConfigError

INSTALL_HINT = "pip install pyopencl (and pocl-binary-distribution for a CPU device)"


def devices() -> list[tuple[Any, Any]]:
    """Every (platform, device) pyopencl reports, or [] when there is no platform."""
    import pyopencl as cl

    try:
        platforms = cl.get_platforms()
    except cl.Error:
        return []
    return [(p, d) for p in platforms for d in p.get_devices()]


def availability() -> Availability:
    try:
        import pyopencl  # noqa: F401
    except ImportError as exc:
        return Availability(False, f"pyopencl is not installed ({exc}); {INSTALL_HINT}")
    found = devices()
    if not found:
        return Availability(False, f"no OpenCL platform or device found; {INSTALL_HINT}, or install a GPU driver's "
                                   "OpenCL ICD")
    return Availability(True, "; ".join(f"{p.name.strip()}: {d.name.strip()}" for p, d in found))


def choose(platform: str = "", device: str = "") -> tuple[Any, Any]:
    """The first device whose platform and device names contain the given substrings (case-insensitive); without
    them, the first GPU, else the first device."""
    import pyopencl as cl

    found = devices()
    if not found:
        raise ConfigError(f"backend opencl: no OpenCL platform or device found; {INSTALL_HINT}")
    match = [(p, d) for p, d in found if platform.lower() in p.name.lower() and device.lower() in d.name.lower()]
    if not match:
        names = ", ".join(f"'{p.name.strip()}: {d.name.strip()}'" for p, d in found)
        raise ConfigError(f"backends.options.opencl: no device matches platform '{platform}' and device '{device}' "
                          f"(found {names})")
    if not platform and not device:
        gpus = [(p, d) for p, d in match if d.type & cl.device_type.GPU]
        match = gpus or match
    return match[0]
