#!/usr/bin/env bash
# Run queued accuracy sweeps on the GPU machine's CPU cores (and its GPU where a line asks for opencl), in one call.
#   bash benchmarks/gpu/run_queue.sh QUEUE_FILE...
# Each QUEUE_FILE holds shell command lines (`slamcore sweep ... --out runs/NAME`, `python3 benchmarks/...`); blank
# lines and `#` comments are skipped. `slamcore` runs as `python3 -m slamcore.cli`, and a sweep without `--jobs`
# gets `--jobs $JOBS` (default: the machine's cores less one). Lines run one after another, each sweep's runs side
# by side; LIMIT (seconds, default 540) bounds the whole call: a line still running then is stopped.
# Carry .wheels (gtsam's wheel among them, for `slamcore smooth`) and .gpudata (see accuracy_sweep.sh). Everything
# under runs/ that the lines wrote (sweep tables, logs, job.json, summary.json, smoothed figures) comes back as
# $OUT/queue.tar.gz, with the console as $OUT/queue.log.
set -uo pipefail
[ "${SETUP:-yes}" = no ] || {
  . benchmarks/gpu/setup.sh > /dev/null 2>&1
  ls .wheels/gtsam-*.whl > /dev/null 2>&1 && python3 -m pip install -q --no-index --no-deps .wheels/gtsam-*.whl 2>&1 | tail -1
}
export SLAMCORE_DATA=$PWD/.gpudata/datasets OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 PYTHONUNBUFFERED=1
[ -d "$SLAMCORE_DATA" ] || { mkdir -p "$SLAMCORE_DATA" && tar -xJf .gpudata/datasets.tar.xz -C "$SLAMCORE_DATA"; }
JOBS=${JOBS:-$(($(nproc) - 1))}
end=$(($(date +%s) + ${LIMIT:-540}))
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader 2>/dev/null; nproc
mkdir -p runs
for queue in "$@"; do
  while IFS= read -r line; do
    case "$line" in ''|'#'*) continue ;; esac
    line=${line//slamcore /python3 -m slamcore.cli }
    [[ "$line" == *"slamcore.cli sweep"* && "$line" != *"--jobs"* ]] && line="$line --jobs $JOBS"
    left=$((end - $(date +%s)))
    [ "$left" -gt 5 ] || { echo "== out of time before: $line"; continue; }
    echo "== $(date +%T) ($left s left) $line"
    timeout "$left" bash -c "$line" 2>&1 | tail -15
  done < "$queue"
done 2>&1 | tee runs/queue.log
cp runs/queue.log "${OUT:-/tmp}/queue.log"
find runs \( -name 'sweep.*' -o -name '*.log' -o -name job.json -o -name summary.json -o -name '*smooth*' \) \
  -size -4M | tar -czf "${OUT:-/tmp}/queue.tar.gz" -T -
