"""The laser adapter's trees extractor: a constructed scan with a known trunk, and the Victoria Park scans against
the pre-extracted detections of rfsslam_ascii/measurements.dat."""

import os
from pathlib import Path

import numpy as np
import pytest

from sensors.laser.trees import extract
from slamcore.sources.victoria_park import load_scans

VP = Path(os.environ.get("SLAMCORE_DATA", "../shared/datasets")) / "victoria-park"


def test_a_trunk_in_front_of_a_wall_is_found_with_its_centre_and_diameter():
    """A 0.5 m trunk centred 10.25 m straight ahead (beam 180 of 0..180 deg) in front of a wall at 20 m."""
    angles = np.deg2rad(np.arange(361) * 0.5)
    ranges = np.full(361, 20.0)
    centre = np.array([0.0, 10.25])  # the laser looks along +y here: beam angle pi/2 is straight ahead
    for i, a in enumerate(angles):  # ray-circle intersection
        d = np.array([np.cos(a), np.sin(a)])
        b = d @ centre
        disc = b * b - (centre @ centre - 0.25**2)
        if disc >= 0:
            ranges[i] = b - np.sqrt(disc)
    trees = extract(ranges, 0.0, np.pi, jump_m=1.0)
    assert len(trees) == 1
    r, bearing, diameter = trees[0]
    assert abs(bearing) < np.deg2rad(0.3)  # about the forward axis
    assert abs(r - 10.25) < 0.1
    assert abs(diameter - 0.5) < 0.09  # one beam is 8.7 cm wide at 10 m


def test_a_wall_alone_gives_no_trees():
    assert len(extract(np.full(361, 15.0), 0.0, np.pi)) == 0


def test_victoria_park_trees_agree_with_the_pre_extracted_detections():
    if not VP.exists():
        if os.environ.get("CI"):
            pytest.fail(f"{VP} missing in CI")
        pytest.skip(f"{VP} not here")
    scans = load_scans(VP / "acfr_ascii/LASER.txt.gz")[::20]
    ref = np.loadtxt(VP / "rfsslam_ascii/measurements.dat")
    hits = total = 0
    for row in scans:
        found = extract(np.where(row[1:] >= 80, np.inf, row[1:]), 0.0, np.pi)
        mine = np.column_stack([found[:, 0] * np.cos(found[:, 1]), found[:, 0] * np.sin(found[:, 1])])
        m = ref[np.isclose(ref[:, 0], row[0])]
        b = m[:, 2] - np.pi / 2
        theirs = np.column_stack([m[:, 1] * np.cos(b), m[:, 1] * np.sin(b)])
        total += len(theirs)
        if len(theirs) and len(mine):
            hits += int((np.linalg.norm(theirs[:, None] - mine[None], axis=2).min(1) <= 0.5).sum())
    # the target: at least 90% of the pre-extracted trees within 0.5 m (99.3% on every 10th scan, 2026-12-15)
    assert total > 2000 and hits / total >= 0.9


def test_the_corners_of_a_room_are_found_where_its_walls_meet():
    """From the middle of a 6 m x 6 m room, facing a wall: the two corners ahead at (3, +-3), at 90 degrees."""
    from sensors.laser.corners import extract as corners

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
    if not VP.exists():
        if os.environ.get("CI"):
            pytest.fail(f"{VP} missing in CI")
        pytest.skip(f"{VP} not here")
    r = cli("run", "configs/victoria_park_raw.yaml", "--out", str(tmp_path / "a"), "--set", f"source.path={VP}",
            "--set", "source.duration_s=30", "--set", "output.plot=false")
    assert r.returncode == 0, r.stderr
    r = cli("replay", str(tmp_path / "a" / "run.mcap"), "--out", str(tmp_path / "b"), "--set", "output.plot=false")
    assert r.returncode == 0, r.stderr
    a, b = ((tmp_path / d / "trajectory.tum").read_bytes() for d in ("a", "b"))
    assert a == b and len(a.splitlines()) > 100
