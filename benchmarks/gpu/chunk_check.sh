#!/usr/bin/env bash
# Steps in chunks (backends.chunk) on the NVIDIA machine, in one device call: exit codes and faulthandler traces of
# Victoria Park runs without run.mcap at chunk 1 and the default, then the bench side by side (chunk 1, default).
#   OUT=DIR bash benchmarks/gpu/chunk_check.sh        (CHUNK_VP_STEPS: the log's first steps, default 800)
set -u
OUT="${OUT:-gpu-results}"
mkdir -p "$OUT"
. benchmarks/gpu/setup.sh
mkdir -p .gpudata/datasets && tar -xJf .gpudata/datasets.tar.xz -C .gpudata/datasets && export SLAMCORE_DATA="$PWD/.gpudata/datasets"
export MPLBACKEND=Agg
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee "$OUT/device.txt"
for c in 1 32; do
  start=$(date +%s%N)
  timeout 120 python3 -X faulthandler -m slamcore.cli run configs/victoria_park.yaml -o "/tmp/vp-$c" --set filter.particles=4096 \
    --set backends.default=opencl --set backends.sync=step --set "steps=${CHUNK_VP_STEPS:-800}" --set backends.chunk=$c \
    --set output.sinks.mcap=false --no-progress > "$OUT/vp-$c.out" 2> "$OUT/vp-$c.err"
  echo "vp chunk $c: rc $? in $(( ($(date +%s%N) - start) / 1000000 )) ms" | tee -a "$OUT/rc.txt"
  cp "/tmp/vp-$c/summary.json" "$OUT/vp-$c-summary.json" 2>/dev/null
done
for c in 1 32; do
  timeout 100 python3 -X faulthandler -m slamcore.cli bench --backends opencl --particles 16,4096 --steps 100 --repeats 2 \
    --sync step --set backends.chunk=$c --json "$OUT/bench-$c.json" > "$OUT/bench-$c.txt" 2>&1
  echo "bench chunk $c: rc $?" | tee -a "$OUT/rc.txt"
done
