"""The camera adapter on synthetic images: ZSSD closed forms, corner spread, matching a shifted image."""

from types import SimpleNamespace

import numpy as np
from slamcore_camera import features
from slamcore_camera.adapter import CameraSensor, CameraSensorOptions

from slamcore.models.camera import Camera
from slamcore.sensor import Prediction


def checker_image(seed=0, h=240, w=320):
    """Random dark and bright rectangles on grey: corner-rich, with no two patches alike."""
    rng = np.random.default_rng(seed)
    img = np.full((h, w), 128, np.uint8)
    for _ in range(400):
        x, y = rng.integers(0, w - 12), rng.integers(0, h - 12)
        img[y:y + rng.integers(4, 12), x:x + rng.integers(4, 12)] = rng.choice([20, 70, 190, 240])
    return img


def test_zssd_is_zero_under_a_brightness_offset_and_hand_computed_otherwise():
    a = np.arange(9.0).reshape(3, 3)
    assert features.zssd(a, a + 40.0) == 0.0
    b = a.copy()
    b[0, 0] += 9.0  # zero-mean difference: 9 - 1 at one pixel, -1 at the other eight: (64 + 8) / 9
    assert np.isclose(features.zssd(a, b), 8.0)


def test_corners_are_capped_and_spread_over_the_grid():
    img = checker_image()
    pts = features.detect(img, threshold=20, nonmax=True, cap=48, grid=(4, 3), margin=5)
    assert 0 < len(pts) <= 48
    cells = set(zip((pts[:, 0] * 4 // 320).astype(int), (pts[:, 1] * 3 // 240).astype(int), strict=True))
    assert len(cells) >= 10  # of 12 cells
    assert (pts[:, 0] >= 5).all() and (pts[:, 0] < 315).all()


def sensor(**kw):
    cfg = SimpleNamespace(measurement=Camera(width=320, height_px=240))
    return CameraSensor(CameraSensorOptions(**kw), cfg)


def test_landmarks_made_in_one_image_are_matched_in_the_shifted_next():
    img = checker_image(1)
    s = sensor(new_per_image=20, min_new_distance_px=15)
    first = s.observe(SimpleNamespace(raw={"camera": img}), lambda: None)
    assert len(first.ids) == 20 and list(first.ids) == list(range(20))
    shift = np.array([3, -2])
    moved = np.roll(img, shift=(shift[1], shift[0]), axis=(0, 1))
    # the filter predicts each landmark 1.5 px off where it now is, with 2 px sigma
    pred = Prediction(first.ids, first.z + shift + 1.5, np.tile(np.eye(2) * 4.0, (20, 1, 1)))
    second = s.observe(SimpleNamespace(raw={"camera": moved}), lambda: pred)
    matched = np.isin(second.ids, first.ids)
    assert matched.sum() >= 18
    where = {int(i): z for i, z in zip(second.ids, second.z, strict=True)}
    for i, z in zip(first.ids, first.z, strict=True):
        if int(i) in where:
            assert np.allclose(where[int(i)], z + shift, atol=1.0)
    assert (second.ids[~matched] >= 20).all()  # the others are new landmarks with fresh ids


def test_a_prediction_far_from_its_corner_or_with_another_patch_is_not_matched():
    img = checker_image(2)
    s = sensor(new_per_image=10)
    first = s.observe(SimpleNamespace(raw={"camera": img}), lambda: None)
    # landmark 0 predicted 30 px away (10 sigma); landmark 1 predicted on landmark 2's corner
    z = first.z[:3].copy()
    z[0] += 30.0
    z[1] = first.z[2]
    pred = Prediction(first.ids[:3], z, np.tile(np.eye(2) * 9.0, (3, 1, 1)))
    second = s.observe(SimpleNamespace(raw={"camera": img}), lambda: pred)
    assert 0 not in second.ids and 1 not in second.ids
    assert 2 in second.ids
