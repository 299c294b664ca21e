#!/usr/bin/env bash
# Source it on the NVIDIA GPU machine (../shared/design/gpu.md), from the repository root with .wheels/ and .gl/
# carried: installs slamcore and its wheels, names NVIDIA's OpenCL library to the ICD loader and points EGL at the
# NVIDIA vendor file when the default finds no device. Then: python3 benchmarks/gpu.py --out "$OUT".
for f in .gl/*.deb; do dpkg -x "$f" / >/dev/null 2>&1; done; ldconfig
python3 -m pip install -q --no-index --find-links .wheels pyopencl moderngl mcap pydantic protobuf foxglove-schemas-protobuf mcap-protobuf-support 2>&1 | tail -2
python3 -m pip install -q --no-deps --no-build-isolation . 2>&1 | tail -2
if [ ! -s /etc/OpenCL/vendors/nvidia.icd ]; then
  mkdir -p /etc/OpenCL/vendors
  lib=$(find / -xdev -name 'libnvidia-opencl.so.1' 2>/dev/null | head -1)
  echo "${lib:-libnvidia-opencl.so.1}" > /etc/OpenCL/vendors/nvidia.icd
fi
python3 -c 'import moderngl; moderngl.create_standalone_context(backend="egl")' 2>/dev/null ||
  export __EGL_VENDOR_LIBRARY_FILENAMES=/usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json
