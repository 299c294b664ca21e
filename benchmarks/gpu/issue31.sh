#!/usr/bin/env bash
# Issue 31's GPU figures in one device call (at most 9 minutes), from the repository root on the NVIDIA machine
# with .wheels/, .gl/ and .gpudata/datasets.tar.xz carried (../shared/design/gpu.md):
#   bash benchmarks/gpu/issue31.sh
# installs the wheels, prints the device, then runs, each part saved under $OUT as it ends:
# - sim-step: the pipelined step (backends.sync: step) at 4096 and 2^20 particles (ISSUE31_SIZES, one size on
#   every backend at a time) on OpenCL, GL compute and the fragment pipeline: wall, the kernels' own time, the
#   host's time a step and FB5's bandwidth beside the card's copy rate;
# - sim-chunk, where ISSUE31_CHUNK names a chunk: OpenCL's steps in chunks (backends.chunk) at ISSUE31_CHUNK_SIZES
#   (16,4096), beside sim-step's one call a step on the same machine; the whole Victoria Park runs are then made
#   again in chunks without run.mcap (gpu.py --vp-chunk);
# - end-fetch, where ISSUE31_END names a particle count: the end of a run's read, as now against the whole set;
# - vp-run: whole Victoria Park runs as users run them (the default outputs) at 4096 and 16 384 on OpenCL;
# - where ISSUE31_BASE names a folder of an earlier commit's packages (slamcore, slamcore_opencl, ...: what
#   PYTHONPATH needs), first that commit against this one on this machine: benchmarks/ab_commits.py's alternated
#   benches (`--sync step`, wall) and benchmarks/host_split.py's layers on each side; with ISSUE31_VP_BASE (particle
#   counts), that commit's whole Victoria Park runs too, last;
# - vp-profile, where ISSUE31_VP_PROFILE names a step count: those first steps of Victoria Park with the default
#   outputs under cProfile (benchmarks/gpu/vp_profile.sh), before the whole runs.
# Everything comes back as one tarball, $OUT/issue31.tgz (the device returns at most 8 files), packed again after
# each part, so that a call cut off at its limit still returns the parts done; each part has its own time cap
# (ISSUE31_CAP_SMALL, _LARGE, _END, _VP; seconds). A rehearsal on a
# machine without the GPU, in a virtual environment that has slamcore: ISSUE31_NO_SETUP=1 with small sizes
# (ISSUE31_SIZES, ISSUE31_VP, ISSUE31_VP_STEPS).
set -u
OUT="${OUT:-gpu-results}"
W=$(mktemp -d)
R="$W/issue31"
mkdir -p "$R" "$OUT"
# the runs' own folders keep their summaries and configs; their logs and trajectories (run.mcap is large) stay behind
pack() { tar -czf "$OUT/issue31.tgz" --exclude '*.mcap' --exclude '*.tum' --exclude '*.pgm' -C "$W" issue31; }
[ "${ISSUE31_NO_SETUP:-0}" = 1 ] || . benchmarks/gpu/setup.sh
if [ -s .gpudata/datasets.tar.xz ]; then
  mkdir -p .gpudata/datasets && tar -xJf .gpudata/datasets.tar.xz -C .gpudata/datasets
  export SLAMCORE_DATA="$PWD/.gpudata/datasets"
fi
{ nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv 2>&1; echo "cores: $(nproc)"
  python3 -c 'from slamcore_opencl.device import devices, label; print([label(p, d) for p, d in devices()])'
  python3 -c 'import moderngl; c = moderngl.create_standalone_context(backend="egl"); print(c.info["GL_RENDERER"])'
} 2>&1 | tee "$R/device.txt"
pack
if [ -n "${ISSUE31_BASE:-}" ]; then  # before against after on this machine: the base's packages on PYTHONPATH
  base="$PWD/$ISSUE31_BASE"
  timeout "${ISSUE31_CAP_AB:-200}" python3 benchmarks/ab_commits.py --before "env PYTHONPATH=$base python3 -m slamcore.cli" \
    --after "python3 -m slamcore.cli" --rounds "${ISSUE31_AB_ROUNDS:-2}" --backends opencl,opengl-compute \
    --particles "${ISSUE31_AB_SIZES:-16,4096}" --sync step --figure wall --out "$R/ab-step.json" 2>&1 | tee "$R/ab-step.txt"
  pack
  for side in before after; do  # the host's time a step, layer by layer, from a scratch folder (no repo imports)
    path=$([ "$side" = before ] && echo "$base" || echo "")
    (cd "$W" && timeout "${ISSUE31_CAP_SPLIT:-60}" env PYTHONPATH="$path" python3 "$OLDPWD/benchmarks/host_split.py" \
      --particles "${ISSUE31_AB_SIZES:-16,4096}" --steps 200 --json "$R/host-split-$side.json") 2>&1 | tee "$R/host-split-$side.txt"
  done
  pack
