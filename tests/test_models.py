"""Model equations against finite differences and their own inverses."""

import numpy as np
import pytest

from conftest import numeric_jacobian
from slamcore.models import Ackermann, DiffDrive, RangeBearing, Unicycle
from slamcore.models.motion import compose, pose_jacobians


@pytest.mark.parametrize("offset", [(0, 0, 0), (0.4, -0.2, 0.3)])
def test_range_bearing_jacobians_match_finite_differences(offset):
    m = RangeBearing(offset=offset)
    pose, lm = np.array([1.0, -2.0, 0.7]), np.array([4.0, 1.5])
    _, Hs, Hm = m.jacobians(pose, lm)
    assert np.allclose(Hs, numeric_jacobian(lambda p: m.predict(p, lm), pose), atol=1e-7)
    assert np.allclose(Hm, numeric_jacobian(lambda q: m.predict(pose, q), lm), atol=1e-7)


def test_range_bearing_inverse_inverts_predict():
    m = RangeBearing(offset=(0.4, -0.2, 0.3))
    pose, lm = np.array([1.0, -2.0, 0.7]), np.array([4.0, 1.5])
    z = m.predict(pose, lm)
    back, G = m.inverse(pose, z)
    assert np.allclose(back, lm)
    assert np.allclose(G, numeric_jacobian(lambda zz: m.inverse(pose, zz)[0], z), atol=1e-7)


@pytest.mark.parametrize("model,u", [(DiffDrive(), [0.1, 0.13, 0.05]), (Unicycle(), [1.2, 0.4, 0.05]),
                                     (Ackermann(), [3.0, 0.12, 0.05]),
                                     (Unicycle(scale=(0.9, 0.85)), [1.2, 0.4, 0.05])])
def test_displacement_jacobian_and_inverse(model, u):
    u = np.array(u)
    J = model.displacement_jacobian(u)
    num = numeric_jacobian(lambda uu: np.array(model.displacement(np.concatenate([uu, u[2:]]))), u[:2])
    assert np.allclose(J, num, atol=1e-6)
    ds, dth = model.displacement(u)
    assert np.allclose(model.controls(np.array(ds), np.array(dth), u[2]), u)


def test_pose_jacobians_match_finite_differences():
    pose, ds, dth = np.array([0.5, 0.2, 2.9]), 0.3, 0.2
    G, W = pose_jacobians(pose, ds, dth)
    assert np.allclose(G, numeric_jacobian(lambda p: compose(p, ds, dth), pose), atol=1e-7)
    assert np.allclose(W, numeric_jacobian(lambda d: compose(pose, d[0], d[1]), np.array([ds, dth])), atol=1e-7)


def test_diff_drive_is_the_papers_eq2():
    # n_l = 0.1, n_r = 0.3, b = 0.5: delta_s = 0.2, delta_theta = 0.4, heading at the midpoint 0.2
    ds, dth = DiffDrive(track_width=0.5).displacement(np.array([0.1, 0.3, 0.0]))
    assert np.isclose(ds, 0.2) and np.isclose(dth, 0.4)
    assert np.allclose(compose(np.zeros(3), ds, dth), [0.2 * np.cos(0.2), 0.2 * np.sin(0.2), 0.4])


def test_visible_agrees_with_in_view_of_the_prediction(rng):
    for fov in (90.0, 180.0, 270.0, 360.0):
        m = RangeBearing(offset=(0.4, -0.2, 0.3), fov_deg=fov, max_range=8.0, min_range=0.5)
        pose = np.array([1.0, -2.0, 0.7])
        lm = rng.uniform(-12, 12, (20000, 2))
        a = m.in_view(m.predict(pose, lm))
        b = m.visible(pose[0], pose[1], pose[2], lm[:, 0], lm[:, 1])
        assert np.array_equal(a, b) and 0 < a.sum() < len(lm)


def test_wrap_angle_range():
    from slamcore.models import wrap_angle

    a = np.array([-3 * np.pi, -np.pi, -1.0, 0.0, np.pi, 3 * np.pi / 2, 7.0, 101.0])
    w = wrap_angle(a)
    assert np.all(w > -np.pi) and np.all(w <= np.pi) and np.allclose(np.cos(w), np.cos(a))
    assert w[1] == np.pi and w[4] == np.pi
