"""Side by side: whole `slamcore run`s on OpenCL with the device sources of a base commit (before FB5's math moved
into slamcore/device/resample.h) and of this tree, alternated round by round (the order swapped every round), so
that both see the same load. The two sides differ in their device sources only: the base commit's
slamcore/device/ and plugins/opencl/kernels/ are extracted (`git archive`) to a temporary folder and a child process
runs this tree's slamcore with `slamcore.device.SOURCES` and the OpenCL backend's `KERNELS` pointed at them; the
OpenCL backend's Python must be the same at both (it is checked). Each run writes its trajectory, whose bytes
must be the same on both sides. Then FB5 alone (`fb5_alone`): one bound backend, 2^16 particles with log weights
spread over 40 nats, FB5 run 30 times, the median of its kernels' own time (profiling events): with threshold 0 (the
weights, N_eff and normalisation only: the step that keeps its particles) and 1 (always resampling, systematic);
its ancestors must be the same on both sides.

    python benchmarks/fb5_once.py --base 9fe7359 --rounds 3 --out benchmarks/results/fb5-once-2026-12-24.json

Prints, per case, the medians over the rounds of the run's own wall time (summary.json's wall_s: the steps, the
kernels built before), of FB5's median ms a step and of the whole process (Python, the build, the run), the ratio
this tree / base, and the paired ratios of the rounds (the statistic to read on a loaded machine).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: name: the run's --set overrides on configs/sim.yaml (the demo world, 100 particles by default)
CASES = {
    "systematic, 16384 particles": ["filter.particles=16384"],
    "residual, 16384 particles": ["filter.particles=16384", "filter.resampling.scheme=residual"],
}
COMMON = ["backends.default=opencl", "source.steps=150", "output.sinks.plot=false"]
#: name: (particles, FB5 calls, resampling threshold) of fb5_alone
ALONE = {"FB5 alone, keeps (2^16)": (2**16, 30, 0.0), "FB5 alone, resamples (2^16)": (2**16, 30, 1.0)}


def extract(base: str, into: Path) -> Path:
    """The base commit's device sources and OpenCL backend under `into`."""
    paths = ["slamcore/device", "plugins/opencl/kernels", "plugins/opencl/backend.py"]
    tar = subprocess.run(["git", "archive", base, *paths], cwd=ROOT, check=True, capture_output=True).stdout
    with tarfile.open(fileobj=BytesIO(tar)) as t:
        t.extractall(into, filter="data")
    return into


def child(sources: Path, argv: list[str], alone: str | None) -> int:
    """Run `slamcore argv`, or fb5_alone with `alone` (particles,calls,threshold), with the device sources of
    `sources` (a tree holding slamcore/device and plugins/opencl/kernels)."""
    import slamcore_opencl.backend as opencl

    import slamcore.device as device

    device.SOURCES = sources / "slamcore" / "device"
    opencl.KERNELS = sources / "plugins" / "opencl" / "kernels"
    if alone:
        particles, calls, threshold = alone.split(",")
        print(json.dumps(fb5_alone(int(particles), int(calls), float(threshold))))
        return 0
    from slamcore.cli import main

    return main(argv)


def fb5_alone(particles: int, calls: int, threshold: float) -> dict:
    """FB5 on its own, `calls` times (the first left out of the medians): its kernels' time and the host's."""
    from slamcore_opencl.backend import OpenCLBackend

    from slamcore.backend import FilterSpec
    from slamcore.blocks import StepInputs
    from slamcore.models import DiffDrive, RangeBearing
    from slamcore.state import ParticleSet

    spec = FilterSpec(particles=particles, capacity=1, motion=DiffDrive(), measurement=RangeBearing(),
                      resampling_threshold=threshold)
    b = OpenCLBackend({})
    b.bind(spec, ParticleSet(particles, 1))
    lw = np.random.default_rng(1).normal(0, 8, particles).astype(np.float32).astype(np.float64)
    device_ms, wall_ms, digest = [], [], hashlib.sha256()
    for k in range(calls):
        b.upload("log_weight", lw)
        inp = StepInputs(3 + k, 0.0, np.zeros((0, 3)), np.zeros((0, 2)))
        b.begin_step(inp)
        b.take_device_seconds()
        t0 = time.perf_counter()
        b.compute("FB5", inp)
        b.finish()
        wall_ms.append(1e3 * (time.perf_counter() - t0))
        device_ms.append(1e3 * b.take_device_seconds().get("FB5", 0.0))
        digest.update(np.asarray(b.download("ancestor"), np.int32).tobytes())
    return {"fb5_device_ms": float(np.median(device_ms[1:])), "fb5_wall_ms": float(np.median(wall_ms[1:])),
            "ancestors_sha256": digest.hexdigest()}


