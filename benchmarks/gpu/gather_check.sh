#!/usr/bin/env bash
# FB5's gather with each particle's rows shared among work-items (backends.options.opencl.gather_rows: 0, the
# default, against 1, one a particle) side by side on the NVIDIA machine, in one device call (about 5 minutes):
# the bench in chunks at 16 and 4096 particles, whole Victoria Park runs without run.mcap at 4096 (both) and 16384,
# and at 4096 with the default outputs (those two with GATHER_ALL=1; GATHER_BENCH=0 leaves the bench out). Walls and summaries to $OUT/gather.tgz.
#   OUT=DIR bash benchmarks/gpu/gather_check.sh
set -u
OUT="${OUT:-gpu-results}"; mkdir -p "$OUT"; R=$(mktemp -d)
. benchmarks/gpu/setup.sh
mkdir -p .gpudata/datasets && tar -xJf .gpudata/datasets.tar.xz -C .gpudata/datasets && export SLAMCORE_DATA="$PWD/.gpudata/datasets"
export MPLBACKEND=Agg
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee "$R/device.txt"
pack() { tar -czf "$OUT/gather.tgz" -C "$R" .; }
for g in $([ "${GATHER_BENCH:-1}" = 1 ] && echo 1 0); do
  timeout 60 python3 -m slamcore.cli bench --backends opencl --particles 16,4096 --steps 100 --repeats 3 --sync step \
    --set backends.options.opencl.gather_rows=$g --json "$R/bench-rows-$g.json" > "$R/bench-rows-$g.txt" 2>&1
  echo "bench gather_rows $g: rc $?" | tee -a "$R/times.txt"; pack
done
run() {  # label, timeout, args...
  local label=$1 cap=$2; shift 2; local start; start=$(date +%s%N)
  timeout "$cap" python3 -m slamcore.cli run configs/victoria_park.yaml -o "/tmp/$label" --set backends.default=opencl \
    --set backends.sync=step --no-progress "$@" > "$R/$label.out" 2> "$R/$label.err"
  local rc=$? wall=$(( ($(date +%s%N) - start) / 1000000 ))
  local run_s; run_s=$(python3 -c "import json; print(round(json.load(open('/tmp/$label/summary.json'))['wall_s'], 2))" 2>/dev/null)
  echo "$label: rc $rc, command ${wall} ms, run ${run_s} s" | tee -a "$R/times.txt"
  mkdir -p "$R/$label"; cp /tmp/$label/summary.json /tmp/$label/config.yaml "$R/$label/" 2>/dev/null; pack
}
run w4096-rows1 90 --set filter.particles=4096 --set output.sinks.mcap=false --set backends.options.opencl.gather_rows=1
run w4096 90 --set filter.particles=4096 --set output.sinks.mcap=false
if [ "${GATHER_ALL:-0}" = 1 ]; then  # the longer runs, where the device time allows
  run w16384 90 --set filter.particles=16384 --set output.sinks.mcap=false
  run w4096-default 90 --set filter.particles=4096
fi
grep -E "^(wall|device|host|FB5|chunks)" "$R"/bench-rows-*.txt 2>/dev/null | tee -a "$R/times.txt"; pack
