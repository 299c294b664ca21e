import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
# The real datasets, found only through SLAMCORE_DATA (which .ci/run sets): without it, outside CI, the tests that
# need them skip with the reason; in CI they fail instead of skipping.
DATA = Path(os.environ["SLAMCORE_DATA"]) if os.environ.get("SLAMCORE_DATA") else None


def dataset(*parts: str) -> Path:
    """A path under SLAMCORE_DATA (under a folder that does not exist when the variable is not set)."""
    return (DATA or Path("/SLAMCORE_DATA-is-not-set")).joinpath(*parts)


def need(path: Path) -> Path:
    """`path`, a dataset file or folder, when it is there; else the test skips (fails in CI) saying why."""
    if DATA is None or not path.exists():
        why = "SLAMCORE_DATA is not set" if DATA is None else f"{path} not found (SLAMCORE_DATA={DATA})"
        if os.environ.get("CI"):
            pytest.fail(f"{why}: the real-data tests must run in CI")
        pytest.skip(f"{why}; set SLAMCORE_DATA to the folder that holds the datasets")
    return path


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
    """Run `slamcore ...` as a user would, in a subprocess; `env` values of None unset those variables."""
    full_env = dict(os.environ)
    for key, value in (env or {}).items():
        if value is None:
            full_env.pop(key, None)
        else:
            full_env[key] = value
    return subprocess.run([sys.executable, "-m", "slamcore.cli", *args], capture_output=True, text=True,
                          env=full_env, cwd=cwd or ROOT, timeout=900)


def lockstep(cfg, mixed: dict[str, str], steps: int) -> tuple[float, float]:
    """Run the reference and a mixed assignment (block -> backend name, numpy elsewhere) side by side on the
    config's source; before each step the mixed scheduler is loaded with the reference's state, so every step
    compares one step's outputs from the same start. Returns the largest difference of pose, log weight and
    landmark means over the particles whose FB5 ancestor agrees, and the share whose ancestor does not. A config
    with a sensor adapter (images, scans) has it observe once a step, on the reference's prediction."""
    from slamcore.blocks import BLOCK_NAMES
    from slamcore.plugins import get_registry
    from slamcore.session import Session

    reg = get_registry()

    def backends(assignment: dict[str, str]) -> dict:
        made = {name: reg.backend(name)(dict(cfg.backends.options.get(name, {})))
                for name in {assignment.get(b, "numpy") for b in BLOCK_NAMES}}
        return {b: made[assignment.get(b, "numpy")] for b in BLOCK_NAMES}

    ref = Session(cfg, assignment=backends({}))
    mix = Session(cfg, assignment=backends(dict(mixed)), source=ref.source)
    worst, flipped, total, observed_k = 0.0, 0, 0, 0
    for k, step in ref.steps():
        if k == steps:
            break
        mix.scheduler.load(ref.state)
        inp = ref.predict(k, step)
        mix.predict(k, step)
        record = ref.update(step, inp)  # the adapter sees the reference's prediction once; both get its output
        mix.update(step, inp, record.observations)
        observed_k += record.inputs.K
        a = ref.scheduler.fetch("pose", "log_weight", "lm_mean", "ancestor")
        b = mix.scheduler.fetch("pose", "log_weight", "lm_mean", "ancestor")
        same = a["ancestor"] == b["ancestor"]
        flipped += int((~same).sum())
        total += same.size
        dp = np.abs(a["pose"][same] - b["pose"][same])
        dp[:, 2] = np.abs(np.angle(np.exp(1j * dp[:, 2])))
        worst = max(worst, dp.max(), np.abs(a["log_weight"][same] - b["log_weight"][same]).max(),
                    np.abs(a["lm_mean"][same] - b["lm_mean"][same]).max())
    ref.close()
    mix.close()
    assert observed_k, "no observations in the lockstep span"
    return worst, flipped / total


@pytest.fixture
def cli():
    return run_cli


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