def run_alone(sources: Path, case: tuple[int, int, float]) -> dict:
    """fb5_alone in a child process with the device sources of `sources`."""
    cmd = [sys.executable, __file__, "--child", str(sources), "--alone", ",".join(map(str, case))]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def run_once(sources: Path, overrides: list[str]) -> dict:
    """One whole run in a child process: its summary's wall_s and FB5 ms, the process's seconds and the
    trajectory's sha256."""
    with tempfile.TemporaryDirectory() as out:
        sets = [x for o in [*COMMON, *overrides] for x in ("--set", o)]
        cmd = [sys.executable, __file__, "--child", str(sources), "--", "run", str(ROOT / "configs" / "sim.yaml"),
               *sets, "--no-progress", "-o", out]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, text=True, env={**os.environ, "MPLBACKEND": "Agg"})
        process_s = time.perf_counter() - t0
        summary = json.loads((Path(out) / "summary.json").read_text())
        digest = hashlib.sha256((Path(out) / "trajectory.tum").read_bytes()).hexdigest()
    return {"wall_s": summary["wall_s"], "fb5_ms": summary["block_ms"]["FB5"], "process_s": process_s,
            "resamples": summary["resamples"], "trajectory_sha256": digest}


FIGURES = (("wall_s", "run s"), ("fb5_ms", "FB5 ms/step"), ("process_s", "process s"))
ALONE_FIGURES = (("fb5_device_ms", "kernels ms"), ("fb5_wall_ms", "host ms"))


def report(runs: dict) -> str:
    lines = [f"whole runs on OpenCL, configs/sim.yaml with {' '.join(COMMON)}; medians over "
             f"{len(next(iter(runs.values()))['base'])} alternated rounds [range]",
             f"{'case':<30}{'figure':<12}{'base':>20}{'this tree':>20}{'ratio':>8}{'paired ratio [range]':>26}"]
    for case, sides in runs.items():
        figures = FIGURES if "wall_s" in sides["base"][0] else ALONE_FIGURES
        for key, label in figures:
            b = [r[key] for r in sides["base"]]
            a = [r[key] for r in sides["new"]]
            paired = [x / y for x, y in zip(a, b, strict=True)]

            def cell(v: list[float]) -> str:
                return f"{np.median(v):.3f} [{min(v):.2f}-{max(v):.2f}]"

            lines.append(f"{case:<30}{label:<12}{cell(b):>20}{cell(a):>20}{np.median(a) / np.median(b):>8.3f}"
                         f"{np.median(paired):>12.3f} [{min(paired):.2f}-{max(paired):.2f}]")
        both = sides["base"] + sides["new"]
        if "trajectory_sha256" in both[0]:
            lines.append(f"{case:<30}same trajectory on both sides, every round: "
                         f"{len({r['trajectory_sha256'] for r in both}) == 1}; resamples "
                         f"{sorted({r['resamples'] for r in both})}")
        else:
            lines.append(f"{case:<30}same ancestors on both sides, every round: "
                         f"{len({r['ancestors_sha256'] for r in both}) == 1}")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="main", help="the commit whose device sources are the 'base' side")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--out", type=Path, help="the rounds as JSON (and the table beside it, .txt)")
    ap.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--alone", help=argparse.SUPPRESS)
    ap.add_argument("argv", nargs="*", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        return child(args.child, args.argv, args.alone)
    commit = subprocess.run(["git", "rev-parse", "--short", args.base], cwd=ROOT, check=True, capture_output=True,
                            text=True).stdout.strip()
    with tempfile.TemporaryDirectory() as scratch:
        base = extract(commit, Path(scratch))
        here = ROOT / "plugins" / "opencl" / "backend.py"
        if (base / "plugins" / "opencl" / "backend.py").read_bytes() != here.read_bytes():
            print(f"fb5_once: the OpenCL backend's Python differs between {commit} and this tree; this benchmark "
                  "swaps device sources only", file=sys.stderr)
            return 2
        sides = {"base": base, "new": ROOT}
        runs = {case: {"base": [], "new": []} for case in [*CASES, *ALONE]}
        for k in range(args.rounds):
            for case in [*CASES, *ALONE]:
                for side in ("base", "new") if k % 2 == 0 else ("new", "base"):
                    one = run_once(sides[side], CASES[case]) if case in CASES else run_alone(sides[side], ALONE[case])
                    runs[case][side].append(one)
                    print(f"round {k + 1} {case} {side}: {one}", flush=True)
    text = f"base: {args.base} = {commit}\n" + report(runs)
    print(text)
    if args.out:
        args.out.write_text(json.dumps({"base": commit, "common": COMMON, "cases": CASES, "alone": ALONE,
                                        "runs": runs},
                                       indent=1) + "\n")
        args.out.with_suffix(".txt").write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
