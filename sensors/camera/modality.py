"""The camera's raw data (`Step.raw["camera"]`): a grey image (H, W) uint8 per step, logged as PNG on
/camera/image (lossless: a replay runs the adapter on the same pixels) with the pinhole calibration of
`measurement` on /camera/calibration."""

from __future__ import annotations

import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

from slamcore.models.camera import Camera
from slamcore.record import LogChannels, Modality
from slamcore.record.foxglove import stamp
from slamcore.sources import CAMERA

IMAGE = "/camera/image"
CALIBRATION = "/camera/calibration"


def compressed_image(t: float, png: bytes, frame: str = "camera") -> bytes:
    """A `foxglove.CompressedImage` of a PNG."""
    return CompressedImage(timestamp=stamp(t), frame_id=frame, data=png, format="png").SerializeToString()


def camera_calibration(t: float, cam: Camera, frame: str = "camera") -> bytes:
    """A `foxglove.CameraCalibration` of the pinhole model (no distortion)."""
    K = [cam.fku, 0.0, cam.cu, 0.0, cam.fkv, cam.cv, 0.0, 0.0, 1.0]
    P = [cam.fku, 0.0, cam.cu, 0.0, 0.0, cam.fkv, cam.cv, 0.0, 0.0, 0.0, 1.0, 0.0]
    return CameraCalibration(timestamp=stamp(t), frame_id=frame, width=cam.width, height=cam.height_px,
                             distortion_model="plumb_bob", D=[0.0] * 5, K=K, R=[1, 0, 0, 0, 1, 0, 0, 0, 1],
                             P=P).SerializeToString()


class CameraImages(Modality):
    """One image a step, at the step's time; its calibration with it where the measurement is a camera."""

    key = CAMERA
    topic = IMAGE
    channels = {IMAGE: "CompressedImage", CALIBRATION: "CameraCalibration"}
    step_field = "image"
    description = "a camera image"

    def encode(self, log: LogChannels, t: float, data: np.ndarray) -> None:
        import cv2

        if isinstance(self.measurement, Camera):
            log.put(CALIBRATION, t, camera_calibration(t, self.measurement))
        ok, png = cv2.imencode(".png", data)
        log.put(IMAGE, t, compressed_image(t, png.tobytes()))

    def decode(self, data: bytes) -> np.ndarray:
        import cv2

        return cv2.imdecode(np.frombuffer(CompressedImage.FromString(data).data, np.uint8), cv2.IMREAD_UNCHANGED)
