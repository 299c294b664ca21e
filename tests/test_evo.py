"""Every run's figures reproduce with evo (a dependency of the test extra) and `slamcore eval` from the files the
run writes (issue 18, item 1): the simulator and UTIAS (truth at every step), Victoria Park (GPS fixes of their
own times, measuring the laser's mount, position only). slamcore's RPE is evo_rpe's `--all_pairs`."""

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_datasets import UTIAS, VP, need

from slamcore.metrics import POSITION_ONLY, read_tum

LIGHT = ("--set", "output.sinks.mcap=false", "--set", "output.sinks.plot=false")


def evo(tool: str, *args: str) -> float:
    """The RMSE that an evo command line prints."""
    exe = Path(sys.executable).with_name(tool)
    r = subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    return float(re.search(r"rmse\s+([0-9.]+)", r.stdout)[1])


def slamcore_eval(cli, *args: str) -> dict[str, float]:
    r = cli("eval", *args)
    assert r.returncode == 0, r.stderr
    found = {"ate": float(re.search(r"ATE RMSE: ([0-9.]+)", r.stdout)[1])}
    m = re.search(r"RPE \(delta \d+, all pairs\): ([0-9.]+) m", r.stdout)
    if m:
        found["rpe"] = float(m[1])
    return found


@pytest.mark.parametrize("name", ["sim", "utias"])
def test_evo_and_eval_reproduce_the_summary_with_truth_at_every_step(cli, tmp_path, name):
    out = tmp_path / name
    args = ("--set", "steps=300") if name == "sim" else ("--set", f"source.path={need(UTIAS)}",
                                                         "--set", "source.duration_s=120")
    r = cli("run", f"configs/{name}.yaml", "--out", str(out), *args, *LIGHT)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    gt, est = str(out / "groundtruth.tum"), str(out / "trajectory.tum")
    # the files round positions to 1e-9 m and times to 1e-6 s
    assert evo("evo_ape", "tum", gt, est) == pytest.approx(s["ate_rmse_m"], abs=2e-6)
    assert evo("evo_ape", "tum", gt, est, "-a") == pytest.approx(s["ate_se2_aligned_rmse_m"], abs=2e-6)
    ours = slamcore_eval(cli, est, gt, "--delta", "5")
    assert ours["ate"] == pytest.approx(s["ate_rmse_m"], abs=1e-4)  # printed to 0.1 mm
    assert ours["rpe"] == pytest.approx(evo("evo_rpe", "tum", gt, est, "--all_pairs", "--delta", "5",
                                            "--delta_unit", "f"), abs=1e-4)
    assert slamcore_eval(cli, est, gt, "--align")["ate"] == pytest.approx(s["ate_se2_aligned_rmse_m"], abs=1e-4)


def test_victoria_park_gps_figure_reproduces_from_the_run_files(cli, tmp_path):
    out = tmp_path / "vp"
    r = cli("run", "configs/victoria_park.yaml", "--out", str(out), "--set", f"source.path={need(VP)}",
            "--set", "source.duration_s=100", *LIGHT)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["ate_aligned"]  # GPS has a frame of its own: the figure of record is aligned
    gt, at_ref, est = (str(out / f) for f in ("groundtruth.tum", "trajectory_at_reference.tum", "trajectory.tum"))
    header = Path(gt).read_text().splitlines()[:2]
    assert header[0].startswith(POSITION_ONLY)
    point = re.search(r"--point (\S+)", header[1])[1]
    assert point == "3.78,0.5"  # the laser's mount, which the ACFR vehicle model tracks
    # the truth is the GPS fixes the run scored: inside the run's span, at their own times, every heading zero
    t_est, _ = read_tum(est)
    t_gt, truth = read_tum(gt)
    assert t_est[0] <= t_gt[0] and t_gt[-1] <= t_est[-1] and len(t_gt) > 100
    assert np.all(truth[:, 2] == 0)
    assert evo("evo_ape", "tum", gt, at_ref, "-a") == pytest.approx(s["ate_rmse_m"], abs=2e-6)
    ours = slamcore_eval(cli, est, gt, "--point", point, "--interpolate", "--align")
    assert ours["ate"] == pytest.approx(s["ate_rmse_m"], abs=1e-4) and "rpe" not in ours
    # without the point and the interpolation the figure is a different one: the options are what reproduce it
    assert abs(slamcore_eval(cli, est, gt, "--align", "--max-dt", "0.2")["ate"] - s["ate_rmse_m"]) > 0.05
