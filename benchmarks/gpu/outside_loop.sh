#!/usr/bin/env bash
# Where a whole Victoria Park run's time goes outside its steps on the NVIDIA machine, in one device call (about
# 6 minutes): matplotlib's set-up and one figure's text, a run of 1 step (start-up and outputs alone), the plots
# drawn again from a whole run's folder (slamcore plot), the whole run at 4096 particles with the default outputs
# (run.mcap on: no chunks form) and without run.mcap (in chunks of 32), then at 16384 without run.mcap. Each
# command's wall and the run's own (summary.json) go to $OUT/times.txt; everything to $OUT/outside.tgz.
#   OUT=DIR bash benchmarks/gpu/outside_loop.sh
set -u
OUT="${OUT:-gpu-results}"; mkdir -p "$OUT"; R=$(mktemp -d)
TGZ=outside.tgz; . benchmarks/gpu/vp_runs.sh  # pack, run
ms() { echo $(( ($(date +%s%N) - $1) / 1000000 )); }
python3 - > "$R/matplotlib.txt" 2>&1 <<'PY'
import time
t = time.perf_counter()
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
print(f"import {time.perf_counter() - t:.3f} s; matplotlib {matplotlib.__version__} from {matplotlib.__file__}")
print("cachedir", matplotlib.get_cachedir(), "usetex", matplotlib.rcParams["text.usetex"], "family",
      matplotlib.rcParams["font.family"], "sans", matplotlib.rcParams["font.sans-serif"][:4])
from matplotlib import font_manager as fm
print("fonts known", len(fm.fontManager.ttflist), "DejaVu:", fm.findfont("DejaVu Sans"))
for rc in ({}, {"font.family": "DejaVu Sans"}):
    for text in ("x", "FastSLAM 2.0: ATE 2.31 m", "N_eff and resampling"):
        with plt.rc_context(rc):
            f, ax = plt.subplots(); ax.set_title(text); ax.plot([0, 1], label=text); ax.legend()
            t = time.perf_counter(); f.savefig("/tmp/t.png", dpi=150); plt.close(f)
        print(f"rc {rc}: savefig of a plot titled {text!r}: {time.perf_counter() - t:.3f} s")
PY
cat "$R/matplotlib.txt"; pack
run one-step 60 --set filter.particles=4096 --set steps=1
run one-step-again 60 --set filter.particles=4096 --set steps=1
run w4096-nomcap 100 --set filter.particles=4096 --set output.sinks.mcap=false
start=$(date +%s%N); timeout 60 python3 -m slamcore.cli plot /tmp/w4096-nomcap > "$R/plot.out" 2>&1
echo "slamcore plot of it: rc $?, ${start:+$(ms $start)} ms" | tee -a "$R/times.txt"
start=$(date +%s%N); timeout 60 python3 -c "
import sys, time; sys.argv = ['x']
t = time.perf_counter(); import slamcore.cli; print(f'import slamcore.cli {time.perf_counter() - t:.3f} s')
t = time.perf_counter(); from slamcore.plugins import get_registry; get_registry(); print(f'plugins {time.perf_counter() - t:.3f} s')
t = time.perf_counter(); import matplotlib.pyplot; print(f'import pyplot {time.perf_counter() - t:.3f} s')
" >> "$R/times.txt" 2>&1
run w4096-default 130 --set filter.particles=4096
run w16384-nomcap 110 --set filter.particles=16384 --set output.sinks.mcap=false
cat "$R/times.txt"
