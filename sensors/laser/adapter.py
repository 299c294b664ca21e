"""The laser adapter (`sensor.kind: laser`): the step's raw scan in, range-bearing observations out.

`extractor` picks the feature extractor: `trees` (trees.py) is the Victoria Park method, `corners` (corners.py)
split-and-merge wall corners for buildings. Observations are in the
sensor's frame (range, bearing about its forward axis), as `measurement.offset` expects, without landmark ids
(association by maximum likelihood); each carries its descriptor (a trunk's diameter, a corner's angle) in the
annotations.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal

import numpy as np
from pydantic import Field

from sensors.laser import corners, trees
from slamcore.hookspecs import hookimpl
from slamcore.sensor import Observations, Prediction, Sensor, SensorOptions


class LaserSensorOptions(SensorOptions):
    kind: str = Field("laser", description="this sensor")
    extractor: Literal["trees", "corners"] = Field("trees", description="feature extractor")
    jump_m: float = Field(1.0, gt=0, description="trees: a range jump this large cuts the scan [m]")
    min_beams: int = Field(1, ge=1, description="trees: beams a trunk spans at least")
    min_diameter_m: float = Field(0.05, ge=0, description="trees: thinnest trunk [m]")
    max_diameter_m: float = Field(2.0, gt=0, description="trees: thickest trunk [m]")
    max_range_m: float = Field(30.0, gt=0, description="ignore returns beyond this [m]")
    gap_m: float = Field(0.3, gt=0, description="corners: points farther apart than this cut a wall [m]")
    split_m: float = Field(0.05, gt=0, description="corners: split a wall where a point is this far off its chord [m]")
    min_points: int = Field(6, ge=2, description="corners: points a wall has at least")
    min_length_m: float = Field(0.4, gt=0, description="corners: shortest wall [m]")
    min_angle_deg: float = Field(45.0, gt=0, lt=90, description="corners: walls meet at least this sharply [deg]")


class LaserSensor(Sensor):
    kind = "laser"
    Options = LaserSensorOptions

    def observe(self, step: Any, predicted: Callable[[], Prediction]) -> Observations:
        o = self.options
        found = []
        for scan in step.scans or ():
            if o.extractor == "trees":
                found.append(trees.extract(scan.ranges, scan.angle_min, scan.angle_max, o.jump_m, o.min_beams,
                                           o.min_diameter_m, o.max_diameter_m, o.max_range_m, -scan.mount[2]))
            else:  # the beams' angles are about the sensor's axis already
                found.append(corners.extract(scan.ranges, scan.angle_min, scan.angle_max, o.gap_m, o.split_m,
                                             o.min_points, o.min_length_m, o.min_angle_deg, o.max_range_m))
        z = np.vstack(found) if found else np.zeros((0, 3))
        return Observations(z[:, :2].copy(), None, {"descriptor": z[:, 2]}, descriptors=z[:, 2].copy())


@hookimpl
def register_sensors(register):
    register(LaserSensor)
