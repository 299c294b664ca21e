"""Motion and measurement models: parameters (pydantic, so they are config sections) and reference equations."""

from slamcore.models.camera import Camera
from slamcore.models.motion import Ackermann, DiffDrive, MotionModel, Unicycle, compose, wrap_angle
from slamcore.models.range_bearing import RangeBearing

MeasurementModel = RangeBearing | Camera

__all__ = ["Ackermann", "Camera", "DiffDrive", "MeasurementModel", "MotionModel", "RangeBearing", "Unicycle",
           "compose", "wrap_angle"]
