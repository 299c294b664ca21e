"""Motion and measurement models: parameters (pydantic, so they are config sections) and reference equations.

`Model`, `MotionModel` and `MeasurementModel` (slamcore.models.base) are the public base classes a plugin's model
derives from; the built-in diff_drive, unicycle, ackermann, range_bearing and camera are registered through the
`register_models` hook by the built-in plugin `slamcore.models.plugin`, as a third party's are.
"""

from slamcore.models.base import ConformanceCase, MeasurementModel, Model, MotionModel
from slamcore.models.camera import Camera
from slamcore.models.motion import Ackermann, DiffDrive, Unicycle, compose, wrap_angle
from slamcore.models.range_bearing import RangeBearing

__all__ = ["Ackermann", "Camera", "ConformanceCase", "DiffDrive", "MeasurementModel", "Model", "MotionModel",
           "RangeBearing", "Unicycle", "compose", "wrap_angle"]
