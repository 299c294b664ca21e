"""The rendered camera world: its pixels agree with the camera model, and a short run matches and tracks."""

import numpy as np
import pytest

from slamcore.config import load_config
from slamcore.plugins import get_registry
from slamcore.run import run
from slamcore.session import open_source


@pytest.mark.parametrize("mount", [[], ["measurement.pitch_deg=6", "measurement.yaw_deg=-8", "measurement.x=0.2",
                                        "measurement.y=0.1", "measurement.cu=300", "measurement.fkv=470"]])
def test_the_world_point_under_a_pixel_projects_back_onto_it(mount):
    cfg = load_config("configs/sim_camera.yaml", ["source.steps=5", *mount])
    src = open_source(cfg, get_registry())
    step = list(src.steps())[-1]
    cam = cfg.measurement
    assert step.raw["camera"].shape == (cam.height_px, cam.width) and step.raw["camera"].std() > 20
    v, u = np.mgrid[10:cam.height_px:37, 7:cam.width:41]
    p = step.raw["points"][v, u]
    hit = np.isfinite(p).all(-1)
    assert hit.mean() > 0.4  # the room fills much of the view (the sky is empty)
    z, ok = cam.project_points(np.broadcast_to(step.truth, (hit.sum(), 3)), p[hit])
    assert ok.all()
    assert np.abs(z - np.column_stack([u[hit], v[hit]])).max() < 0.01


def test_a_short_rendered_run_matches_on_true_points_and_tracks():
    cfg = load_config("configs/sim_camera.yaml", ["source.steps=60", "filter.particles=64", "output.sinks.plot=false"])
    s = run(cfg, progress=False).summary.dump()
    # 2026-12-15, seed 1: 99.8% of matches on the landmark's own point over 150 frames at 256 particles
    assert s["matches"] > 1000 and s["matches_correct"] > 0.95
    assert s["ate_rmse_m"] < 0.3


def test_a_camera_log_replays_byte_for_byte_from_its_images(cli, tmp_path):
    """The log keeps the images (PNG, lossless); replay runs the camera adapter on them again."""
    args = ["--set", "source.steps=30", "--set", "filter.particles=16", "--set", "output.sinks.plot=false"]
    r = cli("run", "configs/sim_camera.yaml", "--out", str(tmp_path / "a"), *args)
    assert r.returncode == 0, r.stderr
    r = cli("replay", str(tmp_path / "a" / "run.mcap"), "--out", str(tmp_path / "b"), "--set",
            "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr
    a, b = ((tmp_path / d / "trajectory.tum").read_bytes() for d in ("a", "b"))
    assert a == b and len(a.splitlines()) == 30


def test_the_rendered_world_is_the_same_for_the_same_seed_and_another_for_another():
    def frames(seed):
        cfg = load_config("configs/sim_camera.yaml", ["source.steps=3", f"seed={seed}"])
        return [(s.raw["camera"], s.controls) for s in open_source(cfg, get_registry()).steps()]

    a, b, c = frames(1), frames(1), frames(2)
    assert all(np.array_equal(x[0], y[0]) and np.array_equal(x[1], y[1]) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[-1][0], c[-1][0])  # other textures
