#!/usr/bin/env bash
# Sourced by the GPU machine's scripts (setup.sh, refactor_ab.sh): the GL loader libraries from the carried .gl/,
# NVIDIA's OpenCL library named to the ICD loader, and EGL pointed at the NVIDIA vendor file when the default
# finds no device (../shared/design/gpu.md).
for f in .gl/*.deb; do dpkg -x "$f" / >/dev/null 2>&1; done; ldconfig
if [ ! -s /etc/OpenCL/vendors/nvidia.icd ]; then
  mkdir -p /etc/OpenCL/vendors
  lib=$(find / -xdev -name 'libnvidia-opencl.so.1' 2>/dev/null | head -1)
  echo "${lib:-libnvidia-opencl.so.1}" > /etc/OpenCL/vendors/nvidia.icd
fi
python3 -c 'import moderngl; moderngl.create_standalone_context(backend="egl")' 2>/dev/null ||
  export __EGL_VENDOR_LIBRARY_FILENAMES=/usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json
