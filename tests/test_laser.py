"""The laser adapter and its extractors: constructed scans with known trunks, poles and corners; the Victoria Park
scans against the pre-extracted detections of rfsslam_ascii/measurements.dat; extractors as plugins."""

import types

import numpy as np
import pytest
from slamcore_laser.adapter import LaserSensor, LaserSensorOptions
from slamcore_laser.poles import PolesOptions
from slamcore_laser.poles import extract as poles
from slamcore_laser.trees import TreesOptions
from slamcore_laser.trees import extract as trees_of

from conftest import dataset, need
from slamcore.config import RunConfig
from slamcore.errors import ConfigError
from slamcore.sources import Scan
from slamcore.sources.victoria_park import load_scans

VP = dataset("victoria-park")


ANGLES = np.deg2rad(np.arange(361) * 0.5)  # a SICK LMS200: 0..180 deg, 0.5 deg steps; 90 deg is straight ahead


def extract(ranges):
    return trees_of(Scan(0.0, np.asarray(ranges, float), 0.0, np.pi), TreesOptions())


def with_trunk(ranges, centre, radius):
    """The scan with a round trunk of `radius` at `centre` (laser frame) drawn in by ray-circle intersection."""
    ranges = np.array(ranges, float)
    centre = np.asarray(centre, float)
    for i, a in enumerate(ANGLES):
        b = np.array([np.cos(a), np.sin(a)]) @ centre
        disc = b * b - (centre @ centre - radius**2)
        if disc >= 0:
            ranges[i] = min(ranges[i], b - np.sqrt(disc))
    return ranges


def test_a_trunk_in_front_of_a_wall_is_found_with_its_centre_and_diameter():
    """A 0.5 m trunk centred 10.25 m straight ahead in front of a wall at 20 m."""
    trees = extract(with_trunk(np.full(361, 20.0), (0.0, 10.25), 0.25))
    assert len(trees) == 1
    r, angle, diameter = trees[0]
    assert abs(angle - np.pi / 2) < np.deg2rad(0.3)
    assert abs(r - 10.25) < 0.1
    assert abs(diameter - 0.5) < 0.09  # one beam is 8.7 cm wide at 10 m


def test_a_wall_alone_gives_no_trees():
    assert len(extract(np.full(361, 15.0))) == 0


def test_clutter_and_slanted_walls_are_not_trees():
    """Two trunks 2 m apart (a cluster, like a bush's stems) are dropped; a lone one 30 deg away is kept; a
    narrow piece of wall seen edge-on (its two ends 0.6 m apart in range) is not round."""
    scan = np.full(361, np.inf)
    scan = with_trunk(scan, (1.0, 12.0), 0.2)
    scan = with_trunk(scan, (-1.0, 12.0), 0.2)
    lone = 15.0 * np.array([np.cos(np.deg2rad(60)), np.sin(np.deg2rad(60))])
    scan = with_trunk(scan, lone, 0.2)
    scan[300:304] = np.linspace(8.0, 8.6, 4)  # 150-151.5 deg: 0.2 m wide across, 0.6 m deep
    trees = extract(scan)
    assert len(trees) == 1
    assert abs(trees[0, 1] - np.deg2rad(60)) < np.deg2rad(0.5) and abs(trees[0, 0] - 15.0) < 0.15


def test_victoria_park_trees_agree_with_the_pre_extracted_detections():
    need(VP)
    scans = load_scans(VP / "acfr_ascii/LASER.txt.gz")[::20]
    ref = np.loadtxt(VP / "rfsslam_ascii/measurements.dat")
    hits = total = found = extra = 0
    for row in scans:
        trees = extract(np.where(row[1:] >= 80, np.inf, row[1:]))
        mine = np.column_stack([trees[:, 0] * np.cos(trees[:, 1]), trees[:, 0] * np.sin(trees[:, 1])])
        m = ref[np.isclose(ref[:, 0], row[0])]
        theirs = np.column_stack([m[:, 1] * np.cos(m[:, 2]), m[:, 1] * np.sin(m[:, 2])])
        total += len(theirs)
        found += len(mine)
        if len(theirs) and len(mine):
            d = np.linalg.norm(theirs[:, None] - mine[None], axis=2)
            hits += int((d.min(1) <= 0.5).sum())
            extra += int((d.min(0) > 0.5).sum())
        else:
            extra += len(mine)
    # the target: at least 90% of the pre-extracted trees within 0.5 m (99.5% on every scan, 2026-12-15),
    # and no more than 10% of the extracted trees without a pre-extracted one (0.8%)
    assert total > 2000 and hits / total >= 0.9 and extra / found <= 0.1


