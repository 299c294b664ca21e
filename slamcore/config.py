"""The YAML configuration of a run, validated by pydantic. Every field has a default; see docs/configuration.md."""

from __future__ import annotations

import types
import typing
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from slamcore.errors import ConfigError
from slamcore.models import Ackermann, DiffDrive, RangeBearing, Unicycle


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class AssociationConfig(_Strict):
    method: Literal["known", "ml"] = Field("known", description="known ids, or per-particle maximum likelihood")
    new_landmark_p: float = Field(1e-3, gt=0, lt=1, description="p0: below this likelihood an observation is new")


class ResamplingConfig(_Strict):
    scheme: Literal["systematic", "stratified", "multinomial", "residual"] = "systematic"
    threshold: float = Field(0.5, ge=0, le=1, description="resample when N_eff < threshold * particles")


class FilterConfig(_Strict):
    particles: int = Field(100, gt=0)
    map_capacity: int = Field(128, gt=0, description="landmark slots per particle")
    map_full: Literal["drop_least_seen", "error"] = "drop_least_seen"
    existence_initial: int = Field(1, ge=0, description="existence counter of a new landmark")
    association: AssociationConfig = AssociationConfig()
    resampling: ResamplingConfig = ResamplingConfig()


class BackendsConfig(_Strict):
    default: str = Field("numpy", description="backend of every block without an override")
    FB1: str | None = None
    association: str | None = None
    FB2: str | None = None
    FB3: str | None = None
    FB4: str | None = None
    FB5: str | None = None
    options: dict[str, dict[str, Any]] = Field(default_factory=dict, description="per-backend options")

    def for_block(self, block: str) -> str:
        return getattr(self, block) or self.default


class SourceConfig(BaseModel):
    """`kind` picks the source plugin; the other keys are that source's options."""

    model_config = ConfigDict(extra="allow")
    kind: str = "sim"
    path: str | None = None


class OutputConfig(_Strict):
    progress: bool | None = Field(None, description="progress bar (default: on a terminal)")
    plot: bool = Field(True, description="write trajectory.png")


MotionConfig = Annotated[DiffDrive | Unicycle | Ackermann, Field(discriminator="model")]


class RunConfig(_Strict):
    seed: int = Field(0, ge=0, description="seed of every random draw")
    steps: int | None = Field(None, gt=0, description="stop after this many steps (default: the whole source)")
    source: SourceConfig = SourceConfig()
    motion: MotionConfig = DiffDrive()
    measurement: RangeBearing = RangeBearing()
    filter: FilterConfig = FilterConfig()
    backends: BackendsConfig = BackendsConfig()
    output: OutputConfig = OutputConfig()


def _allowed_keys(loc: tuple) -> tuple[str, list[str]]:
    """Walk a pydantic error location through the models; return the dotted key and the allowed keys there."""
    model: Any = RunConfig
    shown: list[str] = []
    allowed: list[str] = []
    parts = list(loc)
    while parts:
        part = parts.pop(0)
        if isinstance(model, type) and issubclass(model, BaseModel):
            allowed = list(model.model_fields)
            shown.append(str(part))
            field = model.model_fields.get(str(part))
            model = field.annotation if field else None
            continue
        members = _union_members(model)
        if members:
            tagged = [m for m in members if getattr(m, "model_fields", {}).get("model")
                      and m.model_fields["model"].default == part]
            if tagged:
                model = tagged[0]
                continue
            model = next((m for m in members if isinstance(m, type) and issubclass(m, BaseModel)), None)
            parts.insert(0, part)
            continue
        shown.append(str(part))
        model = None
    return ".".join(shown), allowed


def _union_members(tp: Any) -> tuple:
    origin = typing.get_origin(tp)
    if origin is Annotated:
        return _union_members(typing.get_args(tp)[0])
    if origin in (typing.Union, types.UnionType):
        return typing.get_args(tp)
    return ()


def describe_validation_error(exc: ValidationError, prefix: str = "", root: type[BaseModel] | None = None) -> str:
    """One line for the first error: the key, the bad value, what is allowed."""
    err = exc.errors()[0]
    if root is None:
        key, allowed = _allowed_keys(err["loc"])
    else:
        key = ".".join(str(p) for p in err["loc"])
        allowed = list(root.model_fields)
    key = prefix + key
    if err["type"] == "extra_forbidden":
        return f"unknown key '{key}' (allowed here: {', '.join(allowed)})"
    return f"{key}: {err['msg']} (got {err.get('input')!r})"


def parse_config(data: Any, origin: str = "config") -> RunConfig:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{origin}: the top level must be a mapping of keys, got {type(data).__name__}")
    try:
        return RunConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"{origin}: {describe_validation_error(exc)}") from None


def apply_override(data: dict, assignment: str) -> None:
    """Apply one `--set key.path=value` (value parsed as YAML) to the raw config mapping."""
    if "=" not in assignment:
        raise ConfigError(f"--set {assignment!r}: expected key.path=value")
    key, raw = assignment.split("=", 1)
    try:
        value = yaml.safe_load(raw) if raw else None
    except yaml.YAMLError:
        value = raw
    node = data
    parts = key.strip().split(".")
    for part in parts[:-1]:
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        if not isinstance(child, dict):
            raise ConfigError(f"--set {key}: '{part}' is a value, not a section")
        node = child
    node[parts[-1]] = value


def load_raw(path: str | Path | None) -> dict:
    """Read a YAML file into a mapping (an empty one for no file)."""
    if path is None:
        return {}
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read the config ({exc.strerror}); check the path") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{p}: malformed YAML{where}: {problem}; fix the file") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: the top level must be a mapping of keys, got {type(data).__name__}")
    return data


def load_config(path: str | Path | None, overrides: list[str] | tuple[str, ...] = ()) -> RunConfig:
    """Load a YAML config, apply `--set` overrides, validate."""
    data = load_raw(path)
    for assignment in overrides:
        apply_override(data, assignment)
    return parse_config(data, str(path) if path else "config")


def dump_config(cfg: RunConfig) -> str:
    """The fully resolved config as YAML."""
    return yaml.safe_dump(cfg.model_dump(mode="json"), sort_keys=False)
