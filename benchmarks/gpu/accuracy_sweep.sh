#!/usr/bin/env bash
# Issue 17, items 4-5: accuracy against particles on the OpenCL backend, on the GPU machine, in one call.
#   bash benchmarks/gpu/accuracy_sweep.sh KIND...   KIND: vp | utias | sim (several run side by side)
# Carry .wheels and .gpudata (datasets.tar.xz: `tar -cJf .gpudata/datasets.tar.xz -C ../shared/datasets
# utias-mrclam/MRCLAM_Dataset6 victoria-park`, unpacked here; ../shared/datasets does not travel). Environment:
# PARTICLES_<kind>, SEEDS_<kind> and JOBS_<kind> per kind (else PARTICLES, SEEDS, JOBS), LIMIT (seconds for the
# whole call). Resumable: a second call on the warm machine skips the runs done. Each kind's rows, tables, log and
# runs' job.json/summary.json come back as $OUT/gpu-<kind>.tar.gz, also when the time limit cut its sweep short.
set -uo pipefail
# SETUP=no: a dry run on this checkout's own install (PoCL), to check the script before the GPU machine comes
[ "${SETUP:-yes}" = no ] || . benchmarks/gpu/setup.sh > /dev/null 2>&1
export SLAMCORE_DATA=$PWD/.gpudata/datasets OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
[ -d "$SLAMCORE_DATA" ] || { mkdir -p "$SLAMCORE_DATA" && tar -xJf .gpudata/datasets.tar.xz -C "$SLAMCORE_DATA"; }
python3 -c 'import pyopencl as cl; print([d.name for p in cl.get_platforms() for d in p.get_devices()])'
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader
sweep() {
  local kind=$1 args
  case "$kind" in
    vp) args=(configs/victoria_park.yaml --set source.path=$SLAMCORE_DATA/victoria-park --over 4.5) ;;
    sim) args=(configs/sim.yaml configs/sim_arena.yaml --metric pose_nees_mean --metric pose_nees_median) ;;
    utias) args=(configs/utias.yaml --grid source.robot=1,2,3,4,5
                 --set source.path=$SLAMCORE_DATA/utias-mrclam/MRCLAM_Dataset6 --over 0.4) ;;
    *) echo "unknown kind $kind (vp, utias, sim)"; return 2 ;;
  esac
  local n=PARTICLES_$kind s=SEEDS_$kind j=JOBS_$kind
  timeout "${LIMIT:-560}" python3 -m slamcore.cli sweep --metric ate_se2_aligned_rmse_m --metric ate_rmse_m \
    --metric wall_s --metric max_jump_m --metric resamples "${args[@]}" --seeds "${!s:-${SEEDS:-1-10}}" \
    --grid filter.particles="${!n:-${PARTICLES:-100,1000,4096,16384}}" --set backends.default=opencl --jobs "${!j:-${JOBS:-12}}" --out runs/gpu-$kind > runs/gpu-$kind.log 2>&1
  # one file a kind: the device returns at most 8 files
  { ls runs/gpu-$kind/sweep.* runs/gpu-$kind.log; find runs/gpu-$kind -name job.json -o -name summary.json; } 2>/dev/null |
    tar -czf "$OUT/gpu-$kind.tar.gz" -T -
}
mkdir -p runs
for kind in "$@"; do sweep "$kind" & done
wait
for kind in "$@"; do echo "== $kind"; tail -8 runs/gpu-$kind.log | cut -c1-400; done
