"""The KITTI source on the sequence 06 snippet: frames, poses and the made-up odometry it documents."""

import re

import numpy as np
import pytest

from conftest import dataset
from conftest import need as need_path
from slamcore.config import load_config
from slamcore.plugins import get_registry
from slamcore.session import open_source

SEQ = dataset("kitti-odometry-snippets", "seq06_frames000-050")


def need():
    return need_path(SEQ)


def source(*over):
    cfg = load_config("configs/kitti.yaml", [f"source.path={need()}", *over])
    return open_source(cfg, get_registry())


def test_frames_poses_and_images_line_up():
    src = source()
    steps = list(src.steps())
    assert len(steps) == 51 and steps[0].raw["camera"].shape == (370, 1226)
    assert np.allclose(steps[0].truth, 0, atol=1e-9)  # poses are in frame 0's camera
    # the car drives about 60 m nearly straight ahead (the dataset's README)
    assert 55 < steps[-1].truth[0] < 65 and abs(steps[-1].truth[1]) < 3


def test_the_made_up_odometry_has_the_documented_errors():
    src = source("source.scale_error=0.03", "source.scale_noise=0", "source.heading_noise_deg=0.5")
    u = src.odometry()
    d = np.diff(src.truth, axis=0)
    fwd = np.cos(src.truth[:-1, 2]) * d[:, 0] + np.sin(src.truth[:-1, 2]) * d[:, 1]
    assert np.allclose(u[:, 0] * u[:, 2], 1.03 * fwd)  # the speed bias, exactly
    turn_err = np.rad2deg(u[:, 1] * u[:, 2] - d[:, 2])
    # 50 draws of N(0, 0.5 deg): the sample std within 25% (a 99.9% band is about +-24%)
    assert 0.375 < turn_err.std() < 0.625 and abs(turn_err.mean()) < 3 * 0.5 / np.sqrt(50)
    u = source("source.scale_error=0", "source.scale_noise=0.03").odometry()
    ratio = u[:, 0] * u[:, 2] / fwd
    assert 0.0225 < ratio.std() < 0.0375 and abs(ratio.mean() - 1) < 3 * 0.03 / np.sqrt(50)


def test_intrinsics_and_image_size_come_from_calib_and_frames():
    from slamcore.session import Session

    cfg = Session(load_config("configs/kitti.yaml", [f"source.path={need()}"])).config.measurement
    # calib.txt's P0 of sequence 06 (KITTI's 00-02 calibration) and the frames' 1226 x 370
    assert (cfg.fku, cfg.fkv, cfg.cu, cfg.cv) == (707.0912, 707.0912, 601.8873, 183.1104)
    assert (cfg.width, cfg.height_px) == (1226, 370)


@pytest.mark.parametrize(("key", "value", "says"), [("fku", "700", "measurement.fku is 700 but .*calib.txt \\(P0\\) "
                                                      "says 707.091"),
                                                     ("width", "1241", "measurement.width is 1241 but .*000000.png "
                                                      "says 1226")])
def test_a_config_that_disagrees_with_the_data_is_one_readable_line(cli, key, value, says):
    r = cli("run", "configs/kitti.yaml", "--set", f"source.path={need()}", "--set", f"measurement.{key}={value}")
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert re.search(says, lines[0]) and "np.float64" not in lines[0] and "remove those keys" in lines[0]


def test_a_kitti_run_maps_points_ahead_of_the_car():
    """End to end on real images: the camera adapter matches frame to frame and the map's points lie where a
    road scene has them (ahead of the start, at street depths, near the ground plane's height band)."""
    from slamcore.run import run

    cfg = load_config("configs/kitti.yaml", [f"source.path={need()}", "source.frames=20", "filter.particles=32",
                                             "output.sinks.plot=false"])
    r = run(cfg, progress=False)
    assert r.summary.steps == 20
    pts, _, _ = r.particles.best_map()
    assert len(pts) > 100
    ahead = np.median(pts[:, 0])
    assert 3.0 < ahead < 80.0 and -5.0 < np.median(pts[:, 2]) < 10.0


def test_a_kitti_folder_and_its_import_give_the_same_run(cli, tmp_path):
    """The import keeps the frames as lossless PNG; the replay runs the camera adapter on them again."""
    span = ["--set", "source.frames=10", "--set", "filter.particles=16", "--set", "output.sinks.plot=false"]
    r = cli("run", "configs/kitti.yaml", "--out", str(tmp_path / "a"), "--set", f"source.path={need()}", *span)
    assert r.returncode == 0, r.stderr
    r = cli("import", "kitti", str(need()), "-o", str(tmp_path / "k.mcap"), "--config", "configs/kitti.yaml",
            "--set", "source.frames=10")
    assert r.returncode == 0, r.stderr
    r = cli("replay", str(tmp_path / "k.mcap"), "--config", "configs/kitti.yaml", "--out", str(tmp_path / "b"),
            "--set", "filter.particles=16", "--set", "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr
    a, b = ((tmp_path / d / "trajectory.tum").read_bytes() for d in ("a", "b"))
    assert a == b and len(a.splitlines()) == 10


def test_another_sequence_runs_with_only_its_path_changed(cli, tmp_path):
    """A sequence of other calibration and image size (KITTI 04-12: P0 718.856, 1241 x 376), made from the
    snippet's first frames resized: the shipped config runs on it unchanged and records what the data said."""
    import cv2
    import yaml

    seq = tmp_path / "seq"
    (seq / "image_0").mkdir(parents=True)
    for i in range(6):
        image = cv2.imread(str(need() / "image_0" / f"{i:06d}.png"), cv2.IMREAD_GRAYSCALE)
        cv2.imwrite(str(seq / "image_0" / f"{i:06d}.png"), cv2.resize(image, (1241, 376)))
    (seq / "calib.txt").write_text("P0: 7.188560e+02 0 6.071928e+02 0 0 7.188560e+02 1.852157e+02 0 0 0 1 0\n")
    for name in ("times.txt", "poses.txt"):
        (seq / name).write_text("".join((need() / name).read_text().splitlines(keepends=True)[:6]))
    r = cli("run", "configs/kitti.yaml", "--set", f"source.path={seq}", "--set", "filter.particles=16",
            "--set", "output.sinks.plot=false", "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    cam = yaml.safe_load((tmp_path / "out" / "config.yaml").read_text())["measurement"]
    assert (cam["fku"], cam["cu"], cam["cv"], cam["width"], cam["height_px"]) == (718.856, 607.1928, 185.2157,
                                                                                  1241, 376)
