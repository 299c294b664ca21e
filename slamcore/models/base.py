"""The public base classes of motion and measurement models (the `register_models` hook registers their subclasses).

A model class is the pydantic section of the config that names it (`motion.model: NAME`, `measurement.model:
NAME`: its `model` field, a `Literal[NAME]`, is its `name`) and carries everything each backend needs of it:

- its float64 math, which the reference backend runs (a motion model's `_displacement`, `_jacobian`, `_controls`;
  a measurement model's `jacobians`, `initialize`, `sees`, ...);
- `device_constants()`: its parameters as the defines the device backends compile in (`slamcore.device`);
- `device_source()`: its branch of the shared device source (OpenCL C and GLSL alike), which
  `slamcore.device.splice` puts where `slamcore/device/motion.h` or `measure.h` says `#include "model:ROLE"`;
- `conformance_cases()`: the configurations `slamcore conformance` checks every backend under.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Annotated, Any, ClassVar

import numpy as np
from pydantic import AfterValidator, ConfigDict, Field

from slamcore.schema import Checked, Std

NOISE_ABS = "std of (u1, u2) per reading (per 1 s reading for rates), absolute; 0 or more (slamcore.schema.Std)"
NOISE_REL = "std of (u1, u2) per reading (per 1 s reading for rates), per unit of |u|; 0 or more"


def _scale(value: float) -> float:
    if value <= 0:
        raise ValueError("a calibration scale is the factor from a reading to the true (u1, u2), above 0 (1: the "
                         "reading as it is): 0 turns every reading into no motion and a negative one reverses it")
    return value


#: a calibration factor from a reading to the true control: above 0
Scale = Annotated[float, AfterValidator(_scale)]


@dataclass(frozen=True)
class ConformanceCase:
    """One input `slamcore conformance` checks every backend on (`slamcore.conformance.make_cases` builds its
    random state and observations). A motion model's case sets `motion` and the step's `controls`; a measurement
    model's sets `measurement`. What a case leaves None is the suite's: diff_drive with its readings, the
    range-bearing sensor, the suite's particle count."""

    name: str
    motion: MotionModel | None = None
    #: the step's control readings, rows (u1, u2, dt) of `motion`
    controls: tuple[tuple[float, float, float], ...] = ()
    measurement: MeasurementModel | None = None
    #: the landmarks observed (None: no observation), of the state's `fill` (fraction of the slots mapped)
    ids: tuple[int, ...] | None = (0, 2, 4, 5, 9, 11)
    fill: float = 0.5
    particles: int | None = None
    #: the suite's other settings: association ("known", "ml"), weights, gate_chi2, outliers, p_new, capacity,
    #: scheme, threshold, new_ids, log_weight_scale (slamcore.conformance)
    settings: Mapping[str, Any] = field(default_factory=dict)


