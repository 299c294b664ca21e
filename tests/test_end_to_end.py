"""Whole runs on the simulator, through the CLI as a user runs them."""

import json

import numpy as np
import pytest

from slamcore.config import load_config
from slamcore.metrics import read_tum
from slamcore.run import run

SUMMARY_KEYS = {"steps", "particles", "backends", "ate_rmse_m", "dead_reckoning_ate_rmse_m", "block_ms",
                "transfer_bytes", "wall_s", "seed"}


def test_demo_run_writes_every_output_and_beats_dead_reckoning(cli, tmp_path):
    out = tmp_path / "demo"
    r = cli("run", "configs/sim.yaml", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "ATE RMSE" in r.stdout
    for name in ("trajectory.tum", "groundtruth.tum", "summary.json", "trajectory.png", "config.yaml"):
        assert (out / name).stat().st_size > 0, name
    s = json.loads((out / "summary.json").read_text())
    assert set(s) >= SUMMARY_KEYS
    assert s["steps"] == 1000 and s["particles"] == 100
    # the loop is closed: 100 particles keep the error under a quarter of dead reckoning's
    assert s["ate_rmse_m"] < 0.25 * s["dead_reckoning_ate_rmse_m"]
    t, est = read_tum(out / "trajectory.tum")
    _, gt = read_tum(out / "groundtruth.tum")
    assert len(t) == 1000
    # the summary's ATE is the ATE of the files it wrote (9 decimals in TUM)
    assert abs(np.sqrt(np.mean(np.sum((est[:, :2] - gt[:, :2]) ** 2, 1))) - s["ate_rmse_m"]) < 1e-6


def test_same_seed_same_bytes_other_seed_other_trajectory(cli, tmp_path):
    args = ("--set", "source.steps=150", "--set", "output.sinks.plot=false")
    for name, seed in (("a", 4), ("b", 4), ("c", 5)):
        r = cli("run", "configs/sim.yaml", "--out", str(tmp_path / name), "--set", f"seed={seed}", *args)
        assert r.returncode == 0, r.stderr
    a, b, c = ((tmp_path / n / "trajectory.tum").read_bytes() for n in "abc")
    assert a == b
    assert a != c


def test_unknown_association_on_hidden_ids():
    cfg = load_config("configs/sim.yaml", ["source.hide_ids=true", "filter.association.method=ml",
                                           "source.steps=600", "filter.particles=50", "output.sinks.plot=false"])
    s = run(cfg, progress=False).summary.dump()
    assert s["ate_rmse_m"] < 0.25 * s["dead_reckoning_ate_rmse_m"]


def test_every_motion_model_runs_on_the_simulator():
    for model in ("unicycle", "ackermann"):
        cfg = load_config(None, [f"motion.model={model}", "motion.noise_abs=[0.05, 0.02]",
                                               "motion.noise_rel=[0.1, 0.1]", "source.steps=600",
                                               "filter.particles=50", "output.sinks.plot=false"])
        s = run(cfg, progress=False).summary.dump()
        assert s["ate_rmse_m"] < 0.25 * s["dead_reckoning_ate_rmse_m"], model


def test_eval_cli_reads_back_the_run(cli, tmp_path):
    out = tmp_path / "e"
    assert cli("run", "configs/sim.yaml", "--out", str(out), "--set", "source.steps=100",
               "--set", "output.sinks.plot=false").returncode == 0
    r = cli("eval", str(out / "trajectory.tum"), str(out / "groundtruth.tum"), "--align")
    assert r.returncode == 0, r.stderr
    assert "ATE RMSE" in r.stdout and "RPE" in r.stdout


def test_ctrl_c_ends_the_run_cleanly_with_its_files(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    from conftest import ROOT

    out = tmp_path / "int"
    proc = subprocess.Popen([sys.executable, "-m", "slamcore.cli", "run", "configs/sim.yaml", "--out", str(out),
                             "--set", "source.steps=100000", "--set", "output.sinks.plot=false"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    tum = out / "trajectory.tum"
    growing = out.with_name(out.name + ".partial") / "trajectory.tum"  # the folder is renamed when the run ends
    deadline = time.time() + 60
    while time.time() < deadline and (not growing.exists() or growing.stat().st_size < 2000):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "interrupted" in stdout
    s = json.loads((out / "summary.json").read_text())
    assert s["interrupted"] and s["steps"] == len(tum.read_text().splitlines()) > 0
    from slamcore.record.reader import info

    assert info(out / "run.mcap")["summary"]  # the log was closed: summary section and metadata written


def test_monocular_camera_with_inverse_depth_landmarks_maps_the_points_world():
    """configs/sim_camera_points.yaml shortened: pixels of 3-D points, inverse-depth landmarks through the
    reference's generic path. One seed's ATE varies 5x with the draw (seeds 1-6, 2026-12-17: 0.05-0.41 m against
    0.18-1.98 m dead reckoning), so the thresholds hold for the median over seeds 1-3 (then ATE / dead reckoning
    0.07-0.31, median 0.135; map RMSE median 0.39 m)."""
    ratio, map_rmse = [], []
    for seed in (1, 2, 3):
        cfg = load_config("configs/sim_camera_points.yaml", ["source.steps=300", "filter.particles=128",
                                                             "output.sinks.plot=false", f"seed={seed}"])
        s = run(cfg, progress=False).summary.dump()
        assert s["map_landmarks"] >= 50, (seed, s["map_landmarks"])
        ratio.append(s["ate_rmse_m"] / s["dead_reckoning_ate_rmse_m"])
        map_rmse.append(s["map_rmse_m"])
    assert np.median(ratio) < 0.3 and np.median(map_rmse) < 0.8, (ratio, map_rmse)


def test_the_best_path_follows_fb5s_ancestors_back():
    """A hand-built ancestry: three particles, three steps; pose x = 10 k + j for particle j at step k."""
    from slamcore.evaluate import PathHistory

    h = PathHistory()
    for k, anc in enumerate(([0, 1, 2], [0, 0, 2], [1, 1, 0])):
        h.add(np.column_stack([10.0 * k + np.arange(3), np.zeros(3), np.zeros(3)]), np.array(anc))
    # particle 2 at step 2 was copied from 0, which at step 1 was copied from 0
    assert h.path(2)[:, 0].tolist() == [0.0, 10.0, 22.0]
    assert h.path(0)[:, 0].tolist() == [0.0, 11.0, 20.0]


def test_a_run_writes_the_best_particles_path(cli, tmp_path):
    out = tmp_path / "best"
    r = cli("run", "configs/sim.yaml", "--out", str(out), "--set", "output.best_path=true",
            "--set", "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr
    assert "best particle's path: ATE RMSE" in r.stdout
    s = json.loads((out / "summary.json").read_text())
    t, best = read_tum(out / "best_path.tum")
    _, gt = read_tum(out / "groundtruth.tum")
    assert len(t) == s["steps"] and s["resamples"] > 0
    assert abs(s["best_path_ate_rmse_m"] - np.sqrt(np.mean(np.sum((best[:, :2] - gt[:, :2]) ** 2, 1)))) < 1e-6
    # its shape error is evo's -a on the same files (evo in the test extra)
    from test_evo import evo

    assert s["best_path_se2_aligned_rmse_m"] == pytest.approx(
        evo("evo_ape", "tum", str(out / "groundtruth.tum"), str(out / "best_path.tum"), "-a"), abs=2e-6)
    # one hypothesis from start to end: closed loop like the estimate, and no step longer than the robot moves
    assert s["best_path_ate_rmse_m"] < 0.25 * s["dead_reckoning_ate_rmse_m"]
    assert np.max(np.linalg.norm(np.diff(best[:, :2], axis=0), axis=1)) < 2 * np.max(
        np.linalg.norm(np.diff(gt[:, :2], axis=0), axis=1))
