#!/usr/bin/env bash
# Issue 17, item 5: accuracy against particles on the OpenCL backend, on the GPU machine, as one sweep a call.
#   bash benchmarks/gpu/accuracy_sweep.sh vp|utias|sim  (carry .wheels and .gpudata: the datasets copied from
#   ../shared/datasets, which does not travel). Resumable: a second call on the warm machine skips the runs done.
set -uo pipefail
. benchmarks/gpu/setup.sh > /dev/null 2>&1
export SLAMCORE_DATA=$PWD/.gpudata/datasets
python3 -c 'import pyopencl as cl; print([d.name for p in cl.get_platforms() for d in p.get_devices()])'
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader
N=${PARTICLES:-100,1000,4096,16384}
case "$1" in
  vp) args=(configs/victoria_park.yaml --set source.path=$SLAMCORE_DATA/victoria-park --over 4.5) ;;
  sim) args=(configs/sim.yaml configs/sim_arena.yaml --metric ate_rmse_m --metric ate_se2_aligned_rmse_m
             --metric pose_nees_mean --metric pose_nees_median) ;;
  utias) args=(configs/utias.yaml --grid source.robot=1,2,3,4,5 --set source.path=$SLAMCORE_DATA/utias-mrclam/MRCLAM_Dataset6 --over 0.4) ;;
esac
timeout "${LIMIT:-560}" python3 -m slamcore.cli sweep "${args[@]}" --seeds ${SEEDS:-1-10} --grid filter.particles=$N \
  --set backends.default=opencl --jobs "${JOBS:-12}" --out runs/gpu-$1 | tail -30
# the rows of every finished run, also when the time limit cut the sweep short
mkdir -p "$OUT/gpu-$1" && cp runs/gpu-$1/sweep.* "$OUT/gpu-$1/" 2>/dev/null
find runs/gpu-$1 -name job.json | tar -czf "$OUT/gpu-$1/jobs.tar.gz" -T -; ls "$OUT/gpu-$1"