class Model(Checked):
    """A motion or measurement model: a config section with its float64 math, device constants, device source and
    conformance cases. Subclass `MotionModel` or `MeasurementModel`, not this."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    #: "motion" or "measurement": the config section it is
    role: ClassVar[str] = ""
    #: the value of the section's `model` key (set from the class's `model` field)
    name: ClassVar[str] = ""

    @classmethod
    def __pydantic_init_subclass__(cls, **kwargs: Any) -> None:
        super().__pydantic_init_subclass__(**kwargs)
        tag = cls.model_fields.get("model")
        if tag is not None:
            cls.name = tag.default

    def device_constants(self) -> dict[str, int | float]:
        """The model's parameters as device defines (OpenCL -D, GLSL #define): NAME -> int or float (float32 on
        the device). The names are the model's own and must not repeat the core's (`slamcore.device`)."""
        return {}

    def device_source(self) -> str:
        """The model's branch of the device source, in the common subset of OpenCL C 1.2 and GLSL 3.30 that
        `slamcore/device/*.h` are written in (docs/architecture.md, "Device math, once")."""
        raise NotImplementedError(f"{self.role} model '{self.name}' has no device source")

    @classmethod
    def conformance_cases(cls) -> list[ConformanceCase]:
        """The configurations of this model that `slamcore conformance` checks every backend under."""
        return []


class MotionModel(Model):
    """A motion model: one control reading (u1, u2, dt) to a displacement (delta_s, delta_theta), which moves the
    pose by eq. 2 (`slamcore.models.motion`). A subclass writes `_displacement`, `_jacobian` (d(delta_s,
    delta_theta) / d(u1, u2), (..., 2, 2)) and `_controls` (the inverse, for the simulator) on calibrated
    readings; noise and calibration are this class's.

    `device_source()` is the body of the device's `displacement(u0, u1, dt)`: statements that set `d.ds` and
    `d.dth` (floats) from the calibrated readings `u0`, `u1` and `dt`, with its `device_constants()`."""

    role: ClassVar[str] = "motion"
    #: u1, u2 are rates integrated over dt (their noise std is per 1 s reading)
    rates: ClassVar[bool] = False

    noise_abs: tuple[Std, Std] = Field((0.0, 0.0), description=NOISE_ABS)
    noise_rel: tuple[Std, Std] = Field((0.0, 0.0), description=NOISE_REL)
    scale: tuple[Scale, Scale] = Field((1.0, 1.0), description="calibration: true (u1, u2) = scale * reading "
                                        "(each above 0)")

    def control_std(self, u: np.ndarray) -> np.ndarray:
        """Std of (u1, u2) for readings (..., 3): shape (..., 2)."""
        std = np.asarray(self.noise_abs) + np.asarray(self.noise_rel) * np.abs(u[..., :2])
        if self.rates:
            std = std / np.sqrt(np.maximum(u[..., 2:3], 1e-9))
        return std

    def _calibrated(self, u: np.ndarray) -> np.ndarray:
        if self.scale == (1.0, 1.0):
            return u
        c = np.array(u, dtype=float, copy=True)
        c[..., 0] *= self.scale[0]
        c[..., 1] *= self.scale[1]
        return c

    def displacement(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(delta_s, delta_theta) of readings (..., 3), after calibration."""
        return self._displacement(self._calibrated(u))

    def displacement_jacobian(self, u: np.ndarray) -> np.ndarray:
        """d(delta_s, delta_theta) / d(u1, u2) of the readings, shape (..., 2, 2)."""
        return self._jacobian(self._calibrated(u)) * np.asarray(self.scale)

    def controls(self, ds: np.ndarray, dth: np.ndarray, dt: np.ndarray) -> np.ndarray:
        """The readings (..., 3) that produce the displacement (the simulator's odometry)."""
        u = self._controls(ds, dth, dt)
        u[..., 0] /= self.scale[0]
        u[..., 1] /= self.scale[1]
        return u

    def _displacement(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def _jacobian(self, u: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _controls(self, ds: np.ndarray, dth: np.ndarray, dt: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class MeasurementModel(Model):
    """A measurement model of landmarks: `dim` floats of EKF mean each, `anchor_dim` of anchor, observations of
    `obs_dim` (2). A subclass gives `Q`, `predict`, `jacobians`, `initialize`, `sees`, `points` and `wrap`
    (float64, on arrays of any leading shape: the generic reference path, slamcore/reference/generic.py).

    `device_source()` defines the device interface of `slamcore/device/measure.h`: `meas_jacobians`,
    `meas_innovation`, `meas_sees` and `meas_initialize`."""

    role: ClassVar[str] = "measurement"
    dim: ClassVar[int] = 2
    anchor_dim: ClassVar[int] = 0
    obs_dim: ClassVar[int] = 2

    @property
    def Q(self) -> np.ndarray:
        """The observation noise covariance (obs_dim, obs_dim)."""
        raise NotImplementedError

    def bearing_range_mount(self) -> tuple[float, float, float] | None:
        """Where the sensor sits on the vehicle (x forward, y left [m], yaw [rad]) when an observation is (range,
        bearing) of a 2-D point landmark from the sensor, with noise `Q` over (range, bearing): what `slamcore
        smooth` takes as bearing-range factors of the sensor's pose. None (the default) for any other model."""
        return None


__all__ = ["NOISE_ABS", "NOISE_REL", "ConformanceCase", "MeasurementModel", "Model", "MotionModel", "Scale"]
