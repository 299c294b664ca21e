"""The base of every config model: unknown keys refused, numbers finite, and a YAML boolean is not a number.

pydantic's lax mode reads `true` as 1 and accepts `.inf` and `.nan` for floats; a config that says
`filter.particles: true` or `measurement.offset: [.nan, 0, 0]` is a mistake, not a value, so every section of a
config (the core's and every plugin's options) derives from `Checked`.
"""

from __future__ import annotations

import typing
from typing import Any

from pydantic import BaseModel, ConfigDict, model_validator


def _numeric(annotation: Any) -> bool:
    """Whether a field's type is a number (int or float, or a union or tuple of them, or Optional)."""
    if annotation in (int, float):
        return True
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

