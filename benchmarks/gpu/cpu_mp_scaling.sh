#!/usr/bin/env bash
# On the GPU host after setup_and_check.sh (same machine, still warm): cpu_mp's scaling curve for 1, 2, 4, 8 and
# 16 workers at 4096 and 65536 particles, and the camera point world on every backend but numpy. Outputs under $OUT.
set -x
O="${OUT:-.}"
for w in 1 2 4 8 16; do
  slamcore bench --backends cpu_mp --particles 4096 --steps 100 --repeats 3 --set backends.options.cpu_mp.workers=$w --json "$O/cpu-mp-w$w-4096.json" | grep -E "^Total|^CPP" | sed "s/^/w=$w 4096 /"
  slamcore bench --backends cpu_mp --particles 65536 --steps 100 --repeats 1 --set backends.options.cpu_mp.workers=$w --json "$O/cpu-mp-w$w-65536.json" | grep -E "^Total|^CPP" | sed "s/^/w=$w 65536 /"
done | tee "$O/cpu-mp-scaling.txt"
slamcore bench --config configs/sim_camera_points.yaml --backends cpu_mp,opencl,opengl-compute --particles 4096 --steps 100 --repeats 1 --json "$O/camera-points-gpu.json" | tee "$O/camera-points-gpu.txt"
