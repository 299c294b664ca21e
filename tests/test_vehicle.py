"""The general vehicle source (issue 18, item 3): a car's log in the documented layout, its geometry in the config.
Victoria Park written in that layout runs as the Victoria Park source does, to the byte; a simulated car with
surveyed landmarks gets a map error; laser intensities reach the `poles` extractor, and an extractor that needs
them says once when the scans have none."""

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from test_datasets import VP, need

from slamcore.config import load_config
from slamcore.session import open_source

LIGHT = ["--set", "output.sinks.plot=false", "--set", "output.sinks.mcap=false"]


def write(path, rows, fmt="%.17g", sep=" "):
    np.savetxt(path, np.atleast_2d(rows), fmt=fmt, delimiter=sep, header="written by tests/test_vehicle.py")


def test_victoria_park_in_the_vehicle_layout_is_the_same_run(cli, tmp_path):
    """The layout and the options carry everything the Victoria Park source hard-coded before: the geometry, the
    GPS point and outlier filter, the laser's beams."""
    span = ["--set", "source.duration_s=60", "--set", "source.scans=true"]
    vp = open_source(load_config("configs/victoria_park.yaml", [f"source.path={need(VP)}", "source.scans=true"]))
    log = tmp_path / "car"
    log.mkdir()
    write(log / "odometry.txt", vp.inputs, sep=",")  # commas are fine too
    meas = vp.meas.copy()  # bearing already about the laser's axis, as the layout has it
    write(log / "detections.txt", meas)
    raw_gps = np.loadtxt(need(VP) / "rfsslam_ascii" / "gps.dat", comments="#")
    write(log / "gps.txt", raw_gps)  # all fixes: the vehicle source drops the outliers itself
    write(log / "laser.txt", vp.laser[:2000])
    cfg = yaml.safe_load(Path("configs/victoria_park.yaml").read_text())
    cfg["source"] = {**cfg["source"], "kind": "vehicle", "path": str(log),
                     "laser_mount": [3.78, 0.5, float(-np.pi / 2)],
                     "laser_angles": [0.0, float(np.pi)], "gps_point": [3.78, 0.5]}
    (tmp_path / "car.yaml").write_text(yaml.safe_dump(cfg))
    r = cli("run", "configs/victoria_park.yaml", "-o", str(tmp_path / "a"), "--set", f"source.path={need(VP)}",
            *span, *LIGHT)
    assert r.returncode == 0, r.stderr
    r = cli("run", str(tmp_path / "car.yaml"), "-o", str(tmp_path / "b"), *span, *LIGHT)
    assert r.returncode == 0, r.stderr
    for name in ("trajectory.tum", "groundtruth.tum", "trajectory_at_reference.tum"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    a, b = (json.loads((tmp_path / d / "summary.json").read_text()) for d in "ab")
    assert a["ate_rmse_m"] == b["ate_rmse_m"] and a["ate_aligned"] and b["ate_aligned"]


def simulated_car(folder, with_intensities: bool):
    """The built-in simulator's drive as a vehicle log: unicycle odometry (the true v and w between steps, 3% and
    0.02 rad/s of noise), range-bearing detections, the true path as GPS, the true landmarks as the survey, and a
    scan a step with a bright 3-beam pole 4 m ahead. Returns the first pose."""
    sim = open_source(load_config("configs/sim.yaml", ["source.steps=300"]))
    folder.mkdir()
    rng = np.random.default_rng(7)
    det, gps, laser, bright = [], [], [], []
    for step in sim.steps():
        t = step.t
        det += [(t, z[0], z[1]) for z in step.z]
        gps.append((t, *step.truth))
        ranges = np.full(181, 79.0)
        ranges[89:92] = 4.0
        laser.append((t, *ranges))
        intensity = np.zeros(181)
        intensity[89:92] = 5.0
        bright.append((t, *intensity))
    g = np.array(gps)
    path = np.vstack([np.concatenate([[0.0], sim.initial_pose()]), g])
    dt, d = np.diff(path[:, 0]), np.diff(path[:, 1:], axis=0)
    v = np.hypot(d[:, 0], d[:, 1]) / dt * (1 + 0.03 * rng.standard_normal(len(dt)))
    w = np.arctan2(np.sin(d[:, 2]), np.cos(d[:, 2])) / dt + 0.02 * rng.standard_normal(len(dt))
    write(folder / "odometry.txt", np.column_stack([path[:-1, 0], v, w]))
    write(folder / "detections.txt", det)
    write(folder / "gps.txt", g[:, :3])
    write(folder / "landmarks.txt", sim.landmarks())
    write(folder / "laser.txt", laser)
    if with_intensities:
        write(folder / "laser_intensities.txt", bright)
    return [float(v) for v in sim.initial_pose()]


def car_config(tmp_path, folder, **source) -> str:
    cfg = yaml.safe_load(Path("configs/sim.yaml").read_text())
    cfg["source"] = {"kind": "vehicle", "path": str(folder), "align_gps": False, "gps_max_excess_m": None,
                     "max_range": 100.0, "laser_angles": [float(-np.pi / 2), float(np.pi / 2)], **source}
    cfg["steps"] = None
    cfg["motion"] = {"model": "unicycle", "noise_abs": [0.05, 0.03], "noise_rel": [0.05, 0.0]}
    cfg["filter"].setdefault("association", {})["method"] = "ml"  # a vehicle log's detections carry no ids
    path = tmp_path / f"{folder.name}.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return str(path)


def test_a_simulated_car_with_surveyed_landmarks_gets_a_map_error(cli, tmp_path):
    start = simulated_car(tmp_path / "sim_car", with_intensities=False)
    r = cli("run", car_config(tmp_path, tmp_path / "sim_car", initial_pose=start), "-o", str(tmp_path / "run"),
            *LIGHT)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    # GPS = the true path in the run's own frame: the unaligned ATE is the figure, the map is matched by position
    assert not s["ate_aligned"] and s["ate_rmse_m"] < 0.5 * s["dead_reckoning_ate_rmse_m"]
    assert s["map_landmarks"] > 20 and s["map_se2_aligned_rmse_m"] < 0.3


@pytest.mark.parametrize("with_intensities", [True, False])
def test_intensities_reach_the_poles_extractor(cli, tmp_path, with_intensities):
    simulated_car(tmp_path / "car", with_intensities)
    config = car_config(tmp_path, tmp_path / "car", observations="scans")
    r = cli("run", config, "-o", str(tmp_path / "run"), "--set", "sensor.kind=laser", "--set",
            "sensor.extractor=poles", "--set", "steps=50", *LIGHT)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    warnings = [ln for ln in r.stderr.splitlines() if ln.startswith("slamcore: warning:")]
    if with_intensities:
        assert s["observations"] == 50 and not warnings  # the pole, once a scan
    else:
        assert s["observations"] == 0 and len(warnings) == 1
        assert "poles needs the scans' intensities" in warnings[0] and "source.kind: vehicle" in warnings[0]


def test_a_laser_mount_places_the_range_bearing_sensor():
    """`sensor_at_mount`: the offset is the mount's x, y with yaw 0 (the bearings hold the yaw) where the config
    leaves it out; one it sets must agree within 1 mm; a model without an offset is left alone."""
    from slamcore.errors import ConfigError
    from slamcore.sources.base import sensor_at_mount

    mount = (3.78, 0.5, -np.pi / 2)
    cfg = load_config(None, ["measurement.model=range_bearing"])
    assert sensor_at_mount(cfg, mount, "here").measurement.offset == (3.78, 0.5, 0.0)
    agreeing = load_config(None, ["measurement.model=range_bearing", "measurement.offset=[3.7805,0.5,0.0]"])
    assert sensor_at_mount(agreeing, mount, "here").measurement.offset == (3.7805, 0.5, 0.0)
    with pytest.raises(ConfigError, match=r"measurement.offset is \[0.0, 0.0, 0.0\] but the laser's mount"):
        sensor_at_mount(load_config(None, ["measurement.model=range_bearing", "measurement.offset=[0,0,0]"]), mount,
                        "here")
    camera = load_config(None, ["measurement.model=camera"])
    assert sensor_at_mount(camera, mount, "here") is camera
