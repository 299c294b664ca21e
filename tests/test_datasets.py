"""Real data with ground truth (UTIAS MRCLAM, Victoria Park), found through SLAMCORE_DATA.

Short spans, so that CI runs them; they do not skip when CI is set.
"""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from conftest import DATA, dataset, need  # noqa: F401 (DATA and need are imported from here by other tests)

UTIAS = dataset("utias-mrclam", "MRCLAM_Dataset6")
VP = dataset("victoria-park")


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def test_utias_robot1_beats_dead_reckoning(cli, tmp_path):
    out = tmp_path / "u"
    r = cli("run", "configs/utias.yaml", "--out", str(out), "--set", f"source.path={need(UTIAS)}",
            "--set", "source.duration_s=120", "--set", "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr
    s = summary(out)
    # 120 s of robot 1 against Vicon (seed 1, 2026-12-17): aligned 0.111 m, unaligned 0.431 m (the run starts at the
    # first ground-truth pose; the heading error before the first sightings rotates the frame by 6 deg), dead
    # reckoning 0.605 m; map 0.945 m, 0.212 m after the trajectory's alignment; largest jump 0.25 m
    assert s["ate_se2_aligned_rmse_m"] < 0.25 and s["ate_rmse_m"] < s["dead_reckoning_ate_rmse_m"]
    assert s["map_landmarks"] >= 4 and s["map_rmse_m"] < 1.5 and s["map_se2_aligned_rmse_m"] < 0.4
    assert s["max_jump_m"] < 1.0 and abs(s["alignment_rotation_deg"]) < 15


def test_utias_folder_and_its_import_give_the_same_run(cli, tmp_path):
    args = ("--set", f"source.path={need(UTIAS)}", "--set", "source.duration_s=60", "--set", "output.sinks.plot=false")
    mcap = tmp_path / "r1.mcap"
    r = cli("import", "utias", str(UTIAS), "--robot", "1", "-o", str(mcap), "--config", "configs/utias.yaml",
            "--set", "source.duration_s=60")
    assert r.returncode == 0, r.stderr
    assert cli("run", "configs/utias.yaml", "--out", str(tmp_path / "folder"), *args).returncode == 0
    r = cli("replay", str(mcap), "--config", "configs/utias.yaml", "--out", str(tmp_path / "mcap"),
            "--set", "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "folder" / "trajectory.tum").read_bytes() == (tmp_path / "mcap" / "trajectory.tum").read_bytes()
    info = cli("info", str(mcap))
    assert info.returncode == 0 and "/observations" in info.stdout and "kind: utias" in info.stdout


@pytest.mark.parametrize("damage,message", [
    ("missing", "Robot1_Measurement.dat: missing"),
    ("malformed", "Robot1_Odometry.dat: malformed"),
    ("backwards", "time goes backwards"),
])
def test_a_broken_dataset_folder_names_the_file(cli, tmp_path, damage, message):
    folder = tmp_path / "MRCLAM"
    shutil.copytree(need(UTIAS), folder)
    if damage == "missing":
        (folder / "Robot1_Measurement.dat").unlink()
    elif damage == "malformed":
        with open(folder / "Robot1_Odometry.dat", "a") as f:
            f.write("1248444999.0 abc 0.1\n")
    else:
        lines = (folder / "Robot1_Groundtruth.dat").read_text().splitlines()
        lines[10], lines[11] = lines[11], lines[10]
        (folder / "Robot1_Groundtruth.dat").write_text("\n".join(lines) + "\n")
    r = cli("run", "configs/utias.yaml", "--set", f"source.path={folder}")
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and message in lines[0], r.stderr


def test_victoria_park_import_logs_the_raw_laser_scans(cli, tmp_path):
    from foxglove_schemas_protobuf.LaserScan_pb2 import LaserScan
    from mcap.reader import make_reader

    out = tmp_path / "vp.mcap"
    r = cli("import", "victoria-park", str(need(VP)), "-o", str(out), "--config", "configs/victoria_park.yaml",
            "--set", "source.duration_s=30")
    assert r.returncode == 0, r.stderr
    with open(out, "rb") as f:
        scans = [LaserScan.FromString(m.data) for _, c, m in make_reader(f).iter_messages(topics=["/laser/scan"])]
    assert 120 <= len(scans) <= 145  # a scan every ~0.214 s for 30 s
    assert all(len(s.ranges) == 361 and s.end_angle > 3.14 for s in scans)


def test_victoria_park_unknown_association_tracks_gps(cli, tmp_path):
    out = tmp_path / "vp"
    r = cli("run", "configs/victoria_park.yaml", "--out", str(out), "--set", f"source.path={need(VP)}",
            "--set", "source.duration_s=300", "--set", "output.sinks.plot=false", "--set",
            "output.sinks.mcap.particles_every=0")
    assert r.returncode == 0, r.stderr
    s = summary(out)
    # the first 300 s, the laser against GPS, SE(2)-aligned (1.98 m on 2026-12-15): dead reckoning drifts 26 m
    assert s["ate_aligned"] and s["ate_rmse_m"] < 3.0 and s["ate_rmse_m"] < 0.2 * s["dead_reckoning_ate_rmse_m"]
    assert s["max_jump_m"] < 5.0


def test_victoria_park_import_replays_with_the_same_accuracy(cli, tmp_path):
    """The log keeps the GPS reference and the point it measures (the laser), so the replay scores the same."""
    span = ["--set", "source.duration_s=60", "--set", "output.sinks.plot=false"]
    r = cli("run", "configs/victoria_park.yaml", "--out", str(tmp_path / "a"), "--set", f"source.path={need(VP)}",
            *span)
    assert r.returncode == 0, r.stderr
    r = cli("import", "victoria-park", str(need(VP)), "-o", str(tmp_path / "vp.mcap"), "--config",
            "configs/victoria_park.yaml", "--set", "source.duration_s=60")
    assert r.returncode == 0, r.stderr
    r = cli("replay", str(tmp_path / "vp.mcap"), "--config", "configs/victoria_park.yaml", "--out",
            str(tmp_path / "b"), "--set", "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr
    a, b = summary(tmp_path / "a"), summary(tmp_path / "b")
    assert a["ate_rmse_m"] == b["ate_rmse_m"] and a["dead_reckoning_ate_rmse_m"] == b["dead_reckoning_ate_rmse_m"]


def test_gps_fixes_that_outrun_the_wheels_are_dropped():
    """A car rolling at 1 m/s along x with fixes every second; two fixes jump 8 m sideways (multipath) while the
    wheels roll 1 m: those two go, the rest stay. A lasting shift is accepted after the re-anchor time."""
    from slamcore.sources.vehicle import drop_gps_outliers

    t = np.arange(20.0)
    gps = np.column_stack([t, t, np.zeros_like(t)])
    gps[[7, 8], 2] = 8.0
    kept = drop_gps_outliers(gps, rolled=t, max_excess=1.5, reanchor_s=30.0)
    assert list(kept[:, 0]) == [x for x in t if x not in (7, 8)]
    gps[:, 2] = 0.0
    gps[10:, 2] = 8.0  # the fix moves for good
    kept = drop_gps_outliers(gps, rolled=t, max_excess=1.5, reanchor_s=4.5)
    assert list(kept[:, 0]) == [*range(10), *range(14, 20)]


def test_import_then_replay_is_the_run_of_the_same_config(cli, tmp_path):
    """As the README says: import with the run's --config, and replay (with no config: the recorded one) gives the
    run `slamcore run` gives, to the byte."""
    span = ("--set", "source.duration_s=40")
    r = cli("run", "configs/utias.yaml", "-o", str(tmp_path / "run"), "--set", f"source.path={need(UTIAS)}", *span,
            "--set", "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr
    r = cli("import", "utias", str(need(UTIAS)), "--robot", "1", "--config", "configs/utias.yaml", *span,
            "-o", str(tmp_path / "u.mcap"))
    assert r.returncode == 0 and "default config" not in r.stdout, r.stderr
    r = cli("replay", str(tmp_path / "u.mcap"), "-o", str(tmp_path / "replay"), "--set", "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr
    a, b = ((tmp_path / d / "trajectory.tum").read_bytes() for d in ("run", "replay"))
    assert a == b and len(a.splitlines()) > 100
