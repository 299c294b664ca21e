#!/usr/bin/env bash
# Steps in chunks (backends.chunk) on the NVIDIA machine, in one device call of at most 9 minutes:
# 1. the chunk tests (tests/test_chunk.py, the pipelined lockstep) on the NVIDIA device, where pytest's wheels were
#    carried in .wheels;
# 2. exit codes and faulthandler traces of Victoria Park's first CHUNK_VP_STEPS (800) steps without run.mcap at
#    chunk 1 and 32, then the bench side by side (chunk 1, 32);
# 3. the occupancy grid on 1 thread and on 4 (benchmarks/grid_threads.py); where a chunked Victoria Park step's time goes: its first 3000 steps at 4096 particles with the default outputs
#    but run.mcap under cProfile (after matplotlib's font cache is made, a fresh machine's one-off);
# 4. while time is left, whole Victoria Park runs in chunks of 32 without run.mcap at 4096 and 16384 particles.
#   OUT=DIR bash benchmarks/gpu/chunk_check.sh
set -u
OUT="${OUT:-gpu-results}"
mkdir -p "$OUT"
T0=$(date +%s)
left() { echo $(( 540 - ($(date +%s) - T0) )); }
. benchmarks/gpu/setup.sh
ls .wheels/pytest-*.whl >/dev/null 2>&1 && python3 -m pip install -q --no-index --find-links .wheels pytest 2>&1 | tail -2
mkdir -p .gpudata/datasets && tar -xJf .gpudata/datasets.tar.xz -C .gpudata/datasets && export SLAMCORE_DATA="$PWD/.gpudata/datasets"
export MPLBACKEND=Agg CI=true
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee "$OUT/device.txt"
python3 -c 'from slamcore_opencl.device import choose, label; print(label(*choose()))' 2>&1 | tee -a "$OUT/device.txt"
if python3 -c 'import pytest' 2>/dev/null; then
  timeout 170 python3 -X faulthandler -m pytest -x -q -p no:cacheprovider tests/test_chunk.py \
    tests/test_pipelined_lockstep.py > "$OUT/pytest.txt" 2>&1
  echo "pytest: rc $?" | tee -a "$OUT/rc.txt"
fi
for c in 1 32; do
  start=$(date +%s%N)
  timeout 90 python3 -X faulthandler -m slamcore.cli run configs/victoria_park.yaml -o "/tmp/vp-$c" --set filter.particles=4096 \
    --set backends.default=opencl --set backends.sync=step --set "steps=${CHUNK_VP_STEPS:-800}" --set backends.chunk=$c \
    --set output.sinks.mcap=false --no-progress > "$OUT/vp-$c.out" 2> "$OUT/vp-$c.err"
  echo "vp chunk $c: rc $? in $(( ($(date +%s%N) - start) / 1000000 )) ms" | tee -a "$OUT/rc.txt"
  cp "/tmp/vp-$c/summary.json" "$OUT/vp-$c-summary.json" 2>/dev/null
done
for c in 1 32; do
  timeout 80 python3 -X faulthandler -m slamcore.cli bench --backends opencl --particles 16,4096 --steps 100 --repeats 3 \
    --sync step --set backends.chunk=$c --json "$OUT/bench-$c.json" > "$OUT/bench-$c.txt" 2>&1
  echo "bench chunk $c: rc $?" | tee -a "$OUT/rc.txt"
done
timeout 60 python3 benchmarks/grid_threads.py --steps 3000 --repeats 2 --json "$OUT/grid-threads.json" > "$OUT/grid-threads.txt" 2>&1
echo "grid threads: rc $?" | tee -a "$OUT/rc.txt"
start=$(date +%s%N); python3 -c 'import matplotlib.pyplot as plt; f = plt.figure(); f.text(0, 0, "x"); f.savefig("/tmp/x.png")'
echo "matplotlib's first figure: $(( ($(date +%s%N) - start) / 1000000 )) ms" | tee -a "$OUT/rc.txt"
rm -rf /tmp/prof-out
timeout 100 python3 -m cProfile -o /tmp/vp-chunk.prof -m slamcore.cli run configs/victoria_park.yaml -o /tmp/prof-out \
  --set filter.particles=4096 --set backends.default=opencl --set backends.sync=step --set backends.chunk=32 \
  --set output.sinks.mcap=false --set steps=3000 --no-progress > "$OUT/vp-profile.txt" 2>&1
echo "profile: rc $?" | tee -a "$OUT/rc.txt"
python3 -c "import pstats, sys; p = pstats.Stats('/tmp/vp-chunk.prof', stream=sys.stdout)
p.sort_stats('tottime').print_stats(40); p.sort_stats('cumtime').print_stats(70)" >> "$OUT/vp-profile.txt" 2>&1
for m in 4096 16384; do
  cap=$(( $(left) - 5 )); [ "$cap" -gt 100 ] && cap=100
  [ "$cap" -lt 30 ] && { echo "whole vp $m: skipped, ${cap} s left" | tee -a "$OUT/rc.txt"; continue; }
  start=$(date +%s%N)
  timeout "$cap" python3 -X faulthandler -m slamcore.cli run configs/victoria_park.yaml -o "/tmp/whole-$m" \
    --set filter.particles=$m --set backends.default=opencl --set backends.sync=step --set backends.chunk=32 \
    --set output.sinks.mcap=false --no-progress > "$OUT/whole-$m.out" 2> "$OUT/whole-$m.err"
  echo "whole vp $m chunk 32: rc $? in $(( ($(date +%s%N) - start) / 1000000 )) ms" | tee -a "$OUT/rc.txt"
  cp "/tmp/whole-$m/summary.json" "$OUT/whole-$m-summary.json" 2>/dev/null
done
