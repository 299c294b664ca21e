"""The inverse-depth camera model against hand-derived values and finite differences."""

import numpy as np
import pytest

from conftest import numeric_jacobian
from slamcore.models.camera import Camera, ray

MOUNTS = [dict(), dict(x=0.2, y=-0.05, height=0.4, yaw_deg=10.0, pitch_deg=8.0)]


def test_a_point_straight_ahead_projects_to_the_principal_point():
    cam = Camera(height=0.5)
    pose = np.array([1.0, 2.0, np.pi / 2])  # facing +y
    anchor = cam.position(pose)
    lm = np.array([np.pi / 2, 0.0, 0.25])  # the ray along +y from the camera, 4 m away
    assert np.allclose(cam.predict(pose, lm, anchor), [cam.cu, cam.cv])
    assert np.allclose(cam.point(lm, anchor), [1.0, 6.0, 0.5])


def test_hand_derived_pixel_of_a_point_up_and_to_the_left():
    # camera at the origin, 0 height, facing +x; a point 4 m ahead, 1 m left, 0.5 m up:
    # u = cu + f * (-1) / 4, v = cv + f * (-0.5) / 4
    cam = Camera(height=0.0, fku=500, fkv=400)
    p = np.array([4.0, 1.0, 0.5])
    lm = np.array([np.arctan2(1.0, 4.0), np.arctan2(0.5, np.hypot(4.0, 1.0)), 1.0 / np.linalg.norm(p)])
    z = cam.predict(np.zeros(3), lm, np.zeros(3))
    assert np.allclose(z, [320 - 500 / 4, 240 - 400 * 0.5 / 4])


@pytest.mark.parametrize("mount", MOUNTS)
def test_jacobians_match_finite_differences(mount):
    cam = Camera(**mount)
    rng = np.random.default_rng(3)
    for _ in range(5):
        pose = np.array([*rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi)])
        anchor = cam.position(pose + np.array([*rng.uniform(-1, 1, 2), 0.2]))
        lm = np.array([pose[2] + rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.2), rng.uniform(0.1, 0.8)])
        z, Hs, Hm = cam.jacobians(pose, lm, anchor)
        assert np.allclose(Hs, numeric_jacobian(lambda s, lm=lm, a=anchor: cam.predict(s, lm, a), pose), atol=1e-5)
        assert np.allclose(Hm, numeric_jacobian(lambda m, p=pose, a=anchor: cam.predict(p, m, a), lm), atol=1e-5)
        assert np.allclose(z, cam.predict(pose, lm, anchor))


@pytest.mark.parametrize("mount", MOUNTS)
def test_initialize_inverts_predict_and_its_covariance_is_the_pixel_noise(mount):
    cam = Camera(**mount)
    pose = np.array([0.5, -1.0, 0.7])
    z = np.array([[100.0, 300.0], [320.0, 240.0], [600.0, 50.0]])
    mean, cov, anchor = cam.initialize(np.broadcast_to(pose, (3, 3)), z)
    assert np.allclose(anchor, cam.position(pose))
    assert np.allclose(mean[:, 2], cam.rho0)
    # whatever the depth, the ray projects back onto the pixel
    for rho in (0.01, 0.25, 2.0):
        lm = mean.copy()
        lm[:, 2] = rho
        assert np.allclose(cam.predict(pose, lm, anchor), z, atol=1e-9)
    # (theta, phi) covariance = J Q J^T with J = d(theta, phi)/dz: the inverse of d z / d(theta, phi)
    _, _, Hm = cam.jacobians(pose, mean, anchor)
    Jinv = np.linalg.inv(Hm[:, :, :2])
    assert np.allclose(cov[:, :2, :2], cam.sigma_px**2 * Jinv @ np.swapaxes(Jinv, -1, -2))
    assert np.allclose(cov[:, 2, 2], cam.sigma_rho**2)


def test_points_behind_the_camera_or_outside_the_image_are_not_visible():
    cam = Camera(height=0.0)
    pose, anchor = np.zeros(3), np.zeros(3)

    def lm(p):
        p = np.asarray(p, float)
        return np.array([np.arctan2(p[1], p[0]), np.arctan2(p[2], np.hypot(p[0], p[1])), 1 / np.linalg.norm(p)])

    assert cam.sees(pose, lm([4, 0, 0]), anchor)
    assert not cam.sees(pose, lm([-4, 0, 0]), anchor)  # behind
    assert not cam.sees(pose, lm([1, 3, 0]), anchor)  # far to the left, outside the image
    assert not cam.sees(pose, lm([0.05, 0, 0]), anchor)  # nearer than min_depth


def test_ray_is_a_unit_vector():
    t, p = np.meshgrid(np.linspace(-3, 3, 7), np.linspace(-1.5, 1.5, 7))
    assert np.allclose(np.linalg.norm(ray(t, p), axis=-1), 1.0)


def test_fb3_existence_counts_only_camera_landmarks_in_view():
    """A landmark in front of the camera that was not observed loses existence; one behind it keeps it."""
    from slamcore import FilterSpec, ParticleSet, StepInputs
    from slamcore.models import DiffDrive
    from slamcore.reference import generic

    cam = Camera(height=0.0)
    spec = FilterSpec(particles=1, capacity=2, motion=DiffDrive(), measurement=cam, existence_miss=1)
    st = ParticleSet(1, 2, dim=3, anchor_dim=3)
    st.set_initial_pose(np.zeros(3))
    st["lm_mean"][0] = [[0.0, 0.0, 0.25], [np.pi, 0.0, 0.25]]  # 4 m ahead; 4 m behind
    st["lm_cov"][0] = np.eye(3) * 1e-4
    st["lm_id"][0] = [0, 1]
    st["lm_exist"][0] = [2, 2]
    st.begin_step(0)
    generic.estimate(spec, st, StepInputs(0, 0.0, np.zeros((0, 3)), np.zeros((0, 2)), None))
    assert list(st["lm_exist"][0]) == [1, 2]
