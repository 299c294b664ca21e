#!/usr/bin/env bash
# FB5 as one work-group's launch against its eight multi-group launches (backends.options.opencl.fb5_one_group:
# its default, 16 384, against 0), OpenCL, backends.sync: step, on the GPU machine in one call (../shared/design/gpu.md):
#   bash benchmarks/gpu/fb5_one_group.sh        (FB5_SIZES="1024,4096,16384" by default)
# `slamcore bench` tables and records under $OUT: the wall, the kernels' time and FB5's device time a step.
set -u
OUT="${OUT:-gpu-results}"
mkdir -p "$OUT"
[ "${FB5_NO_SETUP:-0}" = 1 ] || . benchmarks/gpu/setup.sh
{ nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv 2>&1; echo "cores: $(nproc)"; } | tee "$OUT/device.txt"
for g in 16384 0; do
  python3 -m slamcore.cli bench --backends opencl --particles "${FB5_SIZES:-1024,4096,16384}" --steps 100 --repeats 3 \
    --sync step --set "backends.options.opencl.fb5_one_group=$g" --json "$OUT/fb5-one-group-$g.json" 2>&1 \
    | tee "$OUT/fb5-one-group-$g.txt"
done
