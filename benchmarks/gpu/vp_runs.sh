#!/usr/bin/env bash
# Sourced by outside_loop.sh and gather_check.sh (with OUT, R and TGZ set): installs the wheels, unpacks the
# datasets, prints the device into $R/device.txt, and defines
#   pack                      everything under $R into $OUT/$TGZ (run.mcap, trajectories, images left behind)
#   run LABEL CAP ARGS...     slamcore run of Victoria Park on OpenCL (sync: step) into /tmp/LABEL, capped at CAP s;
#                             its exit code, the command's and the run's wall (summary.json) to $R/times.txt
. benchmarks/gpu/setup.sh
mkdir -p .gpudata/datasets && tar -xJf .gpudata/datasets.tar.xz -C .gpudata/datasets && export SLAMCORE_DATA="$PWD/.gpudata/datasets"
export MPLBACKEND=Agg
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee "$R/device.txt"
pack() { tar -czf "$OUT/$TGZ" --exclude '*.mcap' --exclude '*.tum' --exclude '*.pgm' --exclude '*.png' -C "$R" .; }
run() {
  local label=$1 cap=$2; shift 2; local start; start=$(date +%s%N)
  timeout "$cap" python3 -m slamcore.cli run configs/victoria_park.yaml -o "/tmp/$label" --set backends.default=opencl \
    --set backends.sync=step --no-progress "$@" > "$R/$label.out" 2> "$R/$label.err"
  local rc=$? wall=$(( ($(date +%s%N) - start) / 1000000 ))
  local run_s; run_s=$(python3 -c "import json; print(round(json.load(open('/tmp/$label/summary.json'))['wall_s'], 2))" 2>/dev/null)
  echo "$label: rc $rc, command ${wall} ms, run ${run_s} s" | tee -a "$R/times.txt"
  mkdir -p "$R/$label"; cp /tmp/$label/summary.json /tmp/$label/config.yaml "$R/$label/" 2>/dev/null; pack
}