fi
for m in ${ISSUE31_SIZES:-4096 1048576}; do  # one size on every backend at a time: the small one first
  cap=$([ "$m" -le 65536 ] && echo "${ISSUE31_CAP_SMALL:-90}" || echo "${ISSUE31_CAP_LARGE:-150}")
  timeout "$cap" python3 benchmarks/gpu.py --out "$R/sim-step-$m" --parts sim-step --sizes "$m" \
    --backends opencl,opengl-compute,opengl-fragment --repeats 3 2>&1 | tee "$R/sim-step-$m.log"
  pack
done
if [ -n "${ISSUE31_CHUNK:-}" ]; then  # the same bench in chunks, OpenCL (the backend that implements them)
  timeout "${ISSUE31_CAP_CHUNK:-90}" python3 benchmarks/gpu.py --out "$R/sim-chunk" --parts sim-step,sim-chunk \
    --chunk "$ISSUE31_CHUNK" --sizes "${ISSUE31_CHUNK_SIZES:-16,4096}" --backends opencl --repeats 3 2>&1 \
    | tee "$R/sim-chunk.log"
  pack
fi
if [ -n "${ISSUE31_END:-}" ]; then
  timeout "${ISSUE31_CAP_END:-45}" python3 benchmarks/end_fetch.py --particles "$ISSUE31_END" --steps 5 --repeats 3 \
    --json "$R/end-fetch.json" 2>&1 | tee "$R/end-fetch.txt"
  pack
fi
if [ -n "${ISSUE31_VP_PROFILE:-}" ]; then  # where a whole run's step goes: its first N steps with the outputs, profiled
  NO_SETUP=1 OUTPUTS=1 SYNCS=step STEPS="$ISSUE31_VP_PROFILE" CAP="${ISSUE31_CAP_PROFILE:-60}" T="$R/vp-profile.txt" \
    bash benchmarks/gpu/vp_profile.sh
  pack
fi
timeout "${ISSUE31_CAP_VP:-290}" python3 benchmarks/gpu.py --out "$R" --parts vp-run --vp-particles "${ISSUE31_VP:-4096,16384}" \
  --vp-backends opencl ${ISSUE31_VP_STEPS:+--vp-steps "$ISSUE31_VP_STEPS"} ${ISSUE31_CHUNK:+--vp-chunk "$ISSUE31_CHUNK"} \
  2>&1 | tee "$R/vp-run.log"
pack
if [ -n "${ISSUE31_BASE:-}" ] && [ -n "${ISSUE31_VP_BASE:-}" ]; then  # the base's whole runs, the same command
  for m in $ISSUE31_VP_BASE; do
    (cd "$W" && start=$(date +%s%N) && timeout "${ISSUE31_CAP_VP_BASE:-150}" env PYTHONPATH="$base" \
      python3 -m slamcore.cli run "$OLDPWD/configs/victoria_park.yaml" -o "$R/vp-base-opencl-$m" \
      --set "filter.particles=$m" --set backends.default=opencl --set backends.sync=step \
      ${ISSUE31_VP_STEPS:+--set "steps=$ISSUE31_VP_STEPS"} \
      && echo "base opencl $m: command $(( ($(date +%s%N) - start) / 1000000 )) ms") 2>&1 | tail -4 | tee -a "$R/vp-base.txt"
  done
fi
pack && rm -rf "$W"
