"""KITTI odometry sequences (Geiger, Lenz, Urtasun, CVPR 2012): `source.kind: kitti`, `source.path` = a sequence
folder with image_0/, calib.txt, times.txt and poses.txt.

Steps are the frames; each carries the left grey image for the camera adapter and the ground-truth pose. KITTI
has no wheel odometry, so the source makes it, honestly labelled: the unicycle readings (v, w, dt) of the true
planar motion between frames, each frame's forward motion scaled by 1 + `scale_error` + N(0, `scale_noise`) (a
bias and a per-frame error of the wheel's scale) and N(0, `heading_noise_deg`) added to each frame's turn;
deterministic from `source.seed` (default: the run's seed). A monocular camera cannot see metric scale, so a bias
(`scale_error`) stays in any estimate; per-frame noise averages out.

Frames: KITTI's camera is x right, y down, z forward; the robot's plane is the camera's x-z plane, x forward
(camera z) and y left (camera -x), heading about the camera's -y axis. The robot's origin is under the camera, so
`measurement` should be the camera model with `height` 1.65 m (KITTI's camera height). The intrinsics (fku, fkv,
cu, cv) come from calib.txt's P0 and the image size (width, height_px) from the first frame, unless the config
sets them; then they must agree with the data, else the run stops with one line saying which differ.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
from pydantic import Field

from slamcore.errors import ConfigError
from slamcore.hookspecs import hookimpl
from slamcore.inputs import input_path, open_text, ordered_times, read_grey_image
from slamcore.models.camera import Camera
from slamcore.models.motion import wrap_angle
from slamcore.schema import AngleStdDeg, Std
from slamcore.sources.base import CAMERA, Source, SourceOptions, Step
from slamcore.sources.utias import load_table

FOLDER = "a KITTI sequence folder (image_0/, calib.txt, times.txt, poses.txt)"


def planar(poses: np.ndarray) -> np.ndarray:
    """(N, 12) KITTI rows [R|t] of camera i in camera 0 -> planar robot poses (N, 3): x = z_c, y = -x_c, heading of
    the camera's forward axis."""
    R = poses.reshape(-1, 3, 4)
    return np.column_stack([R[:, 2, 3], -R[:, 0, 3], np.arctan2(-R[:, 0, 2], R[:, 2, 2])])


def read_p0(path: Path) -> np.ndarray:
    """Camera 0's 3x4 projection: the `P0:` line, or the first line of 12 numbers (the snippets drop the names)."""
    with open_text(path, "calib.txt", missing=f"is source.path {FOLDER}?") as f:  # lines of at most 1 MiB
        lines = [ln.split() for ln in f if ln.strip()]
    first = next((ln for ln in lines if ln[0] == "P0:"), lines[0] if lines else [])
    values = first[1:] if first and first[0].endswith(":") else first
    try:
        return np.array(values, float).reshape(3, 4)
    except ValueError:
        raise ConfigError(f"{path}: its first (or P0:) line is not 12 numbers; expected KITTI's calib.txt") from None


class KittiOptions(SourceOptions):
    kind: str = Field("kitti", description="this source")
    path: str = Field(..., description=FOLDER)
    seed: int | None = Field(None, description="odometry noise seed (default: the run's seed)")
    scale_error: float = Field(0.0, gt=-1, description="made-up odometry: forward speed times (1 + this), a bias")
    scale_noise: Std = Field(0.03, description="made-up odometry: each frame's forward motion times "
                             "(1 + N(0, this)), 0 or more")
    heading_noise_deg: AngleStdDeg = Field(0.5, description="made-up odometry: turn noise std per frame [deg], "
                                           "0 to 45 (slamcore.schema.MAX_ANGLE_STD_DEG)")
    start: int = Field(0, ge=0, description="first frame")
    frames: int | None = Field(None, gt=1, description="frames to use (default: all)")


