"""The CARMEN source on the Freiburg logs: scans, odometry that integrates back to the log's, bad lines."""

from types import SimpleNamespace

import numpy as np
import pytest

from conftest import dataset
from conftest import need as need_path
from slamcore.errors import ConfigError
from slamcore.models.motion import integrate
from slamcore.sources.carmen import CarmenOptions, CarmenSource

RAW = dataset("radish-raw")


def need(name):
    return need_path(RAW / name)


def test_aces_scans_and_odometry_integrate_back_to_the_log():
    src = CarmenSource(CarmenOptions(path=str(need("aces.clf.bz2")), duration_s=120), SimpleNamespace(seed=0))
    steps = list(src.steps())
    assert len(steps) > 100 and all(len(s.raw["laser"][0].ranges) == 180 for s in steps)
    assert steps[0].raw["laser"][0].angle_min == pytest.approx(-np.pi / 2)
    # integrating the readings from the first odometry pose gives back the last (up to sideways slips)
    pose = src.odo[0].copy()
    for s in steps[1:]:
        u = s.controls
        pose = integrate(pose, u[:, 0] * u[:, 2], u[:, 1] * u[:, 2])
    assert np.hypot(*(pose[:2] - src.odo[-1, :2])) < 0.05
    assert abs(np.angle(np.exp(1j * (pose[2] - src.odo[-1, 2])))) < 1e-6


def test_a_malformed_laser_line_is_named(tmp_path):
    bad = tmp_path / "bad.clf"
    bad.write_text("FLASER 3 1.0 2.0 3.0 0 0 0 0 0 0 1.5 host 0\nFLASER 3 1.0 oops\n")
    with pytest.raises(ConfigError, match=r"bad.clf, line 2: malformed FLASER"):
        CarmenSource(CarmenOptions(path=str(bad)), SimpleNamespace(seed=0))


def test_an_aces_import_replays_the_same_run(cli, tmp_path):
    """`slamcore import carmen` logs the raw scans and odometry; the replay runs the corners extractor again."""
    log = need("aces.clf.bz2")
    mcap = tmp_path / "aces.mcap"
    r = cli("import", "carmen", str(log), "-o", str(mcap), "--config", "configs/aces.yaml",
            "--set", "source.duration_s=60")
    assert r.returncode == 0, r.stderr
    args = ("--set", "output.sinks.plot=false", "--set", "output.best_path=true")
    r = cli("run", "configs/aces.yaml", "--out", str(tmp_path / "log"), "--set", f"source.path={log}",
            "--set", "source.duration_s=60", *args)
    assert r.returncode == 0, r.stderr
    r = cli("replay", str(mcap), "--config", "configs/aces.yaml", "--out", str(tmp_path / "mcap"), *args)
    assert r.returncode == 0, r.stderr
    for name in ("trajectory.tum", "best_path.tum"):
        a, b = ((tmp_path / d / name).read_bytes() for d in ("log", "mcap"))
        assert a == b and len(a.splitlines()) > 300, name
