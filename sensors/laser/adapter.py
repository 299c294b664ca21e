"""The laser adapter (`sensor.kind: laser`): the step's raw scans in, range-bearing observations out.

`sensor.extractor.kind` picks the feature extractor, itself a plugin (hook `register_extractors`): `trees`
(trees.py, the Victoria Park method), `poles` (poles.py, bright reflectors), `corners` (corners.py, split-and-merge
wall corners for buildings); the rest of `sensor.extractor` is that extractor's options. Observations are in the
sensor's frame (range, bearing about its forward axis: the beam angle plus the scan's mounting yaw), as
`measurement.offset` expects, without landmark ids (association by maximum likelihood); each carries its
descriptor (a trunk's diameter, a corner's angle) for `filter.association.descriptor_gate` and the log.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from pydantic import Field, ValidationError, field_validator
from slamcore_laser.modality import LaserScans

from slamcore.config import describe_validation_error
from slamcore.errors import ConfigError, warn_once
from slamcore.hookspecs import hookimpl
from slamcore.plugins import get_registry
from slamcore.sensor import Observations, Prediction, Sensor, SensorOptions
from slamcore.sources import LASER


class LaserSensorOptions(SensorOptions):
    kind: str = Field("laser", description="this sensor")
    extractor: dict[str, Any] = Field({"kind": "trees"}, description="feature extractor: `kind` (trees, poles, "
                                      "corners or a plugin's) and its options; a bare name is its defaults")
    max_range_m: float = Field(30.0, gt=0, description="features farther than this are dropped [m]")

    @field_validator("extractor", mode="before")
    @classmethod
    def _bare_name(cls, v: Any) -> Any:
        return {"kind": v} if isinstance(v, str) else v


class LaserSensor(Sensor):
    kind = "laser"
    modality = LASER
    gives_ids = False  # features without ids: maximum-likelihood association
    Options = LaserSensorOptions

    def __init__(self, options: LaserSensorOptions, config: Any):
        super().__init__(options, config)
        section = dict(options.extractor)
        cls = get_registry().extractor("laser", str(section.get("kind", "trees")))
        try:
            self.extractor = cls(cls.Options.model_validate(section))
        except ValidationError as exc:
            raise ConfigError(f"config: {describe_validation_error(exc, 'sensor.extractor.', cls.Options)}") from None

    def observe(self, step: Any, predicted: Callable[[], Prediction]) -> Observations:
        found = []
        for scan in step.raw.get(self.modality, ()):
            for name in self.extractor.needs:
                if getattr(scan, name, None) is None:
                    warn_once(f"sensor.extractor.kind: {self.extractor.kind} needs the scans' {name}, and the "
                              f"scans of source.kind: {self.config.source.kind} have none, so it finds nothing; "
                              "choose another extractor or a source that records them")
            z = self.extractor.extract(scan)
            z[:, 1] = np.arctan2(np.sin(z[:, 1] + scan.mount[2]), np.cos(z[:, 1] + scan.mount[2]))
            found.append(z[z[:, 0] <= self.options.max_range_m])
        z = np.vstack(found) if found else np.zeros((0, 3))
        return Observations(z[:, :2].copy(), None, {"descriptor": z[:, 2]}, descriptors=z[:, 2].copy())


@hookimpl
def register_sensors(register):
    register(LaserSensor)


@hookimpl
def register_modalities(register):
    register(LaserScans)
