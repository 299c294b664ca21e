"""The estimate follows one hypothesis when the particles split (slamcore.pose_estimate), and the NEES is the
textbook quadratic form."""

import json

import numpy as np
import pytest

from slamcore.evaluate import pose_nees
from slamcore.metrics import align_se2, read_tum
from slamcore.pose_estimate import clusters, dominant_cluster, weighted_mean_pose


def two_modes(rng, share_a: float, n: int = 400, gap: float = 12.0):
    """n particles: a fraction share_a of the weight in a cloud about (0, 0, 0.1), the rest about (gap, 0, -0.2)."""
    a = rng.normal([0.0, 0.0, 0.1], [0.3, 0.2, 0.02], (n // 2, 3))
    b = rng.normal([gap, 0.0, -0.2], [0.3, 0.2, 0.02], (n // 2, 3))
    w = np.concatenate([np.full(n // 2, share_a), np.full(n // 2, 1 - share_a)]) * rng.uniform(0.5, 1.5, n)
    return np.vstack([a, b]), np.log(w), w


def test_a_bimodal_set_gives_the_heavier_clusters_weighted_mean_and_covariance(rng):
    pose, log_w, w = two_modes(rng, share_a=0.6)
    est = dominant_cluster(pose, log_w, link=2.0)
    a, wa = pose[:200], w[:200] / w[:200].sum()
    mean = np.array([wa @ a[:, 0], wa @ a[:, 1], np.arctan2(wa @ np.sin(a[:, 2]), wa @ np.cos(a[:, 2]))])
    np.testing.assert_allclose(est.pose, mean, atol=1e-12)
    d = a - mean
    np.testing.assert_allclose(est.cov, (d * wa[:, None]).T @ d, atol=1e-12)
    assert est.share == pytest.approx(w[:200].sum() / w.sum(), rel=1e-12)
    # the weighted mean of all of them lies between the modes, 4 to 6 m from both
    whole = weighted_mean_pose(pose, log_w)
    assert 4.0 < np.hypot(*(whole[:2] - mean[:2])) < 6.0


def test_the_heavier_cluster_wins_over_the_single_best_particle(rng):
    pose, log_w, w = two_modes(rng, share_a=0.4)
    log_w[0] = np.log(w.max() * 10)  # the best particle is in mode A, but B holds more weight
    assert w[200:].sum() > np.exp(log_w[:200]).sum()
    est = dominant_cluster(pose, log_w, link=2.0)
    assert est.pose[0] > 10.0 and est.share > 0.5


def test_one_connected_cloud_gives_the_weighted_mean(rng):
    pose = rng.normal([3.0, -1.0, np.pi - 0.01], [0.2, 0.2, 0.03], (300, 3))
    pose[:, 2] = np.angle(np.exp(1j * pose[:, 2]))  # headings on both sides of +-pi
    log_w = rng.normal(0, 1, 300)
    est = dominant_cluster(pose, log_w, link=2.0)
    np.testing.assert_allclose(est.pose, weighted_mean_pose(pose, log_w), atol=1e-12)
    assert est.share == pytest.approx(1.0) and abs(abs(est.pose[2]) - np.pi) < 0.05
    assert est.cov[2, 2] < 0.01  # the heading spread is wrapped: 0.03 rad, not 2 pi
    np.testing.assert_allclose(est.cov, est.cov.T)
    assert np.all(np.linalg.eigvalsh(est.cov) > 0)


def test_clusters_link_through_chains_and_split_at_gaps():
    xy = np.array([[0.0, 0.0], [1.5, 0.1], [3.0, -0.1], [4.4, 0.0], [20.0, 0.0], [21.0, 1.0], [0.0, 9.0]])
    label = clusters(xy, link=1.5)
    assert len(set(label[:4])) == 1  # a chain of steps under the link is one cluster
    assert label[4] == label[5] and len({label[0], label[4], label[6]}) == 3
    assert len(set(clusters(xy + 1000.3, link=1.5)[:4])) == 1  # wherever the cells fall


def test_nees_is_the_quadratic_form_by_hand():
    est = np.array([[1.0, 2.0, 0.1], [0.0, 0.0, np.pi - 0.05]])
    truth = np.array([[0.5, 2.0, 0.0], [0.0, 0.3, -np.pi + 0.05]])
    covs = [np.diag([0.25, 1.0, 0.01]), np.diag([1.0, 0.09, 0.01]), None]
    # step 1: 0.5^2/0.25 + 0 + 0.1^2/0.01 = 2; step 2: 0 + 0.3^2/0.09 + (-0.1)^2/0.01 = 2 (heading wrapped)
    np.testing.assert_allclose(pose_nees(est, truth, covs[:2]), [2.0, 2.0])
    assert len(pose_nees(est, truth, [np.zeros((3, 3)), None])) == 0  # a collapsed cloud is left out


def test_a_run_reports_the_alignment_its_files_give(cli, tmp_path):
    out = tmp_path / "r"
    r = cli("run", "configs/sim.yaml", "--set", "steps=150", "--set", "output.sinks.plot=false", "--out", str(out))
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    _, est = read_tum(out / "trajectory.tum")
    _, gt = read_tum(out / "groundtruth.tum")
    T = align_se2(est, gt)
    assert s["alignment_rotation_deg"] == pytest.approx(np.degrees(T[2]), abs=1e-3)
    assert s["ate_se2_aligned_rmse_m"] <= s["ate_rmse_m"]
    assert s["pose_nees_mean"] > 0 and s["pose_nees_median"] > 0
    assert s["map_se2_aligned_rmse_m"] is not None


def test_the_image_labelling_of_clusters_is_the_cell_graphs(monkeypatch):
    """`clusters` labels an image of the occupied cells (OpenCV's connected components) where it fits, else links
    the cells as a graph (union-find): both give the same labels, numbered by each cluster's first cell."""
    from slamcore import pose_estimate

    rng = np.random.default_rng(7)
    for _ in range(200):
        k, n, link = rng.integers(1, 6), rng.integers(1, 400), rng.uniform(0.2, 2.0)
        centres = rng.uniform(-20, 20, (k, 2))
        xy = centres[rng.integers(0, k, n)] + rng.normal(0, rng.uniform(0.1, 3.0), (n, 2))
        image = clusters(xy, link)
        monkeypatch.setattr(pose_estimate, "CLUSTER_IMAGE", 0)  # the graph, always
        graph = clusters(xy, link)
        monkeypatch.undo()
        np.testing.assert_array_equal(image, graph)
        first = [np.flatnonzero(image == c) for c in range(image.max() + 1)]
        cells = np.floor(xy / link)
        keys = [min(map(tuple, cells[i])) for i in first]  # each cluster's first cell (x, then y)
        assert keys == sorted(keys)