class KittiSource(Source):
    kind = "kitti"
    Options = KittiOptions

    def __init__(self, options: KittiOptions, config):
        super().__init__(options, config)
        root = input_path(options.path, "source.path", "folder", missing=f"point source.path at {FOLDER}")
        cam = config.measurement
        if not isinstance(cam, Camera):
            raise ConfigError("source.kind: kitti needs measurement.model: camera (configs/kitti.yaml)")
        self.P0 = read_p0(root / "calib.txt")
        times = load_table(root / "times.txt", 1, FOLDER, timed=False)[:, 0]
        poses = load_table(root / "poses.txt", 12, FOLDER, timed=False)
        if len(poses) != len(times):
            raise ConfigError(f"{root}: {len(times)} times but {len(poses)} poses; the files are of other runs")
        usable = ordered_times(times, str(root / "times.txt"), "frames")  # a repeated time: the later frame
        end = len(usable) if options.frames is None else min(len(usable), options.start + options.frames)
        self.frames = usable[options.start:end]
        self.times, self.truth = times[self.frames], planar(poses[self.frames])
        self.images = [root / "image_0" / f"{i:06d}.png" for i in self.frames]
        missing = [p for p in self.images if not p.exists()]
        for p in self.images if not missing else ():
            input_path(p, "a KITTI frame", "file")  # a FIFO or device would block or never end
        if missing:
            raise ConfigError(f"{missing[0]}: missing ({len(missing)} images in all); is source.path {FOLDER}?")
        seed = config.seed if options.seed is None else options.seed
        self.rng = np.random.default_rng([seed, 0x1771])

    def calibration(self) -> dict[str, tuple[float, str]]:
        """What the data says of the camera: each Camera field's value and where it was read."""

        image = read_grey_image(self.images[0], "a KITTI frame")  # OpenCV's refusal as one line
        calib, frame = str(Path(self.options.path) / "calib.txt") + " (P0)", f"{self.images[0]}"
        P0 = self.P0
        return {"fku": (float(P0[0, 0]), calib), "fkv": (float(P0[1, 1]), calib), "cu": (float(P0[0, 2]), calib),
                "cv": (float(P0[1, 2]), calib), "width": (image.shape[1], frame),
                "height_px": (image.shape[0], frame)}

    def resolve_config(self, config):
        """The camera's intrinsics from calib.txt and its image size from the frames, where the config leaves
        them out; those it sets must agree (intrinsics within 1e-3 px)."""
        cam = config.measurement
        found = self.calibration()
        wrong = [f"measurement.{k} is {getattr(cam, k):g} but {where} says {v:g}" for k, (v, where) in found.items()
                 if k in cam.model_fields_set and abs(getattr(cam, k) - v) > 1e-3]
        if wrong:
            raise ConfigError(f"{'; '.join(wrong)}; remove those keys from the config to take them from the data")
        fill = {k: v for k, (v, _) in found.items() if k not in cam.model_fields_set}
        return config.model_copy(update={"measurement": cam.model_copy(update=fill)}) if fill else config

    def initial_pose(self) -> np.ndarray:
        return self.truth[0].copy()

    def odometry(self) -> np.ndarray:
        """The made-up readings (N - 1, 3): (v, w, dt) between consecutive frames."""
        o = self.options
        d = np.diff(self.truth, axis=0)
        th = self.truth[:-1, 2]
        fwd = np.cos(th) * d[:, 0] + np.sin(th) * d[:, 1]
        turn = wrap_angle(d[:, 2]) + np.deg2rad(o.heading_noise_deg) * self.rng.standard_normal(len(d))
        scale = 1 + o.scale_error + o.scale_noise * self.rng.standard_normal(len(d))
        dt = np.diff(self.times)
        return np.column_stack([fwd * scale / dt, turn / dt, dt])

    def length(self) -> int:
        return len(self.frames)

    def carries_ids(self) -> bool:
        """Images only: the camera sensor tracks the corners and gives their ids."""
        return False

    def steps(self) -> Iterator[Step]:

        u = np.vstack([np.zeros((0, 3)), self.odometry()])
        for k in range(len(self.frames)):  # frame 0 has no motion before it: its corners start the map
            image = read_grey_image(self.images[k], "a KITTI frame")  # OpenCV's refusal as one line
            yield Step(t=float(self.times[k]), controls=u[max(k - 1, 0):k], z=np.zeros((0, 2)),
                       truth=self.truth[k].copy(), raw={CAMERA: image})


@hookimpl
def register_sources(register):
    register(KittiSource)
