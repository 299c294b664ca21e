"""Loop to loop (issue 31 item 6): slamcore's numpy reference against PythonRobotics' FastSLAM 2.0 on UTIAS MRCLAM
Dataset 6, robot 1's first `--seconds` of log: the same steps, the same particle count, one machine, one after the
other.

PythonRobotics' code is not part of slamcore and stays out of this repository: pass the path of its
`SLAM/FastSLAM2/fast_slam2.py` (https://github.com/AtsushiSakai/PythonRobotics). This script imports that file as
it is and drives its functions with the log's steps, as its own `fast_slam2(particles, u, z)` does a tick:
- each odometry reading through `predict_particles`, its `DT` set to the reading's duration and its `u` the
  reading's (v, w) times configs/utias.yaml's fitted scale;
- then the step's sightings as its rows [range, bearing, landmark index] through `update_with_observation`, and
  `resampling`;
- and `calc_final_state` as its estimate.
Under numpy 2 its one conversion of a 1x1 `np.matrix` to a float (`math.exp` of its weight's exponent) is done with
`.item()`, the same value. Its `R` (the odometry noise, which it multiplies the normal draws by) and `Q` (the
sensor's) are set from
configs/utias.yaml's noise at the log's typical speeds. slamcore runs the same steps through `Session.step` (every
block on numpy, no sinks). Only the loops are timed.

    python benchmarks/pythonrobotics_utias.py --pythonrobotics PATH/fast_slam2.py [--seconds 300] [--particles 100] \
        [--json FILE]

Prints the two loops' seconds, their ratio, and each one's ATE against the ground truth, as it is and after its
own SE(2) alignment.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import time
import types
import warnings

import numpy as np

from slamcore.bench import print_table
from slamcore.blocks import BLOCK_NAMES
from slamcore.config import load_config
from slamcore.metrics import align_se2, apply_se2, ate_rmse
from slamcore.session import Session


def log_steps(seconds: float, particles: int) -> tuple[object, list]:
    """The config and the first `seconds` of robot 1's steps (read once, handed to both loops)."""
    cfg = load_config("configs/utias.yaml", [f"filter.particles={particles}", "backends.default=numpy",
                                             "output.sinks.plot=false"])
    session = Session(cfg)
    try:
        steps, first = [], None
        for k, step in session.steps():
            first = step.t if first is None else first
            if step.t - first > seconds:
                break
            steps.append((k, step))
    finally:
        session.close()
    return cfg, steps


def slamcore_loop(cfg, steps: list) -> tuple[float, np.ndarray, float]:
    """The loop's seconds, its estimates, and the seconds its blocks took (the scheduler's timers)."""
    session = Session(cfg)
    poses = []
    try:
        t0 = time.perf_counter()
        for k, step in steps:
            poses.append(session.step(k, step).pose)
        wall = time.perf_counter() - t0
        blocks = sum(float(np.sum(session.scheduler.stats[b].compute_s)) for b in BLOCK_NAMES)
        return wall, np.array(poses), blocks
    finally:
        session.close()


def their_loop(path: str, cfg, steps: list, particles: int, seed: int) -> tuple[float, np.ndarray]:
    spec = importlib.util.spec_from_file_location("pythonrobotics_fast_slam2", path)
    pr = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(pr)
    # its weights call math.exp on a 1x1 np.matrix, which numpy 2 no longer turns into a float: the same value
    pr.math = types.SimpleNamespace(**{**{k: getattr(math, k) for k in dir(math) if not k.startswith("_")},
                                       "exp": lambda x: math.exp(np.asarray(x).item())})
    ids = sorted({int(i) for _, s in steps if s.ids is not None for i in s.ids})
    index = {lm: n for n, lm in enumerate(ids)}
    motion, meas = cfg.motion, cfg.measurement
    pr.N_PARTICLE, pr.NTH = particles, particles / 1.5
    v, w = 0.2, 0.3  # the log's typical |v| [m/s] and |w| [rad/s]: the noise's relative terms at them
    pr.R = np.diag([motion.noise_abs[0] + motion.noise_rel[0] * v, motion.noise_abs[1] + motion.noise_rel[1] * w]) ** 2
    pr.Q = np.diag([meas.sigma_range, np.radians(meas.sigma_bearing_deg)]) ** 2
    np.random.seed(seed)
    parts = [pr.Particle(len(ids)) for _ in range(particles)]
    x0 = np.asarray(steps[0][1].truth, float) if steps[0][1].truth is not None else np.zeros(3)
    for p in parts:  # slamcore's start: the source's initial pose
        p.x, p.y, p.yaw = x0
    poses = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # np.matrix's PendingDeprecationWarning, once a call
        t0 = time.perf_counter()
        for _, step in steps:
            for uv, uw, dt in np.asarray(step.controls, float).reshape(-1, 3):
                pr.DT = dt
                parts = pr.predict_particles(parts, np.matrix([[uv * motion.scale[0]], [uw * motion.scale[1]]]))
            z = np.asarray(step.z, float).reshape(-1, 2)
            if len(z):
                rows = np.column_stack([z, [index[int(i)] for i in step.ids]])
                parts = pr.update_with_observation(parts, np.matrix(rows))
            parts = pr.resampling(parts)
            poses.append(np.asarray(pr.calc_final_state(parts)).ravel())
        return time.perf_counter() - t0, np.array(poses)


def ate(est: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    return ate_rmse(est, truth), ate_rmse(apply_se2(align_se2(est, truth), est), truth)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pythonrobotics", required=True, help="the path of PythonRobotics' fast_slam2.py")
    ap.add_argument("--seconds", type=float, default=300.0)
    ap.add_argument("--particles", type=int, default=100)
    ap.add_argument("--json")
    args = ap.parse_args()
    cfg, steps = log_steps(args.seconds, args.particles)
    truth = np.array([s.truth for _, s in steps], float)
    ours_s, ours, blocks_s = slamcore_loop(cfg, steps)
    theirs_s, theirs = their_loop(args.pythonrobotics, cfg, steps, args.particles, cfg.seed)
    rows = {"slamcore numpy": (ours_s, *ate(ours, truth)), "PythonRobotics": (theirs_s, *ate(theirs, truth))}
    lines = [f"UTIAS MRCLAM 6 robot 1, first {args.seconds:g} s ({len(steps)} steps), {args.particles} particles",
             f"{'loop':18}{'seconds':>10}{'ms a step':>11}{'ATE m':>9}{'aligned m':>11}"]
    lines += [f"{name:18}{s:10.2f}{1e3 * s / len(steps):11.3f}{a:9.3f}{b:11.3f}" for name, (s, a, b) in rows.items()]
    lines.append(f"PythonRobotics / slamcore: {theirs_s / ours_s:.1f}x the time")
    lines.append(f"slamcore's numpy blocks (the scheduler's timers): {1e3 * blocks_s / len(steps):.3f} ms a step, "
                 f"{100 * blocks_s / ours_s:.0f}% of its loop")
    print_table(lines, args.json, steps=len(steps), particles=args.particles, seconds=args.seconds,
                slamcore_blocks_seconds=blocks_s,
                loops={k: {"seconds": s, "ate_m": a, "ate_aligned_m": b} for k, (s, a, b) in rows.items()})


if __name__ == "__main__":
    main()
