#!/usr/bin/env bash
# Where a Victoria Park step's time goes on the GPU machine, in one device call: the first STEPS steps (default 800)
# at 4096 particles on OpenCL under cProfile, pipelined (backends.sync: step) and synchronised per block (whose
# per-block times locate the device's share), each capped at CAP seconds. Carry .wheels, .gl and .gpudata.
# SYNCS names the modes (default "step block"); OUTPUTS=1 writes the default outputs (-o), run.mcap's writer
# included; T names the report (default $OUT/vp-profile.txt).
#   bash benchmarks/gpu/vp_profile.sh        -> $OUT/vp-profile.txt
set -u
OUT="${OUT:-gpu-results}"; mkdir -p "$OUT"
[ "${NO_SETUP:-0}" = 1 ] || . benchmarks/gpu/setup.sh > /dev/null 2>&1
if [ -s .gpudata/datasets.tar.xz ]; then
  mkdir -p .gpudata/datasets && tar -xJf .gpudata/datasets.tar.xz -C .gpudata/datasets
  export SLAMCORE_DATA="$PWD/.gpudata/datasets"
fi
T="${T:-$OUT/vp-profile.txt}"
for sync in ${SYNCS:-step block}; do
  echo "== sync: $sync, ${STEPS:-800} steps, outputs: ${OUTPUTS:-0}" >> "$T"
  rm -rf /tmp/vp-profile-out
  timeout "${CAP:-100}" python3 -m cProfile -o "/tmp/vp-$sync.prof" -m slamcore.cli run configs/victoria_park.yaml \
    --set "filter.particles=${PARTICLES:-4096}" --set backends.default=opencl --set "backends.sync=$sync" \
    --set "steps=${STEPS:-800}" $([ "${OUTPUTS:-0}" = 1 ] && echo "-o /tmp/vp-profile-out") >> "$T" 2>&1
  python3 -c "import pstats, sys; p = pstats.Stats('/tmp/vp-$sync.prof', stream=sys.stdout)
p.sort_stats('tottime').print_stats(22); p.sort_stats('cumtime').print_stats(30)" >> "$T" 2>&1
done
