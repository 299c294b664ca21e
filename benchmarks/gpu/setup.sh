#!/usr/bin/env bash
# Source it on the NVIDIA GPU machine (../shared/design/gpu.md), from the repository root with .wheels/ and .gl/
# carried: installs slamcore and its wheels and makes the NVIDIA driver's OpenCL and EGL reachable (driver.sh).
# Then: python3 benchmarks/gpu.py --out "$OUT".
python3 -m pip install -q --no-index --find-links .wheels pyopencl moderngl mcap pydantic protobuf foxglove-schemas-protobuf mcap-protobuf-support 2>&1 | tail -2
python3 -c 'import matplotlib' 2>/dev/null || python3 -m pip install -q --no-index --find-links .wheels matplotlib 2>&1 | tail -2
python3 -m pip install -q --no-deps --no-build-isolation . 2>&1 | tail -2
. benchmarks/gpu/driver.sh
