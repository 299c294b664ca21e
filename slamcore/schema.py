"""The base of every config model: unknown keys refused, numbers finite, and a YAML boolean is not a number.

pydantic's lax mode reads `true` as 1 and accepts `.inf` and `.nan` for floats; a config that says
`filter.particles: true` or `measurement.offset: [.nan, 0, 0]` is a mistake, not a value, so every section of a
config (the core's and every plugin's options) derives from `Checked`.

A value can also be finite and still give a wrong answer (issue 27, rule 3). The noise of every model is typed
here, once, and every config model (motion, measurement, the sources' made-up noise, any plugin's) uses these
types for its standard deviations, so the rule is the same wherever a noise is written:

- `Std`: a standard deviation (or a variance, or a noise scale), at least 0 (0: no noise). A negative std is no
  noise the filter can mean: its square is a positive variance, so `noise_abs: [-1, -1]` used to run as `[1, 1]`.
- `PositiveStd`: a std above 0, where its variance is inverted (a measurement's Q, a landmark's prior): 0 would
  make the innovation covariance singular.
- `AngleStdDeg` and `PositiveAngleStdDeg`: an angular std in degrees, also at most `MAX_ANGLE_STD_DEG` (45).
  An angle lives on a circle and is wrapped to (-180, 180]; the EKF updates of FB2 to FB4 take its error as a
  Gaussian on a line through the linearised model. At 45 degrees four standard deviations reach the wrap at 180,
  so the wrapped Gaussian differs from the one on a line by under 10^-4 of its mass, and the linearisation's
  error (1 - cos of a 1-sigma turn) is under 30 %. Beyond that the noise spans the circle: at 359 degrees a
  bearing says nothing, and the update's answer is arbitrary (a map error of 11.6 m with exit 0, once).
"""

from __future__ import annotations

import typing
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, ConfigDict, model_validator


def _numeric(annotation: Any) -> bool:
    """Whether a field's type is a number (int or float, or a union or tuple of them, or Optional; `Annotated`
    ones such as `Std` or pydantic's `PositiveFloat` included)."""
    if annotation in (int, float):
        return True
    if typing.get_origin(annotation) is Annotated:
        return _numeric(typing.get_args(annotation)[0])
    args = typing.get_args(annotation)
    return bool(args) and all(a is type(None) or a is Ellipsis or _numeric(a) for a in args)


def _bools(value: Any) -> bool:
    return isinstance(value, bool) or (isinstance(value, (list, tuple)) and any(isinstance(v, bool) for v in value))


MAX_MAGNITUDE = 1e12  # no quantity of a config comes near it, and its square stays finite in float64


def _too_big(value: Any) -> float | None:
    if isinstance(value, float) and abs(value) > MAX_MAGNITUDE:
        return value
    if isinstance(value, (list, tuple)):
        return next((v for v in map(_too_big, value) if v is not None), None)
    return None


MAX_ANGLE_STD_DEG = 45.0  # the widest angular noise a linearised (EKF) update means: the module's docstring says why


def _std(value: float) -> float:
    if value < 0:
        raise ValueError("a standard deviation cannot be negative (its square would be the variance of the "
                         "opposite value); write its size, 0 or more (0: no noise)")
    return value


def _positive_std(value: float) -> float:
    if value <= 0:
        raise ValueError("this standard deviation must be above 0: its variance is inverted (a measurement's "
                         "noise, a prior), and 0 or less makes that singular; write its size")
    return value


def _angle_std_deg(value: float) -> float:
    if value > MAX_ANGLE_STD_DEG:
        raise ValueError(f"this angular std is beyond {MAX_ANGLE_STD_DEG:g} deg, the widest a linearised (EKF) "
                         "update can mean (four stds reach the wrap at 180 deg; beyond, the noise spans the circle); "
                         f"give the std in degrees, at most {MAX_ANGLE_STD_DEG:g}")
    return value


#: a standard deviation, variance or noise scale: 0 or more (0: no noise)
Std = Annotated[float, AfterValidator(_std)]
#: a standard deviation whose variance is inverted (a measurement's noise, a prior): above 0
PositiveStd = Annotated[float, AfterValidator(_positive_std)]
#: an angular std in degrees: 0 to MAX_ANGLE_STD_DEG
AngleStdDeg = Annotated[float, AfterValidator(_std), AfterValidator(_angle_std_deg)]
#: an angular std in degrees whose variance is inverted (a bearing's noise): above 0, at most MAX_ANGLE_STD_DEG
PositiveAngleStdDeg = Annotated[float, AfterValidator(_positive_std), AfterValidator(_angle_std_deg)]


class Checked(BaseModel):
    """A config section: `extra="forbid"`, `allow_inf_nan=False`, booleans refused where numbers are expected,
    and no real number beyond +-1e12 (a noise of 1e308 would overflow when squared)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _no_bools_for_numbers(cls, data: Any) -> Any:
        if isinstance(data, dict):
            for name, field in cls.model_fields.items():
                if name in data and _numeric(field.annotation) and _bools(data[name]):
                    raise ValueError(f"{name}: {data[name]!r} is a yes/no value, not a number; write the number")
        return data

    @model_validator(mode="after")
    def _sane_magnitudes(self) -> Checked:
        for name in type(self).model_fields:
            big = _too_big(getattr(self, name))
            if big is not None:
                raise ValueError(f"{name}: {big:g} is beyond +-{MAX_MAGNITUDE:g}, which no quantity of a config "
                                 "needs; write the value in the unit the key names")
        return self

