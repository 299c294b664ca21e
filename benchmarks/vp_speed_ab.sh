#!/usr/bin/env bash
# A whole Victoria Park run at 100 particles on numpy, two checkouts alternated round by round on one machine:
#   bash benchmarks/vp_speed_ab.sh BEFORE_DIR ROUNDS > benchmarks/results/...txt
# BEFORE_DIR is a checkout of the earlier commit (git worktree add /tmp/before COMMIT); both run the same
# config from this checkout, without the plot or the log (the filter's own time, as summary.json's wall_s).
set -euo pipefail
before=$1; rounds=${2:-2}
data=${SLAMCORE_DATA:-../shared/datasets}
args=(configs/victoria_park.yaml --set source.path=$data/victoria-park --set output.sinks.plot=false --set output.sinks.mcap=false)
for r in $(seq "$rounds"); do
  for side in before after; do
    out=$(mktemp -d)
    if [ $side = before ]; then pp=$before; else pp=$PWD; fi
    s=$(date +%s.%N)
    SLAMCORE_PLUGINS=numpy,victoria_park,sinks PYTHONPATH=$pp python -m slamcore.cli run "${args[@]}" --out "$out" > /dev/null
    e=$(date +%s.%N)
    python -c "import json,sys; s=json.load(open('$out/summary.json')); print('round $r $side wall_s %.2f command_s %.2f' % (s['wall_s'], $e-$s))"
  done
done
