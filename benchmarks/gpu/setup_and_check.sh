#!/usr/bin/env bash
# On the NVIDIA GPU machine (../shared/design/gpu.md), from the repository root with .wheels/ and .gl/ carried:
# install, find the NVIDIA OpenCL ICD and EGL, print the platform and renderer, run the conformance suites and
# time the OpenCL and OpenGL backends. Outputs under $OUT.
set -x
for f in .gl/*.deb; do dpkg -x $f / >/dev/null 2>&1; done; ldconfig
python3 -m pip install -q --no-index --find-links .wheels pyopencl moderngl mcap pydantic protobuf foxglove-schemas-protobuf mcap-protobuf-support 2>&1 | tail -2
python3 -m pip install -q --no-deps --no-build-isolation . 2>&1 | tail -2
ldconfig -p | grep -i opencl; ls /etc/OpenCL/vendors 2>&1; find / -xdev -name 'libnvidia-opencl*' 2>/dev/null | head -3
if [ ! -s /etc/OpenCL/vendors/nvidia.icd ]; then mkdir -p /etc/OpenCL/vendors; lib=$(find / -xdev -name 'libnvidia-opencl.so.1' 2>/dev/null | head -1); echo "${lib:-libnvidia-opencl.so.1}" > /etc/OpenCL/vendors/nvidia.icd; fi
nvidia-smi --query-gpu=name,driver_version --format=csv
python3 -c 'import pyopencl as cl; print([(p.name, [d.name for d in p.get_devices()]) for p in cl.get_platforms()])'
python3 -c 'import moderngl; c = moderngl.create_standalone_context(backend="egl", require=430); print(c.info["GL_RENDERER"], c.info["GL_VERSION"])' || { export __EGL_VENDOR_LIBRARY_FILENAMES=/usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json; python3 -c 'import moderngl; c = moderngl.create_standalone_context(backend="egl", require=430); print(c.info["GL_RENDERER"], c.info["GL_VERSION"])'; }
slamcore plugins | grep -A1 "^open"
slamcore conformance opencl | tail -8
slamcore conformance opengl | tail -8
slamcore bench --backends numpy,cpu_mp,opencl,opengl-compute --particles 4096 --steps 100 --repeats 3 --json "${OUT:-.}/side-by-side-gpu.json" | tee "${OUT:-.}/side-by-side-gpu.txt"
slamcore bench --backends opencl --particles 1024,4096,16384,65536,262144,1048576 --steps 100 --repeats 3 --json "${OUT:-.}/opencl-gpu.json" | tee "${OUT:-.}/opencl-gpu.txt"
slamcore bench --backends opengl --particles 4096,65536 --steps 100 --repeats 3 --json "${OUT:-.}/opengl-gpu.json" | tee "${OUT:-.}/opengl-gpu.txt"
