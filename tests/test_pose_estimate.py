"""The estimate follows one hypothesis when the particles split (slamcore.pose_estimate), and the NEES is the
textbook quadratic form."""

import json

import numpy as np
import pytest

from slamcore.evaluate import pose_nees
from slamcore.metrics import align_se2, read_tum
from slamcore.pose_estimate import dominant_mode
from slamcore.scheduler import weighted_mean_pose


def two_modes(rng, share_a: float, n: int = 400, gap: float = 12.0):
    """n particles: a fraction share_a of the weight in a cloud about (0, 0, 0.1), the rest about (gap, 0, -0.2)."""
    a = rng.normal([0.0, 0.0, 0.1], [0.3, 0.2, 0.02], (n // 2, 3))
    b = rng.normal([gap, 0.0, -0.2], [0.3, 0.2, 0.02], (n // 2, 3))
    w = np.concatenate([np.full(n // 2, share_a), np.full(n // 2, 1 - share_a)]) * rng.uniform(0.5, 1.5, n)
    return np.vstack([a, b]), np.log(w), w


def test_a_bimodal_set_gives_the_heavier_modes_weighted_mean_and_covariance(rng):
    pose, log_w, w = two_modes(rng, share_a=0.6)
    est = dominant_mode(pose, log_w, radius=2.0)
    a, wa = pose[:200], w[:200] / w[:200].sum()
    mean = np.array([wa @ a[:, 0], wa @ a[:, 1], np.arctan2(wa @ np.sin(a[:, 2]), wa @ np.cos(a[:, 2]))])
    # the other mode's particles lie 6 kernel widths away: exp(-18) of their weight; the kernel over mode A's
    # own 0.3 m x 0.2 m spread moves the mean by a few mm and shrinks the covariance by under 3%
    np.testing.assert_allclose(est.pose, mean, atol=0.01)
    d = a - mean
    np.testing.assert_allclose(est.cov, (d * wa[:, None]).T @ d, rtol=0.05, atol=5e-4)  # atol: off-diagonals
    assert est.share == pytest.approx(w[:200].sum() / w.sum(), rel=0.05)
    # the weighted mean of all of them lies between the modes, 4 to 5 m from both
    whole = weighted_mean_pose(pose, log_w)
    assert 4.0 < np.hypot(*(whole[:2] - mean[:2])) < 6.0


def test_when_the_weight_moves_to_the_other_mode_the_estimate_moves_with_the_best_particle(rng):
    pose, log_w, w = two_modes(rng, share_a=0.3)
    est = dominant_mode(pose, log_w, radius=2.0)
    assert est.pose[0] > 10.0 and est.share > 0.6


def test_one_mode_narrower_than_the_radius_gives_the_weighted_mean(rng):
    pose = rng.normal([3.0, -1.0, np.pi - 0.01], [0.2, 0.2, 0.03], (300, 3))
    pose[:, 2] = np.angle(np.exp(1j * pose[:, 2]))  # headings on both sides of +-pi
    log_w = rng.normal(0, 1, 300)
    est = dominant_mode(pose, log_w, radius=5.0)
    np.testing.assert_allclose(est.pose, weighted_mean_pose(pose, log_w), atol=2e-3)  # h = 25 sigma
    assert est.share > 0.99 and abs(abs(est.pose[2]) - np.pi) < 0.05
    assert est.cov[2, 2] < 0.01  # the heading spread is wrapped: 0.03 rad, not 2 pi
    np.testing.assert_allclose(est.cov, est.cov.T)
    assert np.all(np.linalg.eigvalsh(est.cov) > 0)


def test_the_estimate_moves_continuously_with_a_particle(rng):
    """A hard window jumps when a particle crosses its edge; the kernel's estimate moves by at most a share of
    the particle's own move."""
    pose, log_w, _ = two_modes(rng, share_a=0.6, gap=4.0)
    before = dominant_mode(pose, log_w, radius=1.0).pose
    for k in range(300, 400, 7):  # particles of the lighter mode, moved 2 cm each
        moved = pose.copy()
        moved[k, 0] -= 0.02
        after = dominant_mode(moved, log_w, radius=1.0).pose
        assert np.hypot(*(after[:2] - before[:2])) < 0.02 * 0.05


def test_nees_is_the_quadratic_form_by_hand():
    est = np.array([[1.0, 2.0, 0.1], [0.0, 0.0, np.pi - 0.05]])
    truth = np.array([[0.5, 2.0, 0.0], [0.0, 0.3, -np.pi + 0.05]])
    covs = [np.diag([0.25, 1.0, 0.01]), np.diag([1.0, 0.09, 0.01]), None]
    # step 1: 0.5^2/0.25 + 0 + 0.1^2/0.01 = 2; step 2: 0 + 0.3^2/0.09 + (-0.1)^2/0.01 = 2 (heading wrapped)
    np.testing.assert_allclose(pose_nees(est, truth, covs[:2]), [2.0, 2.0])
    assert len(pose_nees(est, truth, [np.zeros((3, 3)), None])) == 0  # a collapsed cloud is left out


def test_a_run_reports_the_alignment_its_files_give(cli, tmp_path):
    out = tmp_path / "r"
    r = cli("run", "configs/sim.yaml", "--set", "steps=150", "--set", "output.plot=false", "--out", str(out))
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    _, est = read_tum(out / "trajectory.tum")
    _, gt = read_tum(out / "groundtruth.tum")
    T = align_se2(est, gt)
    assert s["alignment_rotation_deg"] == pytest.approx(np.degrees(T[2]), abs=1e-3)
    assert s["ate_se2_aligned_rmse_m"] <= s["ate_rmse_m"]
    assert s["pose_nees_mean"] > 0 and s["pose_nees_median"] > 0
    assert s["map_se2_aligned_rmse_m"] is not None
