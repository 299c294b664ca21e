import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def numeric_jacobian(f, x, eps=1e-6):
    """Central differences of f at x: (..., x.size)."""
    x = np.asarray(x, float)
    cols = []
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = eps
        cols.append((f(x + d) - f(x - d)) / (2 * eps))
    return np.stack(cols, axis=-1)


def run_cli(*args: str, env: dict | None = None, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run `slamcore ...` as a user would, in a subprocess."""
    full_env = dict(os.environ)
    full_env.update(env or {})
    return subprocess.run([sys.executable, "-m", "slamcore.cli", *args], capture_output=True, text=True,
                          env=full_env, cwd=cwd or ROOT, timeout=900)


def lockstep(cfg, mixed: dict[str, str], steps: int) -> tuple[float, float]:
    """Run the reference and a mixed assignment (block -> backend name, numpy elsewhere) side by side on the
    config's source; before each step the mixed scheduler is loaded with the reference's state, so every step
    compares one step's outputs from the same start. Returns the largest difference of pose, log weight and
    landmark means over the particles whose FB5 ancestor agrees, and the share whose ancestor does not. A config
    with a sensor adapter (images, scans) has it observe once a step, on the reference's prediction."""
    from slamcore.blocks import BLOCK_NAMES, StepInputs
    from slamcore.plugins import get_registry
    from slamcore.run import build_spec, open_sensor, open_source
    from slamcore.scheduler import Scheduler
    from slamcore.sensor import best_particle_prediction
    from slamcore.state import ParticleSet

    reg = get_registry()
    spec = build_spec(cfg)
    src = open_source(cfg, reg)
    sensor = open_sensor(cfg, reg)
    instances: dict[str, object] = {}

    def scheduler(assignment: dict[str, str]) -> Scheduler:
        st = ParticleSet(spec.particles, spec.capacity, spec.dim, anchor_dim=spec.anchor_dim)
        st.set_initial_pose(src.initial_pose())
        backends = {}
        for b in BLOCK_NAMES:
            name = assignment.get(b, "numpy")
            key = f"{id(assignment)}:{name}"
            if key not in instances:
                instances[key] = reg.backend(name)(dict(cfg.backends.options.get(name, {})))
            backends[b] = instances[key]
        return Scheduler(spec, backends, st)

    ref = scheduler({})
    mix = scheduler(dict(mixed))
    worst, flipped, total, observed = 0.0, 0, 0, 0
    for k, step in enumerate(src.steps()):
        if k == steps:
            break
        mix.load(ref.state)
        inp = StepInputs(k, step.t, np.asarray(step.controls, float).reshape(-1, 3),
                         np.asarray(step.z, float).reshape(-1, 2), step.ids)
        if sensor is None:
            ref.step(inp)
            mix.step(inp)
        else:  # the adapter sees the reference's prediction once; both filters get its observations
            def observe(i, step=step):
                seen = sensor.observe(step, lambda: best_particle_prediction(ref))
                return replace(i, z=seen.z, ids=seen.ids, desc=seen.descriptors)

            ref.step(inp, observe)
            mix.step(inp, lambda i: ref.inputs)
        observed += ref.inputs.K
        a = ref.fetch("pose", "log_weight", "lm_mean", "ancestor")
        b = mix.fetch("pose", "log_weight", "lm_mean", "ancestor")
        same = a["ancestor"] == b["ancestor"]
        flipped += int((~same).sum())
        total += same.size
        dp = np.abs(a["pose"][same] - b["pose"][same])
        dp[:, 2] = np.abs(np.angle(np.exp(1j * dp[:, 2])))
        worst = max(worst, dp.max(), np.abs(a["log_weight"][same] - b["log_weight"][same]).max(),
                    np.abs(a["lm_mean"][same] - b["lm_mean"][same]).max())
    assert observed, "no observations in the lockstep span"
    return worst, flipped / total


@pytest.fixture
def cli():
    return run_cli


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
