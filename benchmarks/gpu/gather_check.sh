#!/usr/bin/env bash
# FB5's gather with each particle's rows shared among work-items (backends.options.opencl.gather_rows: 0, the
# default, against 1, one a particle) side by side on the NVIDIA machine, in one device call (about 5 minutes):
# the bench in chunks at 16 and 4096 particles, whole Victoria Park runs without run.mcap at 4096 (both) and 16384,
# and at 4096 with the default outputs (those two with GATHER_ALL=1; GATHER_BENCH=0 leaves the bench out). Walls and summaries to $OUT/gather.tgz.
#   OUT=DIR bash benchmarks/gpu/gather_check.sh
set -u
OUT="${OUT:-gpu-results}"; mkdir -p "$OUT"; R=$(mktemp -d)
TGZ=gather.tgz; . benchmarks/gpu/vp_runs.sh  # pack, run
for g in $([ "${GATHER_BENCH:-1}" = 1 ] && echo 1 0); do
  timeout 60 python3 -m slamcore.cli bench --backends opencl --particles 16,4096 --steps 100 --repeats 3 --sync step \
    --set backends.options.opencl.gather_rows=$g --json "$R/bench-rows-$g.json" > "$R/bench-rows-$g.txt" 2>&1
  echo "bench gather_rows $g: rc $?" | tee -a "$R/times.txt"; pack
done
run w4096-rows1 90 --set filter.particles=4096 --set output.sinks.mcap=false --set backends.options.opencl.gather_rows=1
run w4096 90 --set filter.particles=4096 --set output.sinks.mcap=false
if [ "${GATHER_ALL:-0}" = 1 ]; then  # the longer runs, where the device time allows
  run w16384 90 --set filter.particles=16384 --set output.sinks.mcap=false
  run w4096-default 90 --set filter.particles=4096
fi
grep -E "^(wall|device|host|FB5|chunks)" "$R"/bench-rows-*.txt 2>/dev/null | tee -a "$R/times.txt"; pack
