"""The camera adapter (`sensor.kind: camera`): images in, pixel observations of landmarks out.

Per image (the paper's section 2.1):
1. FAST corners over the image, capped and spread over a grid (`features.detect`).
2. Matching: every landmark the highest-weight particle predicts in view has a predicted pixel z_hat and an
   innovation covariance S. The candidates are the corners inside its `search_sigma` ellipse
   ((c - z_hat)^T S^-1 (c - z_hat) <= search_sigma^2); the one whose patch has the lowest ZSSD (eq. 1) against
   the landmark's first-view patch wins if that ZSSD is under `max_zssd`. A corner serves one landmark: pairs are
   taken best ZSSD first. The match is shared by all particles (they receive the landmark's id).
3. New landmarks: unmatched corners at least `min_new_distance_px` from every predicted landmark and every matched
   corner, strongest first, at most `new_per_image`; each gets a fresh id and keeps its patch.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.Point2_pb2 import Point2
from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation
from pydantic import Field
from slamcore_camera import features
from slamcore_camera.modality import CameraImages

from slamcore.errors import ConfigError
from slamcore.hookspecs import hookimpl
from slamcore.models.camera import Camera
from slamcore.record.foxglove import stamp
from slamcore.sensor import Observations, Prediction, Sensor, SensorOptions
from slamcore.sources import CAMERA


class CameraSensorOptions(SensorOptions):
    kind: str = Field("camera", description="this sensor")
    fast_threshold: int = Field(20, ge=1, le=255, description="FAST intensity threshold")
    nonmax: bool = Field(True, description="FAST non-maximum suppression")
    max_corners: int = Field(400, gt=0, description="corners kept per image")
    grid: tuple[int, int] = Field((8, 6), description="cells (columns, rows) the corner cap is spread over")
    patch_half: int = Field(5, ge=1, description="descriptor patch of (2 patch_half + 1)^2 pixels")
    search_sigma: float = Field(3.0, gt=0, description="match inside this many sigma of the prediction")
    max_search_px: float = Field(80.0, gt=0, description="cap of the search radius [px]")
    max_zssd: float = Field(300.0, gt=0, description="accept a match below this ZSSD per pixel [grey levels^2]")
    new_per_image: int = Field(15, ge=0, description="new landmarks per image at most")
    min_new_distance_px: float = Field(20.0, ge=0, description="new corners keep this far from landmarks [px]")


ANNOTATIONS = "/camera/annotations"


def image_annotations(t: float, groups: list[tuple[np.ndarray, tuple, float]]) -> bytes:
    """A `foxglove.ImageAnnotations` with one POINTS annotation per (pixels (N, 2), rgba, size) group."""
    msg = ImageAnnotations()
    for pts, rgba, size in groups:
        a = PointsAnnotation(timestamp=stamp(t), type=PointsAnnotation.POINTS, thickness=float(size),
                             outline_color=Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]))
        a.points.extend(Point2(x=float(u), y=float(v)) for u, v in np.asarray(pts, float).reshape(-1, 2))
        msg.points.append(a)
    return msg.SerializeToString()

#: what write_log draws of each note: colour (RGBA) and point size [px]
STYLE = {"corners": ((0.6, 0.6, 0.6, 0.8), 3.0), "predicted": ((0.2, 0.5, 1.0, 1.0), 5.0),
         "matched": ((0.1, 0.9, 0.2, 1.0), 6.0), "new": ((1.0, 0.6, 0.0, 1.0), 6.0)}


class CameraSensor(Sensor):
    """FAST + ZSSD matching against the best particle's predictions."""

    kind = "camera"
    modality = CAMERA
    gives_ids = True  # it tracks its corners: matched ones keep their landmark's id, new ones get fresh ids
    Options = CameraSensorOptions
    channels = {ANNOTATIONS: "ImageAnnotations"}

    def __init__(self, options: CameraSensorOptions, config: Any):
        if not isinstance(config.measurement, Camera):
            raise ConfigError("sensor.kind: camera needs measurement.model: camera")
        super().__init__(options, config)
        self.patches: dict[int, np.ndarray] = {}
        self.next_id = 0

    def observe(self, step: Any, predicted: Callable[[], Prediction]) -> Observations:
        o = self.options
        image = step.raw.get(self.modality)
        if image is None:
            return Observations(np.zeros((0, 2)), np.zeros(0, np.int64))
        corners = features.detect(image, o.fast_threshold, o.nonmax, o.max_corners, o.grid, o.patch_half)
        desc = features.patches(image, corners, o.patch_half) if len(corners) else np.zeros((0, 1, 1))
        pred = predicted() if self.patches else Prediction(np.zeros(0, np.int64), np.zeros((0, 2)),
                                                           np.zeros((0, 2, 2)))
        match_c, match_l, scores = self.match(corners, desc, pred)
        used = np.zeros(len(corners), bool)
        used[match_c] = True
        new = self.new_corners(corners, used, pred.z, corners[match_c])
        ids = np.concatenate([pred.ids[match_l], np.arange(self.next_id, self.next_id + len(new))])
        for j, c in enumerate(new):
            self.patches[self.next_id + j] = desc[c]
        self.next_id += len(new)
        z = np.vstack([corners[match_c], corners[new]]) if len(corners) else np.zeros((0, 2))
        notes = {"corners": corners, "matched": corners[match_c], "new": corners[new],
                 "predicted": pred.z, "zssd": scores}
        return Observations(z, ids.astype(np.int64), notes)

    def write_log(self, log: Any, record: Any) -> None:
        """The image's corners, the predictions, the matches and the new landmarks, as points over the image."""
        notes = record.observations.annotations
        if notes:
            t = record.inputs.t
            log.put(ANNOTATIONS, t, image_annotations(t, [(notes[k], *STYLE[k]) for k in STYLE]))

    def match(self, corners: np.ndarray, desc: np.ndarray, pred: Prediction
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Indices of matched corners and of their predicted landmarks, and the ZSSDs, best first."""
        o = self.options
        if not len(corners) or not len(pred.ids):
            return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
        d = corners[None, :, :] - pred.z[:, None, :]  # (N, C, 2)
        Sinv = np.linalg.inv(pred.S)
        maha = np.einsum("nci,nij,ncj->nc", d, Sinv, d)
        inside = (maha <= o.search_sigma**2) & (np.hypot(d[..., 0], d[..., 1]) <= o.max_search_px)
        n_idx, c_idx = np.nonzero(inside)
        if not len(n_idx):
            return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
        ref = np.stack([self.patches[int(i)] for i in pred.ids])
        score = features.zssd(ref[n_idx], desc[c_idx])
        ok = score < o.max_zssd
        n_idx, c_idx, score = n_idx[ok], c_idx[ok], score[ok]
        taken_c, taken_n = set(), set()
        keep = []
        for i in np.argsort(score, kind="stable"):
            if c_idx[i] in taken_c or n_idx[i] in taken_n:
                continue
            taken_c.add(c_idx[i])
            taken_n.add(n_idx[i])
            keep.append(i)
        keep = np.array(keep, np.int64)
        return c_idx[keep], n_idx[keep], score[keep]

    def new_corners(self, corners: np.ndarray, used: np.ndarray, predicted: np.ndarray,
                    matched: np.ndarray) -> np.ndarray:
        """Indices of the corners that start landmarks (the corners come strongest first)."""
        o = self.options
        cand = np.nonzero(~used)[0]
        taken = np.vstack([predicted.reshape(-1, 2), matched.reshape(-1, 2)])
        if len(taken) and len(cand):
            d = np.linalg.norm(corners[cand, None, :] - taken[None], axis=2).min(1)
            cand = cand[d >= o.min_new_distance_px]
        out: list[int] = []
        for i in cand:  # keep the new ones apart too: a short loop, at most new_per_image picks
            if len(out) >= o.new_per_image:
                break
            if out and np.min(np.hypot(*(corners[out] - corners[i]).T)) < o.min_new_distance_px:
                continue
            out.append(int(i))
        return np.array(out, np.int64)


@hookimpl
def register_sensors(register):
    register(CameraSensor)


@hookimpl
def register_modalities(register):
    register(CameraImages)
