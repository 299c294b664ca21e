"""ATE, RPE and SE(2) alignment against constructed trajectories with known answers."""

import numpy as np
import pytest

from slamcore.errors import RunError
from slamcore.metrics import align_se2, apply_se2, ate_rmse, body_point, evaluate, max_jump, read_tum, rpe, write_tum


def circle(n=200):
    a = np.linspace(0, 2 * np.pi, n)
    return np.column_stack([5 * np.cos(a), 3 * np.sin(a), a + np.pi / 2])


def test_ate_of_a_constant_offset_is_the_offset():
    gt = circle()
    est = gt + [0.3, 0.4, 0.0]
    assert ate_rmse(est, gt) == pytest.approx(0.5)


def test_alignment_recovers_a_known_transform():
    gt = circle()
    T = np.array([2.0, -1.0, 0.7])
    moved = apply_se2(T, gt)
    back = align_se2(moved, gt)
    assert ate_rmse(apply_se2(back, moved), gt) < 1e-9
    assert back[2] == pytest.approx(-0.7)
    from slamcore.metrics import invert_se2

    back_again = apply_se2(invert_se2(T), moved)
    assert np.allclose(back_again[:, :2], gt[:, :2]) and np.allclose(np.cos(back_again[:, 2] - gt[:, 2]), 1)


def test_rpe_is_zero_for_a_rigidly_moved_trajectory():
    gt = circle()
    tr, rot = rpe(apply_se2(np.array([1.0, 2.0, 0.3]), gt), gt)
    assert tr < 1e-12 and rot < 1e-12


def test_tum_round_trip_and_time_matching(tmp_path):
    gt = circle(50)
    t = np.arange(50) * 0.1
    write_tum(tmp_path / "a.tum", t, gt)
    t2, back = read_tum(tmp_path / "a.tum")
    assert np.allclose(back[:, :2], gt[:, :2]) and np.allclose(np.cos(back[:, 2] - gt[:, 2]), 1)
    ev = evaluate(t2 + 0.005, back, t, gt)
    assert ev.pairs == 50 and ev.ate_rmse_m < 1e-8


def test_malformed_tum_names_the_line(tmp_path):
    p = tmp_path / "bad.tum"
    p.write_text("0 0 0 0 0 0 0 1\n1 2 3\n")
    with pytest.raises(RunError, match="line 2"):
        read_tum(p)


def test_map_rmse_by_id_and_by_nearest_neighbour():
    from slamcore.metrics import map_rmse

    truth = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    est = np.array([[0.3, 0.4], [10.0, 0.0]])
    assert map_rmse(np.array([7, 8]), est, np.array([7, 8, 9]), truth) == (pytest.approx(np.sqrt(0.25 / 2)), 2)
    # ids that are not the survey's (maximum-likelihood association): nearest surveyed landmark
    assert map_rmse(np.array([65536, 65537]), est[::-1], np.array([7, 8, 9]), truth, by_id=False)[0] == pytest.approx(
        np.sqrt(0.25 / 2))


def test_sigma_ellipses_of_a_rotated_covariance():
    from slamcore.metrics import sigma_ellipses

    th = 0.4
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    cov = R @ np.diag([4.0, 1.0]) @ R.T
    major, minor, yaw = sigma_ellipses(cov[None], n_sigma=2.0)
    assert major[0] == pytest.approx(8.0) and minor[0] == pytest.approx(4.0)
    assert np.cos(2 * (yaw[0] - th)) == pytest.approx(1.0)


def test_body_point_of_a_heading_north_pose_lies_to_its_left_and_ahead():
    poses = np.array([[1.0, 2.0, np.pi / 2]])
    # 3 m ahead (north) and 0.5 m left (west)
    np.testing.assert_allclose(body_point(poses, (3.0, 0.5)), [[0.5, 5.0, np.pi / 2]], atol=1e-12)


def test_max_jump_is_the_one_step_excess_over_dead_reckoning():
    dr = np.column_stack([np.arange(10.0), np.zeros(10), np.zeros(10)])
    est = dr.copy()
    assert max_jump(est, dr) == 0.0
    est[6:, 1] += 4.0  # teleports 4 m sideways between steps 5 and 6, moving hypot(1, 4) instead of 1
    assert max_jump(est, dr) == pytest.approx(np.hypot(1.0, 4.0) - 1.0)


def test_relations_errors_are_zero_on_the_truth_and_hand_derived_otherwise(tmp_path):
    from slamcore.metrics import read_relations, relations_errors

    t = np.arange(0.0, 10.0, 0.5)
    truth = np.column_stack([np.cos(t), np.sin(t), t + np.pi / 2])  # a unit circle, facing along it
    # relations between consecutive poses, from the truth itself: dx dy in the first pose's frame, dyaw
    a, b = truth[:-1], truth[1:]
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    d = b[:, :2] - a[:, :2]
    rel = np.column_stack([t[:-1], t[1:], c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1],
                           np.zeros(len(a)), np.zeros(len(a)), np.zeros(len(a)), b[:, 2] - a[:, 2]])
    path = tmp_path / "r.relations"
    np.savetxt(path, rel)
    R = read_relations(path)
    trans, rot = relations_errors(t, truth, R)
    assert np.allclose(trans, 0, atol=1e-12) and np.allclose(rot, 0, atol=1e-12)
    # an estimate whose every step is 10% too long and turns 0.01 rad more: per relation, translation error 10% of
    # the step length (the step's direction is kept) and rotation error 0.01 rad
    est = np.empty_like(truth)
    est[0] = truth[0]
    for i in range(1, len(t)):
        dxl, dyl, dth = R[i - 1, 2:]
        ce, se = np.cos(est[i - 1, 2]), np.sin(est[i - 1, 2])
        est[i] = [est[i - 1, 0] + 1.1 * (ce * dxl - se * dyl), est[i - 1, 1] + 1.1 * (se * dxl + ce * dyl),
                  est[i - 1, 2] + dth + 0.01]
    trans, rot = relations_errors(t, est, R)
    assert np.allclose(trans, 0.1 * np.hypot(R[:, 2], R[:, 3])) and np.allclose(rot, 0.01)


def test_scan_points_put_a_return_where_the_beam_hits():
    from slamcore.metrics import scan_points

    # robot at (1, 2) facing +y; sensor 0.5 m ahead, beams -90..90 deg; the middle beam's 3 m return is at (1, 5.5)
    r = np.full(181, np.inf)
    r[90] = 3.0
    p = scan_points(np.array([1.0, 2.0, np.pi / 2]), r, -np.pi / 2, np.pi / 2, (0.5, 0.0, 0.0))
    assert p.shape == (1, 2) and np.allclose(p, [[1.0, 5.5]])
