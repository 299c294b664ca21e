"""`slamcore smooth` (issue 30): the association ids a run logs, and the factor graph solved on them."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from conftest import dataset, need, run_cli

if os.environ.get("CI"):  # the [test] extra installs GTSAM: in CI a missing one fails instead of skipping
    import gtsam
else:
    gtsam = pytest.importorskip("gtsam")

from slamcore.errors import ConfigError  # noqa: E402
from slamcore.models.motion import Unicycle  # noqa: E402
from slamcore.models.range_bearing import RangeBearing  # noqa: E402
from slamcore.record.reader import association_ids, read_log  # noqa: E402
from slamcore.smooth import RunInputs, gtsam_module, mount_of, relative_motion, solve  # noqa: E402

UTIAS = dataset("utias-mrclam", "MRCLAM_Dataset6")


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory) -> Path:
    """A short run of configs/sim.yaml (known truth, known association), smoothed once; the association lines
    are off (`associations_every: 0`), the ids are logged all the same."""
    out = tmp_path_factory.mktemp("sim") / "run"
    r = run_cli("run", "configs/sim.yaml", "--set", "source.steps=300", "--set", "filter.particles=30",
                "--set", "output.sinks.plot.enabled=false", "--set", "output.sinks.mcap.associations_every=0",
                "--out", str(out))
    assert r.returncode == 0, r.stderr
    r = run_cli("smooth", str(out))
    assert r.returncode == 0, r.stderr
    assert len(r.stdout.strip().splitlines()) == 1 and r.stdout.startswith("smoothed ATE")
    assert "; 300 poses," in r.stdout  # the steps' poses, as trajectory_smoothed.tum holds them
    return out


@pytest.fixture
def small_run(tmp_path) -> Path:
    """A 20-step run of configs/sim.yaml: what the bad-input tests change, each its own copy."""
    out = tmp_path / "small"
    r = run_cli("run", "configs/sim.yaml", "--set", "source.steps=20", "--set", "filter.particles=5", "--set",
                "output.sinks.plot.enabled=false", "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out


def _one_line(r, code: int, *words: str) -> None:
    assert r.returncode == code and len(r.stderr.strip().splitlines()) == 1, (r.returncode, r.stderr)
    assert all(w in r.stderr for w in words), r.stderr


def test_relative_motion_is_the_readings_composed_and_their_covariance_to_first_order():
    """Mean: eq. 2 composed; covariance: J diag(var) J^T with J the finite-difference Jacobian of that mean
    with respect to every reading's (u1, u2), an independent derivation of FB1's closed form."""
    motion = Unicycle(noise_abs=(0.02, 0.03), noise_rel=(0.1, 0.2))
    u = np.array([[1.0, 0.3, 0.2], [0.8, -0.5, 0.3], [1.2, 0.9, 0.25]])

    def composed(readings: np.ndarray) -> np.ndarray:
        pose = np.zeros(3)
        for ds, dth in zip(*motion.displacement(readings), strict=True):
            a = pose[2] + 0.5 * dth
            pose = pose + np.array([ds * np.cos(a), ds * np.sin(a), dth])
        return pose

    mean, cov = relative_motion(motion, u)
    np.testing.assert_allclose(mean, composed(u), atol=1e-12)
    cols = []
    for r in range(len(u)):
        for j in range(2):
            d = np.zeros_like(u)
            d[r, j] = 1e-6
            cols.append((composed(u + d) - composed(u - d)) / 2e-6)
    J = np.array(cols).T
    var = (motion.control_std(u) ** 2).reshape(-1)
    np.testing.assert_allclose(cov, J @ np.diag(var) @ J.T, rtol=1e-6, atol=1e-12)


def test_exact_measurements_give_the_exact_solution_offset_sensor():
    """Two steps of 1 m straight, a sensor mounted off-centre and turned, two landmarks seen exactly from both
    poses: the graph's minimum is the truth (zero residual), from a guess 0.3 m and 0.1 rad off."""
    motion = Unicycle()
    sensor = RangeBearing(sigma_range=0.1, sigma_bearing_deg=1.0, offset=(0.5, 0.2, 0.1))
    truth = np.array([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    lms = np.array([[3.0, 1.5], [2.5, -2.0]])
    z = [sensor.predict(p[None, :], lms) for p in truth]
    run = RunInputs(np.array([1.0, 2.0]), [np.array([[1.0, 0.0, 1.0]])] * 2, z, [np.array([7, 9])] * 2,
                    [("new", "new"), ("matched", "matched")], truth + [0.3, -0.2, 0.1], np.zeros(3), truth)
    sol = solve(run, motion, sensor)
    np.testing.assert_allclose(sol.poses, truth, atol=1e-6)
    assert sol.landmark_ids.tolist() == [7, 9]
    np.testing.assert_allclose(sol.landmarks, lms, atol=1e-6)


def test_logged_ids_are_the_simulators_under_known_association(sim_run):
    """Under `association: known` every matched, new or gated observation's logged id is the simulator's id of
    that observation; some are new and most matched."""
    from slamcore.record.reader import info

    assert "/slam/associations" not in {t["topic"] for t in info(sim_run / "run.mcap")["topics"]}
    log = read_log(sim_run / "run.mcap")
    steps = list(log.steps())
    logged = association_ids(sim_run / "run.mcap")
    assert [a.step for a in logged] == list(range(len(steps)))
    status = [s for a in logged for s in a.status]
    assert status.count("new") >= 10 and status.count("matched") > 10 * status.count("new")
    for a, step in zip(logged, steps, strict=True):
        used = np.array([s != "ignored" for s in a.status], bool)
        np.testing.assert_array_equal(a.ids[used], np.asarray(step.ids)[used])


def test_smoothed_beats_the_filter_on_the_simulator(sim_run):
    """Against the simulator's truth: the smoothed trajectory is better than the filter's aligned and unaligned,
    and close to the truth (measured 0.006 m aligned, 0.08 m unaligned, filter 0.011 and 0.25, on 300 steps at 30
    particles; the bounds are 3x that); the map too (0.02 m aligned, filter's 0.03)."""
    s = json.loads((sim_run / "summary.json").read_text())
    sm = s["smoothed"]
    assert sm["filter"]["ate_rmse_m"] == pytest.approx(s["ate_rmse_m"], rel=1e-6)
    assert sm["ate_se2_aligned_rmse_m"] < sm["filter"]["ate_se2_aligned_rmse_m"]
    assert sm["ate_rmse_m"] < sm["filter"]["ate_rmse_m"]
    assert sm["ate_se2_aligned_rmse_m"] < 0.02 and sm["ate_rmse_m"] < 0.25
    assert sm["map_se2_aligned_rmse_m"] < 0.06 and sm["map_landmarks"] == sm["landmarks"]
    assert len(np.loadtxt(sim_run / "trajectory_smoothed.tum", comments="#")) == s["steps"]
    from slamcore.smoothed_fields import SMOOTHED_FIELDS

    assert set(sm) == set(SMOOTHED_FIELDS) - {"rel_trans_m", "rel_rot_deg", "relations"}  # summary.md: the keys
    assert sm["poses"] == s["steps"]
    rows = (sim_run / "map_smoothed.csv").read_text().splitlines()
    assert rows[0] == "id,x,y" and len(rows) == sm["landmarks"] + 1


def test_bad_input_is_one_line(tmp_path, sim_run):
    r = run_cli("smooth", str(tmp_path))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "not a run's folder" in r.stderr
    old = tmp_path / "old"
    r = run_cli("run", "configs/sim.yaml", "--set", "source.steps=20", "--set", "filter.particles=5", "--set",
                "output.sinks.plot.enabled=false", "--set", "output.sinks.mcap.association_ids=false",
                "--out", str(old))
    assert r.returncode == 0, r.stderr
    r = run_cli("smooth", str(old))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "association_ids" in r.stderr
    mcap = old / "run.mcap"
    fix = f"slamcore replay {mcap} --set output.sinks.mcap.association_ids=true --out NEW"
    assert fix in r.stderr  # the command the line says works: replay keeps the recorded config's false otherwise
    r = run_cli("replay", str(mcap), "--out", str(tmp_path / "plain"))
    assert r.returncode == 0 and run_cli("smooth", str(tmp_path / "plain")).returncode == 2
    r = run_cli(*fix.split()[1:-1], str(tmp_path / "new"))
    assert r.returncode == 0, r.stderr
    r = run_cli("smooth", str(tmp_path / "new"))
    assert r.returncode == 0, r.stderr
    r = run_cli("smooth", str(sim_run), "--set", "measurement.sigma_rang=0.05")  # before anything is written
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "sigma_rang" in r.stderr


def test_camera_and_missing_gtsam_are_one_line(monkeypatch):
    from slamcore.models.camera import Camera

    with pytest.raises(ConfigError, match="2-D point landmarks"):
        mount_of(Camera(), "run.mcap")
    monkeypatch.setitem(__import__("sys").modules, "gtsam", None)
    with pytest.raises(ConfigError, match=r"slamcore\[smooth\]"):
        gtsam_module()


def test_utias_robot1_smoothed_beats_the_filter(tmp_path):
    """Real data: the first 300 s of UTIAS D6 robot 1 (Vicon truth): the smoothed aligned ATE is below the
    filter's, and its map nearer the survey (measured at 30 particles, seed 1: aligned ATE 0.179 m against the
    filter's 0.203 m, map 0.28 m against 0.48 m); with the fitted bearing noise it is lower again (0.140 m)."""
    need(UTIAS)
    out = tmp_path / "utias"
    r = run_cli("run", "configs/utias.yaml", "--set", "source.duration_s=300", "--set", "filter.particles=30",
                "--set", "output.sinks.plot.enabled=false", "--out", str(out))
    assert r.returncode == 0, r.stderr
    r = run_cli("smooth", str(out), "--json")
    assert r.returncode == 0, r.stderr
    sm = json.loads(r.stdout)
    fitted = run_cli("smooth", str(out), "--json", "--set", "measurement.sigma_bearing_deg=0.5")
    assert fitted.returncode == 0, fitted.stderr
    fitted = json.loads(fitted.stdout)  # the bearing noise fitted (0.5 deg) in place of the filter's inflated 3
    assert fitted["overrides"] == ["measurement.sigma_bearing_deg=0.5"]
    assert fitted["ate_se2_aligned_rmse_m"] < sm["ate_se2_aligned_rmse_m"]
    filt = json.loads((out / "summary.json").read_text())
    assert sm["ate_se2_aligned_rmse_m"] < sm["filter"]["ate_se2_aligned_rmse_m"]
    assert sm["map_se2_aligned_rmse_m"] < filt["map_se2_aligned_rmse_m"]


@pytest.mark.parametrize("name", ["trajectory_smoothed.tum", "summary.json", "map_smoothed.csv"])
def test_an_output_that_is_a_link_is_refused_and_the_file_outside_kept(tmp_path, small_run, name):
    """Rule 1 (docs/reliability.md): an output that is a symbolic link out of the folder is never written
    through; nothing is written at all."""
    outside = tmp_path / "precious.txt"
    outside.write_text("mine\n")
    target = small_run / name
    before = target.read_bytes() if target.is_file() else None
    target.unlink(missing_ok=True)
    target.symlink_to(outside)
    r = run_cli("smooth", str(small_run))
    _one_line(r, 2, name, "symbolic link")
    assert outside.read_text() == "mine\n" and target.is_symlink()
    assert not any((small_run / n).exists() for n in ("trajectory_smoothed.tum", "map_smoothed.csv") if n != name)
    if before is not None:
        target.unlink()
        target.write_bytes(before)


def test_a_users_file_of_an_outputs_name_is_refused(small_run):
    (small_run / "trajectory_smoothed.tum").write_text("# my own\n")
    r = run_cli("smooth", str(small_run))
    _one_line(r, 2, "trajectory_smoothed.tum", "not a file slamcore wrote")
    assert (small_run / "trajectory_smoothed.tum").read_text() == "# my own\n"
    assert "smoothed" not in json.loads((small_run / "summary.json").read_text())


def test_outputs_join_the_manifest_so_the_folder_stays_a_runs(small_run):
    """Smoothing twice works (its own files are slamcore's), the manifest lists them, and a run may replace the
    smoothed folder (`--out` of a marked folder holding only slamcore's files)."""
    from slamcore.outdir import manifest

    for _ in range(2):
        r = run_cli("smooth", str(small_run))
        assert r.returncode == 0, r.stderr
    assert {"trajectory_smoothed.tum", "map_smoothed.csv", "summary.json"} <= manifest(small_run)
    r = run_cli("run", "configs/sim.yaml", "--set", "source.steps=5", "--set", "filter.particles=5", "--set",
                "output.sinks.plot.enabled=false", "--out", str(small_run))
    assert r.returncode == 0, r.stderr
    assert not (small_run / "trajectory_smoothed.tum").exists()


@pytest.mark.parametrize(("name", "text", "words"), [
    ("summary.json", '{"steps": 3', ("summary.json", "JSONDecodeError")),
    ("summary.json", "[1, 2]", ("summary.json", "list")),
    ("trajectory.tum", "garbage here\n", ("trajectory.tum", "not a number")),
    ("trajectory.tum", "1 nan 0 0 0 0 0 1\n", ("trajectory.tum",)),
])
def test_damaged_input_is_exit_2_before_anything_is_written(small_run, name, text, words):
    (small_run / name).write_text(text)
    r = run_cli("smooth", str(small_run))
    _one_line(r, 2, *words)
    assert not (small_run / "trajectory_smoothed.tum").exists() and not (small_run / "map_smoothed.csv").exists()
    assert (small_run / name).read_text() == text


def test_set_takes_only_the_smoothers_models(sim_run):
    for key in ("filter.particles=10", "source.steps=5", "particles=3"):
        r = run_cli("smooth", str(sim_run), "--set", key)
        _one_line(r, 2, f"--set {key.split('=')[0]}:", "motion.* or measurement.*")
    r = run_cli("smooth", str(sim_run), "--set", "measurement.sigma_range=-1")
    _one_line(r, 2, "--set measurement.sigma_range:")
    assert "recorded config" not in r.stderr


def test_relations_score_both_trajectories(tmp_path, sim_run):
    """`--relations FILE` (ACES has no ground-truth trajectory): relations made from the simulator's truth, every
    10th pose to the one 10 steps on; the figures are `relations_errors`' on the written files, and the smoothed
    trajectory's relations are nearer the truth than the filter's."""
    import shutil

    from slamcore.metrics import read_relations, read_tum, relations_errors

    run = tmp_path / "run"
    shutil.copytree(sim_run, run, symlinks=True)
    t, truth = read_tum(run / "groundtruth.tum")
    rows = []
    for i in range(0, len(t) - 10, 10):
        a, b = truth[i], truth[i + 10]
        c, s = np.cos(a[2]), np.sin(a[2])
        dx, dy = b[0] - a[0], b[1] - a[1]
        rows.append(f"{t[i]} {t[i + 10]} {c * dx + s * dy} {-s * dx + c * dy} 0 0 0 {b[2] - a[2]}")
    rel = tmp_path / "sim.relations"
    rel.write_text("\n".join(rows) + "\n")
    r = run_cli("smooth", str(run), "--relations", str(rel))
    assert r.returncode == 0, r.stderr
    assert f"relations ({len(rows)}) smoothed" in r.stdout
    sm = json.loads((run / "summary.json").read_text())["smoothed"]
    for block, name in ((sm, "trajectory_smoothed.tum"), (sm["filter"], "trajectory.tum")):
        trans, rot = relations_errors(*read_tum(run / name), read_relations(rel))
        assert block["relations"] == len(rows) == len(trans)
        assert block["rel_trans_m"] == pytest.approx(trans.mean(), abs=1e-6)
        assert block["rel_rot_deg"] == pytest.approx(np.rad2deg(rot).mean(), abs=1e-4)
    assert sm["rel_trans_m"] < sm["filter"]["rel_trans_m"]
    rel.write_text("1 2 3\n")
    r = run_cli("smooth", str(run), "--relations", str(rel))
    _one_line(r, 2, "sim.relations")


def test_a_solve_without_progress_or_diverged_is_no_result():
    """No lower error than at the filter's estimate, or poses 1e11 m off a 10 m trajectory: exit 1 (RunError),
    not a figure; a solve that lowered the error and stayed near passes."""
    from slamcore.errors import RunError
    from slamcore.smooth import Solution, check_solution

    filt = np.column_stack([np.linspace(0, 10, 11), np.zeros(11), np.zeros(11)])
    ok = {"initial_error": 10.0, "final_error": 2.0, "iterations": 5}
    check_solution(Solution(filt + 0.5, np.zeros(0), np.zeros((0, 2)), ok), filt)
    with pytest.raises(RunError, match="no progress"):
        check_solution(Solution(filt, np.zeros(0), np.zeros((0, 2)), {**ok, "final_error": 10.0}), filt)
    far = filt.copy()
    far[5, 0] = 1e11
    with pytest.raises(RunError, match="diverged"):
        check_solution(Solution(far, np.zeros(0), np.zeros((0, 2)), ok), filt)


def test_a_gps_figure_is_printed_once():
    """Against GPS in its own frame (Victoria Park) the ATE is aligned already: one figure, said so (measured on
    120 s of Victoria Park: `smoothed ATE 0.950 m (aligned to GPS), filter 0.915 m (aligned to GPS); ...`)."""
    from slamcore.commands.smooth import _ate

    assert _ate({"ate_aligned": True, "ate_rmse_m": 1.23, "ate_se2_aligned_rmse_m": 1.23}) == "1.230 m (aligned to GPS)"
    assert _ate({"ate_aligned": False, "ate_rmse_m": 0.5, "ate_se2_aligned_rmse_m": 0.1}) == "0.500 m (aligned 0.100 m)"
