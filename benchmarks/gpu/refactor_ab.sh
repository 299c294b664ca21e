#!/usr/bin/env bash
# On the NVIDIA GPU machine, from the repository root with .wheels/, .gl/ and ab_before/ (a `git archive` of the
# commit before a change) carried: installs both trees apart (/tmp/slamcore-before, /tmp/slamcore-after), names
# the GPU, checks both trees' backends there, and times them side by side with benchmarks/ab_commits.py.
#   bash benchmarks/gpu/refactor_ab.sh ROUNDS BACKENDS PARTICLES
set -uo pipefail
rounds=${1:-3}; backends=${2:-numpy,opencl,opengl-compute}; particles=${3:-1024,4096}
python3 -m pip install -q --no-index --find-links .wheels pyopencl moderngl mcap pydantic protobuf \
  foxglove-schemas-protobuf mcap-protobuf-support 2>&1 | tail -2
for side in before after; do
  tree=$([ "$side" = before ] && echo ./ab_before || echo .)
  python3 -m pip install -q --no-deps --no-build-isolation --target "/tmp/slamcore-$side" "$tree" 2>&1 | tail -2
done
. benchmarks/gpu/driver.sh
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader
for side in before after; do
  (cd /tmp && PYTHONPATH="/tmp/slamcore-$side" python3 -m slamcore.cli plugins | grep -E "backend (opencl|opengl)")
done
PYTHONPATH="/tmp/slamcore-after" python3 -m slamcore.cli conformance opencl | tail -7
python3 benchmarks/ab_commits.py --rounds "$rounds" --backends "$backends" --particles "$particles" \
  --before "env PYTHONPATH=/tmp/slamcore-before python3 -m slamcore.cli" \
  --after "env PYTHONPATH=/tmp/slamcore-after python3 -m slamcore.cli" --out "$OUT/refactor-ab-gpu.json" \
  | tee "$OUT/refactor-ab-gpu.txt"
