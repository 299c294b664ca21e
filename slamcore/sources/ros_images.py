"""ROS images as the camera sensor takes them (`Step.raw["camera"]`: a grey (H, W) uint8 array):
sensor_msgs/msg/Image in an 8-bit encoding (mono8 as it is; colour made grey as OpenCV does,
0.299 R + 0.587 G + 0.114 B), sensor_msgs/msg/CompressedImage in any format OpenCV decodes (PNG: lossless), and the
pinhole intrinsics of a sensor_msgs/msg/CameraInfo."""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np

from slamcore.errors import ConfigError

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"


@cache
def _encodings() -> dict[str, tuple[int, int | None]]:
    """The Image encodings read: their channels, and OpenCV's conversion to grey (None: grey already)."""
    import cv2

    return {"mono8": (1, None), "8UC1": (1, None), "rgb8": (3, cv2.COLOR_RGB2GRAY), "bgr8": (3, cv2.COLOR_BGR2GRAY),
            "8UC3": (3, cv2.COLOR_BGR2GRAY), "rgba8": (4, cv2.COLOR_RGBA2GRAY), "bgra8": (4, cv2.COLOR_BGRA2GRAY),
            "8UC4": (4, cv2.COLOR_BGRA2GRAY)}


def grey_image(msg: Any, msgtype: str, where: str) -> np.ndarray:
    """The grey (H, W) uint8 pixels of an Image or CompressedImage message, or one line saying why not."""
    import cv2

    if msgtype == COMPRESSED:
        image = cv2.imdecode(np.asarray(msg.data, np.uint8), cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise ConfigError(f"{where}: not a readable image (format {msg.format or 'not given'})")
        return image
    if msg.encoding not in _encodings():
        raise ConfigError(f"{where} has encoding {msg.encoding or '(none)'}; the camera sensor takes 8-bit images: "
                          f"{', '.join(_encodings())}; convert it (image_proc) or publish a CompressedImage")
    channels, to_grey = _encodings()[msg.encoding]
    h, w, row = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, np.uint8)
    if row < w * channels or data.size < h * row:
        raise ConfigError(f"{where}: {data.size} bytes do not hold {h} rows of {row} ({w} px of {msg.encoding})")
    pixels = data[:h * row].reshape(h, row)[:, :w * channels]
    if to_grey is None:
        return np.ascontiguousarray(pixels)
    return cv2.cvtColor(np.ascontiguousarray(pixels.reshape(h, w, channels)), to_grey)


def intrinsics(msg: Any, where: str) -> dict[str, float | int]:
    """The Camera model's fields (fku, fkv, cu, cv, width, height_px) of a CameraInfo: its K, which must be a
    pinhole without distortion (the camera model has none: a distorted camera's image_rect and its CameraInfo)."""
    k = np.asarray(msg.k if hasattr(msg, "k") else msg.K, float)  # ROS 1 names them K and D
    if k.shape != (9,) or k[0] <= 0 or k[4] <= 0:
        raise ConfigError(f"{where}: its K is not a camera matrix ({k.size} values; 9 with positive focal lengths "
                          "K[0] and K[4] expected: an uncalibrated camera?); calibrate it or set the camera's "
                          "measurement.fku, fkv, cu, cv and source.camera_info to a calibrated topic")
    d = np.asarray(msg.d if hasattr(msg, "d") else msg.D, float)
    if np.any(d != 0):
        raise ConfigError(f"{where}: the camera has distortion {d.tolist()} ({msg.distortion_model}); the camera "
                          "model has none: use the rectified image (image_rect) and its CameraInfo")
    return {"fku": float(k[0]), "fkv": float(k[4]), "cu": float(k[2]), "cv": float(k[5]), "width": int(msg.width),
            "height_px": int(msg.height)}