def test_poles_are_the_centroids_of_bright_returns():
    """Two reflectors: 3 bright beams at 5 m around 60 deg, 2 at 10 m around 120 deg; a dim beam alone is not one."""
    ranges = np.full(361, 20.0)
    bright = np.zeros(361)
    ranges[119:122], bright[119:122] = 5.0, 200
    ranges[239:241], bright[239:241] = 10.0, 180
    bright[10] = 20
    o = PolesOptions(min_intensity=100)
    found = poles(Scan(0.0, ranges, 0.0, np.pi, intensities=bright), o)
    assert found.shape == (2, 3)
    expect = [(5.0 * (1 + 2 * np.cos(np.deg2rad(0.5))) / 3, np.deg2rad(60)),
              (10.0 * np.cos(np.deg2rad(0.25)), np.deg2rad(119.75))]
    assert np.allclose(found[:, :2], expect, atol=1e-9)
    assert np.allclose(found[:, 2], [2 * 5.0 * np.sin(np.deg2rad(0.5)), 2 * 10.0 * np.sin(np.deg2rad(0.25))])
    assert len(poles(Scan(0.0, ranges, 0.0, np.pi), o)) == 0  # no intensities: no poles


def test_an_extractor_from_a_plugin_is_picked_by_the_config():
    """A third-party extractor registered through the hook; the adapter turns its beam angles into bearings about
    the sensor's axis with the scan's mounting yaw."""
    from slamcore.hookspecs import hookimpl
    from slamcore.plugins import get_registry, register_module
    from slamcore.sensor import Extractor

    class Nearest(Extractor):
        sensor, kind = "laser", "nearest_return"

        def extract(self, reading):
            i = int(np.argmin(reading.ranges))
            return np.array([[reading.ranges[i], np.linspace(reading.angle_min, reading.angle_max,
                                                               len(reading.ranges))[i], 0.0]])

    plugin = types.ModuleType("nearest_plugin")
    plugin.register_extractors = hookimpl(lambda register: register(Nearest))
    reg = get_registry()
    if ("laser", "nearest_return") not in reg.extractors:
        assert register_module(reg, plugin, "nearest").loaded
    ranges = np.full(361, 20.0)
    ranges[60] = 4.0  # beam angle 30 deg: 60 deg right of the forward axis
    sensor = LaserSensor(LaserSensorOptions(extractor="nearest_return"), RunConfig())
    step = types.SimpleNamespace(raw={"laser": [Scan(0.0, ranges, 0.0, np.pi, (0.0, 0.0, -np.pi / 2))]})
    z = sensor.observe(step, None).z
    assert np.allclose(z, [[4.0, -np.pi / 3]])
    with pytest.raises(ConfigError, match="sensor.extractor.kind: unknown laser extractor 'nope'"):
        LaserSensor(LaserSensorOptions(extractor="nope"), RunConfig())
    with pytest.raises(ConfigError, match="sensor.extractor.jump"):
        LaserSensor(LaserSensorOptions(extractor={"kind": "trees", "jump": 2}), RunConfig())


def test_the_corners_of_a_room_are_found_where_its_walls_meet():
    """From the middle of a 6 m x 6 m room, facing a wall: the two corners ahead at (3, +-3), at 90 degrees."""
    from slamcore_laser.corners import extract as corners

    angles = np.linspace(-np.pi / 2, np.pi / 2, 181)
    c, s = np.cos(angles), np.sin(angles)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 1e-9, 3.0 / c, np.inf)
        ty = np.where(np.abs(s) > 1e-9, 3.0 / np.abs(s), np.inf)
    ranges = np.minimum(tx, ty) + np.random.default_rng(0).normal(0, 0.005, 181)
    found = corners(ranges, -np.pi / 2, np.pi / 2)
    assert len(found) == 2
    xy = np.column_stack([found[:, 0] * np.cos(found[:, 1]), found[:, 0] * np.sin(found[:, 1])])
    assert np.allclose(xy[np.argsort(xy[:, 1])], [(3.0, -3.0), (3.0, 3.0)], atol=0.05)
    assert np.allclose(found[:, 2], np.pi / 2, atol=np.deg2rad(2))


def test_a_raw_scan_run_replays_byte_for_byte_through_the_laser_adapter(cli, tmp_path):
    """The log keeps the raw scans (foxglove.LaserScan); replay hands them back to the adapter."""
    need(VP)
    r = cli("run", "configs/victoria_park_raw.yaml", "--out", str(tmp_path / "a"), "--set", f"source.path={VP}",
            "--set", "source.duration_s=30", "--set", "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr
    r = cli("replay", str(tmp_path / "a" / "run.mcap"), "--out", str(tmp_path / "b"), "--set",
            "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr
    a, b = ((tmp_path / d / "trajectory.tum").read_bytes() for d in ("a", "b"))
    assert a == b and len(a.splitlines()) > 100
