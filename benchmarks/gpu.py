"""The GPU benchmark (issue 9): check the machine, run the conformance suites there, time every backend.

    python benchmarks/gpu.py --out DIR [--parts check,sim,sim-step,camera,vp-run] [--cpu-max 65536] [--gpu-max 1048576]
    python benchmarks/gpu.py --from-json DIR      # tables and plots again from the saved records

- `check`: the GPU (nvidia-smi), the OpenCL platforms and the GL renderer, which must be NVIDIA ones (else exit 1,
  so that a PoCL or llvmpipe figure is never taken for a GPU one; `--any-device` lifts that), then
  `slamcore conformance` for opencl, opengl --mode compute and opengl --mode fragment.
- `sim`: Table 1 (`backends.sync: block`: each block finished and timed whole) for numpy, cpu_mp (all cores),
  opencl, opengl-compute and opengl-fragment at 16 ... 2^20 particles, 100 steps, the bench's simulator world
  (about 10 observations a step, 50 landmarks a map); the CPU backends up to `--cpu-max` (numpy takes 17 minutes
  for 100 steps at 2^20).
- `sim-step`: the device backends again with `backends.sync: step` (finished once a step): the wall time of the
  whole filter, the kernels' own time (profiling events), the host's share a step and FB5's achieved bandwidth,
  beside the OpenCL device's own buffer-to-buffer copy rate (copy-bandwidth.json).
- `sim-chunk`: `sim-step` with `backends.chunk: --chunk` (steps in chunks, one call and one wait a chunk).
- `camera`: the monocular camera model on every backend, on the camera point world (configs/sim_camera_points.yaml:
  the camera's inverse-depth landmarks and pixel observations, without rendering images), up to `--camera-max`.
- `vp-run`: whole Victoria Park runs as users run them (`slamcore run configs/victoria_park.yaml -o DIR`, the
  default sinks, `backends.sync: step`) at `--vp-particles` on `--vp-backends`: the command's wall time, the
  run's own (summary.json's wall_s), the bytes it moved between host and device (transfer_bytes, by block) and
  its ATE; `--vp-steps` cuts the log (default: whole). With `--vp-chunk N`, each again with `backends.chunk: N`
  and the default sinks but run.mcap (`output.sinks.mcap: false`), whose per-step associations end every chunk.

Every part saves its records (DIR/PART.json) and prints Table 1's layout with the speedup over cpu_mp (Fig. 4) and
CPP (Fig. 5); DIR/PART.png holds Figures 2-5. The parts run apart too, for machines that cap a command's time.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from slamcore.bench import bench, format_table, records
from slamcore.cli import main as slamcore_main
from slamcore.config import load_raw

SIZES = [16, 256, 1024, 4096, 16384, 65536, 2**18, 2**20]
CPU = ["numpy", "cpu_mp"]
GPU = ["opencl", "opengl-compute", "opengl-fragment"]


def check(any_device: bool) -> None:
    import moderngl
    import pyopencl as cl

    try:
        smi = subprocess.run(["nvidia-smi", "--query-gpu=name,driver_version", "--format=csv,noheader"],
                             capture_output=True, text=True)
        gpu = smi.stdout.strip() or smi.stderr.strip() or "nvidia-smi found nothing"
    except FileNotFoundError:
        gpu = "no nvidia-smi on this machine"
    print(f"GPU: {gpu}")
    platforms = [(p.name, [d.name for d in p.get_devices()]) for p in cl.get_platforms()]
    print(f"OpenCL platforms: {platforms}")
    ctx = moderngl.create_standalone_context(backend="egl")
    renderer = f"{ctx.info['GL_RENDERER']}, OpenGL {ctx.info['GL_VERSION']}"
    print(f"GL renderer: {renderer}")
    nvidia = any("NVIDIA" in name for name, _ in platforms) and "NVIDIA" in renderer
    if not nvidia and not any_device:
        sys.exit("gpu.py: the OpenCL platform or the GL renderer is not NVIDIA's (see above); run on the GPU "
                 "machine, or pass --any-device to time what is here")
    for args in (["opencl"], ["opengl", "--mode", "compute"], ["opengl", "--mode", "fragment"]):
        print(f"$ slamcore conformance {' '.join(args)}", flush=True)
        try:
            rc = slamcore_main(["conformance", *args])
        except SystemExit as exc:
            rc = exc.code
        print(f"exit {rc}")


def copy_bandwidth(out: Path, mbytes: int = 512, repeats: int = 7) -> dict:
    """The OpenCL device's own buffer-to-buffer copy rate (bytes read plus written over the copy's profiling
    time, median of `repeats`): the bandwidth FB5's gathers can reach on this card."""
    import numpy as np
    import pyopencl as cl
    from slamcore_opencl.device import choose

    _, dev = choose()  # the device the opencl backend runs on
    ctx = cl.Context([dev])
    queue = cl.CommandQueue(ctx, properties=cl.command_queue_properties.PROFILING_ENABLE)
    n = min(mbytes << 20, dev.max_mem_alloc_size // 2)
    a, b = cl.Buffer(ctx, cl.mem_flags.READ_WRITE, n), cl.Buffer(ctx, cl.mem_flags.READ_WRITE, n)
    cl.enqueue_fill_buffer(queue, a, np.uint8(1), 0, n)
    secs = []
    for _ in range(repeats + 1):  # the first is a warm-up
        ev = cl.enqueue_copy(queue, b, a)
        ev.wait()
        secs.append(1e-9 * (ev.profile.end - ev.profile.start))
    rec = {"device": dev.name, "bytes": 2 * n, "median_s": float(np.median(secs[1:])),
           "gbps": 2 * n / float(np.median(secs[1:])) / 1e9}
    (out / "copy-bandwidth.json").write_text(json.dumps(rec, indent=1) + "\n")
    print(f"copy bandwidth on {dev.name}: {rec['gbps']:.1f} GB/s ({n >> 20} MiB copied, read + write)", flush=True)
    return rec


def part(name: str, backends: list[str], sizes: dict[str, list[int]], steps: int, repeats: int, base: dict,
         sync: str, out: Path) -> list[dict]:
    cells = []
    for b in backends:
        for m in sizes[b]:  # one size at a time, saved as it goes: a machine that stops the command keeps them
            try:
                cells += bench([b], [m], steps, repeats, base, sync=sync)
            except Exception as exc:  # one backend's failure is reported, the others still run
                print(f"{name}: {b} at {m} particles failed: {type(exc).__name__}: {exc}", flush=True)
                break
            (out / f"{name}.json").write_text(json.dumps(records(cells), indent=1) + "\n")
        print(f"{name}: {b} done", flush=True)
    if not cells:
        return []
    recs = records(cells)
    report(name, recs, out, format_table(cells, repeats, "cpu_mp" if "cpu_mp" in backends else backends[0]))
    return recs


def vp_runs(backends: list[str], particles: list[int], steps: int | None, out: Path,
            chunk: int | None = None) -> list[dict]:
    """Whole Victoria Park runs through the command line, with run.mcap and the other default outputs (and with
    `chunk`, again in chunks of steps without run.mcap)."""
    import time

    recs = []
    for b, chunked in [(b, chunked) for b in backends for chunked in ((False, True) if chunk else (False,))]:
        name, mode = (b.split("-", 1) + [""])[:2]
        label = f"{b} chunk {chunk}" if chunked else b
        more = ["--set", f"backends.chunk={chunk}", "--set", "output.sinks.mcap=false"] if chunked else []
        for m in particles:
            run_dir = out / f"vp-{label.replace(' ', '-')}-{m}"
            cmd = [sys.executable, "-m", "slamcore.cli", "run", "configs/victoria_park.yaml", "-o", str(run_dir),
                   "--set", f"filter.particles={m}", "--set", f"backends.default={name}", "--set",
                   "backends.sync=step", *(["--set", f"backends.options.opengl.mode={mode}"] if mode else []),
                   *(["--set", f"steps={steps}"] if steps else []), *more]
            t0 = time.perf_counter()
            r = subprocess.run(cmd, capture_output=True, text=True)
            wall = time.perf_counter() - t0
            if r.returncode != 0:
                print(f"vp-run: {b} at {m} failed: {r.stderr.strip()[-300:]}", flush=True)
                continue
            s = json.loads((run_dir / "summary.json").read_text())
            recs.append({"backend": label, "particles": m, "steps": s["steps"], "command_wall_s": wall,
                         "run_wall_s": s["wall_s"], "transfer_bytes": s["transfer_bytes"],
                         "transfer_bytes_by_block": s["transfer_bytes_by_block"],
                         "ate_se2_aligned_rmse_m": s.get("ate_se2_aligned_rmse_m"), "ate_rmse_m": s.get("ate_rmse_m")})
            (out / "vp-run.json").write_text(json.dumps(recs, indent=1) + "\n")
    lines = ["Victoria Park, whole runs with the default outputs (backends.sync: step; chunk N: backends.chunk N "
             "and no run.mcap)",
             f"{'backend':18}{'particles':>10}{'steps':>7}{'command s':>11}{'run s':>9}{'MB moved':>10}"
             f"{'ATE al. m':>10}"]
    for r in recs:
        lines.append(f"{r['backend']:18}{r['particles']:>10}{r['steps']:>7}{r['command_wall_s']:>11.1f}"
                     f"{r['run_wall_s']:>9.1f}{r['transfer_bytes'] / 1e6:>10.1f}"
                     f"{(r['ate_se2_aligned_rmse_m'] or float('nan')):>10.3f}")
    table = "\n".join(lines)
    (out / "vp-run.txt").write_text(table + "\n")
    print(f"== vp-run\n{table}", flush=True)
    return recs


def report(name: str, recs: list[dict], out: Path, table: str | None = None) -> None:
    from slamcore.plot import plot_bench

    if table:
        (out / f"{name}.txt").write_text(table + "\n")
        print(f"== {name}\n{table}", flush=True)
    names = {r["backend"] for r in recs}
    baseline = "cpu_mp" if "cpu_mp" in names else sorted(names)[0]
    plot_bench(str(out / f"{name}.png"), recs, baseline)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="gpu-results")
    ap.add_argument("--parts", default="check,sim,sim-step,camera")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cpu-max", type=int, default=65536, help="largest particle count for numpy and cpu_mp")
    ap.add_argument("--gpu-max", type=int, default=2**20, help="largest particle count for the device backends")
    ap.add_argument("--camera-max", type=int, default=2**18, help="largest particle count on the camera world")
    ap.add_argument("--backends", help="only these bench columns (default: all five)")
    ap.add_argument("--sizes", help="only these particle counts (default: 16 ... 2^20, within the limits above)")
    ap.add_argument("--any-device", action="store_true", help="time whatever OpenCL and GL devices are here")
    ap.add_argument("--vp-particles", default="4096,16384", help="vp-run: particle counts")
    ap.add_argument("--vp-backends", default="opencl", help="vp-run: backends (opencl, opengl-compute, ...)")
    ap.add_argument("--vp-steps", type=int, help="vp-run: the log's first steps only (default: whole)")
    ap.add_argument("--from-json", help="a folder of saved records: plot them again, run nothing")
    ap.add_argument("--chunk", type=int, default=50, help="sim-chunk: backends.chunk")
    ap.add_argument("--vp-chunk", type=int, help="vp-run: also each run with backends.chunk N and no run.mcap")
    args = ap.parse_args()
    if args.from_json:
        for f in sorted(Path(args.from_json).glob("*.json")):
            report(f.stem, json.loads(f.read_text()), Path(args.from_json))
            print(f"plotted {f.with_suffix('.png')}")
        return
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    parts = args.parts.split(",")
    chosen = args.backends.split(",") if args.backends else CPU + GPU
    if "check" in parts:
        check(args.any_device)

    grid = [int(s) for s in args.sizes.split(",")] if args.sizes else SIZES

    def sizes(limit_cpu: int, limit_gpu: int) -> dict[str, list[int]]:
        return {b: [m for m in grid if m <= (limit_cpu if b in CPU else limit_gpu)] for b in CPU + GPU}

    if "sim" in parts:
        part("sim", [b for b in CPU + GPU if b in chosen], sizes(args.cpu_max, args.gpu_max), args.steps,
             args.repeats, {}, "block", out)
    if "sim-step" in parts:
        copy_bandwidth(out)
        part("sim-step", [b for b in GPU if b in chosen], sizes(0, args.gpu_max), args.steps, args.repeats, {},
             "step", out)
    if "sim-chunk" in parts:
        part("sim-chunk", [b for b in GPU if b in chosen], sizes(0, args.gpu_max), args.steps, args.repeats,
             {"backends": {"chunk": args.chunk}}, "step", out)
    if "vp-run" in parts:
        vp_runs(args.vp_backends.split(","), [int(m) for m in args.vp_particles.split(",")], args.vp_steps, out,
                args.vp_chunk)
    if "camera" in parts:
        cam = sizes(min(args.cpu_max, 16384), args.camera_max)
        part("camera", [b for b in CPU + GPU if b in chosen], cam, args.steps, 1,
             load_raw("configs/sim_camera_points.yaml"), "block", out)


if __name__ == "__main__":
    main()
