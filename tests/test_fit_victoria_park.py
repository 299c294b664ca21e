"""The ACFR car's calibration keys (motion.steering_offset, source.odometry_lag_s) and
benchmarks/fit_victoria_park.py, which fits them: it recovers parameters it did not start from."""

import importlib.util
from types import SimpleNamespace

import numpy as np
import pytest

from slamcore.models import Ackermann
from slamcore.sources.vehicle import VehicleOptions, VehicleSource
from tests.conftest import ROOT

spec = importlib.util.spec_from_file_location("fit_vp", ROOT / "benchmarks" / "fit_victoria_park.py")
fit = importlib.util.module_from_spec(spec)
spec.loader.exec_module(fit)


def test_steering_offset_is_added_to_the_calibrated_reading():
    u = np.array([[3.0, 0.10, 0.5], [2.0, -0.20, 0.25]])
    moved = Ackermann(scale=(1.0, 0.8), steering_offset=0.03).displacement(u)
    truth = Ackermann().displacement(u * [1.0, 0.8, 1.0] + [0.0, 0.03, 0.0])
    np.testing.assert_allclose(moved, truth, rtol=1e-15)
    model = Ackermann(steering_offset=0.03)
    back = model.controls(*model.displacement(u), u[:, 2])
    np.testing.assert_allclose(back, u, atol=1e-12)
    h = 1e-7  # the Jacobian is the offset model's derivative
    num = (np.stack(model.displacement(u + [0, h, 0])) - np.stack(model.displacement(u))) / h
    np.testing.assert_allclose(model.displacement_jacobian(u)[:, :, 1], num.T, rtol=1e-5)


def test_odometry_lag_shifts_the_readings(tmp_path):
    t = np.arange(0.0, 5.0, 0.1)
    np.savetxt(tmp_path / "odometry.txt", np.column_stack([t, np.full_like(t, 2.0), np.zeros_like(t)]))
    np.savetxt(tmp_path / "detections.txt", [[1.0, 5.0, 0.0], [3.0, 5.0, 0.1]])
    config = SimpleNamespace(seed=0, motion=Ackermann())
    plain = VehicleSource(VehicleOptions(path=str(tmp_path)), config)
    late = VehicleSource(VehicleOptions(path=str(tmp_path), odometry_lag_s=0.25), config)
    np.testing.assert_array_equal(late.inputs[:, 0], plain.inputs[:, 0] + 0.25)
    assert late.window == (plain.window[0] + 0.25, plain.window[1] + 0.25)


def test_the_fit_recovers_a_known_calibration():
    # a drive of turns and straights; the "GPS" is the laser track of the true parameters, rigidly moved per the
    # log's frame; the fit starts from today's (1, 1, 0, 0)
    t = np.arange(0.0, 240.0, 0.025)
    steer = 0.25 * np.sin(t / 7.0) + 0.1 * np.sin(t / 2.3)
    odo = np.column_stack([t, 3.0 + np.sin(t / 11.0), steer])
    true = np.array([0.97, 1.06, 0.01, 0.08])
    tg = np.arange(1.0, 235.0, 0.2)
    q = fit.at_point(fit.dead_reckon(odo, true, tg), fit.LASER_MOUNT[:2])
    a = 0.7
    gps = np.column_stack([tg, q @ np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]]) + [100.0, -50.0]])
    segs = fit.segments(gps, odo, 30.0, 1.0, 20.0)
    assert len(segs) >= 10
    p, err = fit.calibrate(odo, gps, segs)
    assert np.all(np.abs(p - true) < [1e-4, 1e-4, 1e-5, 1e-3]), p
    assert np.all(np.isfinite(err))


@pytest.mark.parametrize("rows", ["x y", "id x y", "csv"])
def test_map_file_rows(tmp_path, rows):
    lm = np.array([[1.0, 2.0], [3.0, 4.0]])
    if rows == "csv":  # slamcore smooth's map_smoothed.csv
        (tmp_path / "map.txt").write_text("id,x,y\n7,1.0,2.0\n9,3.0,4.0\n")
    else:
        np.savetxt(tmp_path / "map.txt", lm if rows == "x y" else np.column_stack([[7, 9], lm]), header="map")
    np.testing.assert_array_equal(fit.read_map(tmp_path / "map.txt"), lm)


def test_tree_noise_from_reobservations_of_a_map():
    # detections of a known map from a known drive, with range and bearing noise of known std
    rng = np.random.default_rng(3)
    lm = np.column_stack([np.arange(0.0, 200.0, 10.0), np.where(np.arange(20) % 2, 8.0, -8.0)])
    t = np.arange(0.0, 60.0, 0.2)
    traj = np.column_stack([t, 3.0 * t, np.zeros_like(t), np.zeros_like(t)])
    rows = []
    for k, tk in enumerate(t):
        sensor = fit.at_point(traj[k:k + 1, 1:], fit.LASER_MOUNT[:2])[0]
        rel = lm - sensor
        r = np.hypot(*rel.T)
        for j in np.nonzero((r < 30.0) & (rel[:, 0] > 0))[0]:
            rows.append([tk, r[j] + rng.normal(0, 0.2), np.arctan2(rel[j, 1], rel[j, 0]) + rng.normal(0, 0.01)])
    out = fit.fit_trees(SimpleNamespace(meas=np.array(rows)), lm, traj, gate=2.0)
    assert out["matched"] == out["detections"] == len(rows)
    assert out["range_m"]["robust_std"] == pytest.approx(0.2, rel=0.1)
    assert out["bearing_rad"]["robust_std"] == pytest.approx(0.01, rel=0.1)
