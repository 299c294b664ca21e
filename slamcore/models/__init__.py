"""Motion and measurement models: parameters (pydantic, so they are config sections) and reference equations."""

from slamcore.models.motion import Ackermann, DiffDrive, MotionModel, Unicycle, compose, wrap_angle
from slamcore.models.range_bearing import RangeBearing

__all__ = ["Ackermann", "DiffDrive", "MotionModel", "RangeBearing", "Unicycle", "compose", "wrap_angle"]
