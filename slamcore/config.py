"""The YAML configuration of a run, validated by pydantic. Every field has a default; see docs/configuration.md."""

from __future__ import annotations

import os
import re
import sys
import types
import typing
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, SerializeAsAny, ValidationError, field_validator, model_validator
from pydantic_core import PydanticCustomError

from slamcore import yaml_strict
from slamcore.errors import ConfigError
from slamcore.inputs import is_dev_null, open_input
from slamcore.models import DiffDrive, MeasurementModel, Model, MotionModel, RangeBearing
from slamcore.schema import Checked


class _Strict(Checked):
    pass


class AssociationConfig(_Strict):
    method: Literal["known", "ml"] = Field("known", description="known ids, or per-particle maximum likelihood")
    new_landmark_p: float = Field(1e-3, gt=0, lt=1, description="p0: below this likelihood an observation is new")
    gate_chi2: float | None = Field(None, gt=0, description="known ids: an observation whose Mahalanobis "
                                    "distance squared exceeds this is an outlier (default: no gate)")
    descriptor_gate: float | None = Field(None, gt=0, description="maximum likelihood: an observation may match "
                                          "a landmark only if their descriptors (a trunk's diameter) differ by at "
                                          "most this (default: no gate)")
    order: Literal["sequential", "best_first"] = Field(
        "sequential", description="maximum likelihood: each particle assigns a step's observations in their order "
        "(each takes its most likely free slot), or best first (the most likely (observation, slot) pair of all "
        "is assigned, then the next among the rest: greedy one-to-one)")
    joint: bool = Field(False, description="maximum likelihood: re-decide a step's ambiguous observations (two "
                        "slots above p0; at most 3 a particle, the closest calls) by joint compatibility: the "
                        "assignment whose observations are most likely together, through the pose they share")

    @model_validator(mode="after")
    def _ml_options_need_ml(self) -> AssociationConfig:
        """An option of maximum likelihood under known ids would be silently without effect: refused."""
        if self.method == "known":
            for key, off in (("order", "sequential"), ("joint", False), ("descriptor_gate", None)):
                if getattr(self, key) != off:
                    raise ValueError(f"'{key}' chooses among landmarks under maximum likelihood, but method is "
                                     "known (the observations' ids decide); set method: ml or remove the key")
        return self


class ResamplingConfig(_Strict):
    scheme: Literal["systematic", "stratified", "multinomial", "residual"] = Field(
        "systematic", description="resampling scheme")
    threshold: float = Field(0.5, ge=0, le=1, description="resample when N_eff < threshold * particles")


class FilterConfig(_Strict):
    particles: int = Field(100, gt=0, description="number of particles M")
    map_capacity: int = Field(128, gt=0, description="landmark slots per particle")
    map_full: Literal["drop_least_seen", "error"] = Field(
        "drop_least_seen", description="a new landmark in a full map replaces the least-seen one, or stops the run")
    # at most 10^6: the counter is an int32 on every backend (lm_exist), and sightings add to it
    existence_initial: int = Field(1, ge=0, le=1_000_000, description="existence counter of a new landmark")
    existence_miss: int = Field(1, ge=0, le=1_000_000,
                                description="lost by a landmark in view but not observed (0: never removed)")
    association: AssociationConfig = AssociationConfig()
    resampling: ResamplingConfig = ResamplingConfig()
    weights: Literal["joint", "per_observation"] = Field(
        "joint", description="importance weight of a step's matches: joint (each one's density under the pose "
        "Gaussian FB2 has folded so far; together the likelihood of all of them given the particle's past) or "
        "per_observation (each one's density at the prediction with R, multiplied: fastslam2-math.md's, which "
        "counts the pose's uncertainty once per sighting)")
    estimate: Literal["cluster", "mean"] = Field(
        "cluster", description="the answer a step: the weighted mean of the dominant cluster (follows one "
        "hypothesis when the particles split), or of all particles (reduced on the device; for GPU runs at large M)")
    estimate_link_m: float = Field(2.0, gt=0, allow_inf_nan=False, description="cluster: particles closer than "
                                   "this share a cluster; a gap wider than 2.83 times it separates two [m]")
    estimate_follow: bool = Field(False, description="a continuous answer: the last one carried by each step's "
                                  "odometry and pulled toward the estimate by at most estimate_follow_m and "
                                  "estimate_follow_deg a step; a change of hypothesis is logged on /slam/events")
    estimate_follow_m: float = Field(1.0, gt=0, allow_inf_nan=False,
                                     description="estimate_follow: the largest position correction a step [m]")
    estimate_follow_deg: float = Field(10.0, gt=0, le=180, allow_inf_nan=False,
                                       description="estimate_follow: the largest heading correction a step [deg]")


class BackendsConfig(_Strict):
    default: str = Field("numpy", description="backend of every block without an override")
    FB1: str | None = Field(None, description="backend of FB1 (default: backends.default)")
    association: str | None = Field(None, description="backend of association (default: backends.default)")
    FB2: str | None = Field(None, description="backend of FB2 (default: backends.default)")
    FB3: str | None = Field(None, description="backend of FB3 (default: backends.default)")
    FB4: str | None = Field(None, description="backend of FB4 (default: backends.default)")
    FB5: str | None = Field(None, description="backend of FB5 (default: backends.default)")
    options: dict[str, dict[str, Any]] = Field(default_factory=dict, description="per-backend options")
    sync: Literal["block", "step"] = Field(
        "block", description="block: every block finishes before the next (its host time is its whole cost, as "
        "Table 1); step: backends finish once a step, launches running ahead of kernels (device backends then "
        "report their own device time a block)")
    chunk: int = Field(32, ge=1, le=4096, description="under sync: step without a sensor, the steps a device backend "
                       "runs in one call with one wait (Backend.compute_steps); a sink that reads the particle set "
                       "at a step ends a chunk there (Sink.reads_particles), and a stop is taken at a chunk's end; "
                       "1 to 4096, 1: a step at a time")

    def for_block(self, block: str) -> str:
        return getattr(self, block) or self.default


class SourceConfig(Checked):
    """`kind` picks the source plugin; the other keys are that source's options."""

    model_config = ConfigDict(extra="allow")
    kind: str = Field("sim", description="source plugin (`slamcore plugins` lists them)")
    path: str | None = Field(None, description="dataset folder or file, for sources that read one: `${VAR}`, `$VAR` "
                             "and `~` are expanded (the shipped configs use `${SLAMCORE_DATA}`); a relative path "
                             "is taken from the config file's folder, or from the working directory under `--set`")


class SensorConfig(Checked):
    """`kind` picks the sensor adapter (none: the source's observations pass through); the other keys are its
    options."""

    model_config = ConfigDict(extra="allow")
    kind: str = Field("none", description="sensor adapter (`slamcore plugins` lists them); none: pass-through")

    @model_validator(mode="after")
    def _none_takes_no_options(self) -> SensorConfig:
        if self.kind == "none" and self.model_extra:
            key = next(iter(self.model_extra))
            raise ValueError(f"'{key}' is an option of a sensor adapter, but sensor.kind is none (the source's "
                             "observations pass through); set sensor.kind or remove the key")
        return self


#: the keys that moved into a sink's own options, and where they are now (a config that still has one is told)
MOVED_TO_SINKS = {"progress": "output.sinks.progress.enabled", "plot": "output.sinks.plot.enabled",
                  "mcap": "output.sinks.mcap.enabled", "particles_every": "output.sinks.mcap.particles_every",
                  "landmarks_every": "output.sinks.mcap.landmarks_every",
                  "path_every": "output.sinks.mcap.path_every", "mcap_compression": "output.sinks.mcap.compression",
                  "mcap_chunk_kib": "output.sinks.mcap.chunk_kib"}


class OutputConfig(_Strict):
    best_path: bool = Field(False, description="keep every particle's pose and ancestor each step and write the "
                            "final best particle's whole path (best_path.tum); costs M x steps x 28 bytes")
    sinks: dict[str, Any] = Field(
        default_factory=dict, description="each sink's options by its name (`slamcore plugins` lists the sinks and "
        "their options: grid, mcap, plot, progress, a plugin's), validated by the sink; `false` leaves a sink out")

    @model_validator(mode="before")
    @classmethod
    def _moved(cls, data: Any) -> Any:
        moved = [k for k in MOVED_TO_SINKS if isinstance(data, dict) and k in data]
        if moved:
            raise ValueError("; ".join(f"output.{k} is now {MOVED_TO_SINKS[k]}" for k in moved))
        return data


#: The `motion` and `measurement` sections: any registered model of the role (`Registry.models`), picked by the
#: section's `model` key and validated by that class (`_model_section`); dumped with that class's keys.
MotionConfig = SerializeAsAny[MotionModel]
MeasurementConfig = SerializeAsAny[MeasurementModel]


def _section_error(title: str, errors: list[dict]) -> ValidationError:
    return ValidationError.from_exception_data(title, [
        {"type": e["type"], "loc": e["loc"], "input": e["input"], **({"ctx": e["ctx"]} if "ctx" in e else {})}
        for e in errors])


def _model_section(role: str, value: Any) -> Any:
    """A `motion` or `measurement` section validated by the registered model class its `model` key names. Its
    errors are located under that name, as a tagged union's are (`motion.diff_drive.track_width`), so that
    `describe_validation_error` names the key and the keys allowed there; an unknown name is one line naming the
    installed models of the role."""
    if isinstance(value, Model):
        return value  # an instance (a library user's) is checked by the field's type
    if not isinstance(value, dict):
        raise ValueError(f"expected a section of keys ({role}.model: NAME and that model's own)")
    if "model" not in value:
        raise _section_error(role, [{"type": PydanticCustomError("model_missing", "{reason}", {
            "reason": f"give {role}.model too (the model these keys belong to)"}), "loc": (), "input": value}])
    from slamcore.plugins import get_registry

    name = value["model"]
    try:
        cls = get_registry().model(role, str(name))
    except ConfigError as exc:
        raise _section_error(role, [{"type": PydanticCustomError("model_unknown", "{reason}", {
            "reason": str(exc).removeprefix(f"{role}.model: ")}), "loc": ("model",), "input": value}]) from None
    try:
        return cls.model_validate(value)
    except ValidationError as exc:
        raise _section_error(role, [{**e, "loc": (cls.name, *e["loc"])} for e in exc.errors()]) from None


class RunConfig(_Strict):
    seed: int = Field(0, ge=0, lt=2**64, description="seed of every random draw (0 to 2^64 - 1)")
    steps: int | None = Field(None, gt=0, description="stop after this many steps (default: the whole source)")
    source: SourceConfig = SourceConfig()
    sensor: SensorConfig = SensorConfig()
    motion: MotionConfig = DiffDrive()
    measurement: MeasurementConfig = RangeBearing()
    filter: FilterConfig = FilterConfig()
    backends: BackendsConfig = BackendsConfig()
    output: OutputConfig = OutputConfig()

    @field_validator("motion", "measurement", mode="before")
    @classmethod
    def _registered_model(cls, value: Any, info: Any) -> Any:
        return _model_section(info.field_name, value)


def _allowed_keys(loc: tuple) -> tuple[str, list[str]]:
    """Walk a pydantic error location through the models; return the dotted key and the allowed keys there."""
    model: Any = RunConfig
    shown: list[str] = []
    allowed: list[str] = []
    parts = list(loc)
    while parts:
        part = parts.pop(0)
        if isinstance(model, type) and issubclass(model, Model) and model.role and not model.name:
            from slamcore.plugins import get_registry  # a model section: its class, by the name in the location

            named = get_registry().models.get((model.role, str(part)))
            if named is not None:
                model = named
                continue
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
    key = (prefix + key).rstrip(".")
    if err["type"] == "extra_forbidden":
        return f"unknown key '{key}' (allowed here: {', '.join(allowed) or 'none'})"
    msg = err["msg"].removeprefix("Value error, ")
    got = err.get("input")
    shown = "" if isinstance(got, dict) else f" (got {got!r})"  # a section's own check names its values
    return f"{key}: {msg}{shown}"


def parse_config(data: Any, origin: str = "config") -> RunConfig:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{origin}: the top level must be a mapping of keys, got {type(data).__name__}")
    source = data.get("source")
    if isinstance(source, dict) and isinstance(source.get("path"), str) and source["path"].strip():
        # every door (run, replay, bench, sweep) records a path that re-runs from any folder: absolute (a path
        # load_config took from the config file's folder already is; any other is from the working directory)
        source["path"] = resolve_path(source["path"], Path.cwd(), f"{origin}: source.path")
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
        value = yaml_strict.load(raw, f"--set {key}") if raw else None
    except yaml_strict.MalformedYAMLError:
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
    """Read a YAML file into a mapping (an empty one for no file), through the strict loader (`yaml_strict`)."""
    if path is None:
        return {}
    p = Path(path)
    try:
        with open_input(p, "a config") as f:  # a regular file: not a FIFO or a device (slamcore.inputs)
            text = f.read(yaml_strict.MAX_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read the config ({exc.strerror}); check the path") from None
    data = load_text(text, str(p))
    if not data and not is_dev_null(p):
        raise ConfigError(f"{p}: the config holds no keys (an empty file: did the command that wrote it fail?); "
                          "write the run's keys, or run /dev/null for the simulator's defaults")
    return data


def load_text(text: str | bytes | None, origin: str) -> dict:
    """A config's YAML text (a file's, or one recorded in a log) into a mapping, through the strict loader."""
    data = None if text is None else yaml_strict.load(text, origin)
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{origin}: the top level must be a mapping of keys, got {type(data).__name__}")
    return data


DATA_ENV = "SLAMCORE_DATA"
_VAR = re.compile(r"\$(?:\{(\w+)\}|(\w+))")


def resolve_path(value: str, base: Path, where: str) -> str:
    """A path as a user means it: `$VAR` and `${VAR}` expanded (an unset variable stops the run with one line that
    says what to set), `~` expanded, and a relative path taken from `base` (the config file's folder for a path
    written in the file, the working directory for one given with `--set`). Returned absolute."""

    def expand(m: re.Match) -> str:
        name = m[1] or m[2]
        if name not in os.environ:
            hint = (f"export {DATA_ENV}=the folder that holds the datasets (docs/guide.md, 'Datasets')"
                    if name == DATA_ENV else f"export {name}")
            raise ConfigError(f"{where}: {value!r} needs ${name}, which is not set; {hint}, "
                              "or give the path with --set source.path=...")
        return os.environ[name]

    p = Path(_VAR.sub(expand, value)).expanduser()
    return str(p if p.is_absolute() else (base / p).resolve())


def load_config(path: str | Path | None, overrides: list[str] | tuple[str, ...] = ()) -> RunConfig:
    """Load a YAML config, apply `--set` overrides, validate. `source.path` is resolved (`resolve_path`): from the
    config file's folder when the file sets it, from the working directory when `--set` does."""
    data = load_raw(path)
    origin = str(path) if path else "config"
    source = data.get("source")
    replaced = any(a.partition("=")[0].strip() == "source.path" for a in overrides)  # the file's is not used
    if isinstance(source, dict) and isinstance(source.get("path"), str) and not replaced:
        base = Path(path).parent if path else Path.cwd()
        source["path"] = resolve_path(source["path"], base, f"{origin}: source.path")
    for assignment in overrides:
        apply_override(data, assignment)
        key, _, value = assignment.partition("=")
        if key.strip() == "source.path" and isinstance(data["source"].get("path"), str):
            data["source"]["path"] = resolve_path(data["source"]["path"], Path.cwd(), "--set source.path")
    return parse_config(data, origin)


def dump_config(cfg: RunConfig) -> str:
    """The fully resolved config as YAML."""
    return yaml.safe_dump(cfg.model_dump(mode="json"), sort_keys=False)


CONFIG_DOC_HEADER = """
# Configuration

A run is one YAML file. Every key has a default, so `slamcore run /dev/null` runs the simulator with the values
below; `configs/sim.yaml` spells out the common ones. A config file that holds no keys (empty, or only comments) is
refused: it is what `slamcore info BAG --config-only > my.yaml` leaves when info fails, never a simulator run.
`--set key.path=value` overrides any key (the value is read as YAML: `--set measurement.offset=[0.3,0,0]`). An
unknown key, a wrong type or value, an unknown backend or block stops the run with one line naming the key, the bad
value and what is allowed (exit 2).

`backends.options.NAME` holds the options of backend NAME, validated by that backend's options model (the
built-in backends' are listed below; an unknown key or backend is refused like any other). `source.*` other than
`kind` are the options of the chosen source.

`source.path` may use environment variables and `~` (the shipped real-data configs say
`${SLAMCORE_DATA}/...`, so they run from any folder once `SLAMCORE_DATA` names the datasets' folder). A relative
path written in a config file is taken from that file's folder; one given with `--set` from the working directory.
The run's `config.yaml` records the absolute path.

This page is generated from the pydantic models (`python -m slamcore.config > docs/configuration.md`);
a test fails when it is out of date.

"""


def _rows(model: type[BaseModel], prefix: str, instance: BaseModel | None = None) -> list[tuple[str, str, str, str]]:
    rows = []
    for name, f in model.model_fields.items():
        key = f"{prefix}{name}"
        default = getattr(instance, name) if instance is not None else f.get_default(call_default_factory=True)
        sub = f.annotation
        if isinstance(sub, type) and issubclass(sub, BaseModel) and not _union_members(sub):
            rows += _rows(sub, key + ".", default if isinstance(default, BaseModel) else None)
            continue
        if isinstance(default, BaseModel):
            continue
        if f.is_required():
            shown = "required"
        else:
            shown = yaml.safe_dump(default, default_flow_style=True).strip().removesuffix("...").strip()
        if typing.get_origin(sub) is Literal:
            tp = "one of " + ", ".join(f"`{a}`" for a in typing.get_args(sub))
        else:
            tp = getattr(sub, "__name__", None) or str(sub).replace("typing.", "")
        rows.append((key, tp, shown, f.description or ""))
    return rows


def reference_markdown() -> str:
    """The table of every config key, its type, default and meaning (docs/configuration.md is generated from it)."""
    def table(rows):
        out = ["| key | type | default | meaning |", "|---|---|---|---|"]
        out += [f"| `{k}` | {t.replace('|', 'or')} | `{d}` | {m} |" for k, t, d, m in rows]
        return "\n".join(out)

    run_rows = [r for r in _rows(RunConfig, "") if not r[0].startswith(("motion", "measurement", "source"))]
    parts = [CONFIG_DOC_HEADER.strip(), "## The run", table(run_rows)]
    from slamcore.plugins import get_registry

    registry = get_registry()
    builtin = [key for info in registry.plugins if info.builtin for key in info.models]
    for role in ("motion", "measurement"):  # the built-in models, in the order they are registered
        for key in builtin:
            if key.startswith(role + "/"):
                cls = registry.models[(role, key.split("/", 1)[1])]
                parts += [f"## `{role}.model: {cls.name}`", (cls.__doc__ or "").strip().splitlines()[0],
                          table(_rows(cls, f"{role}."))]
    for info in registry.plugins:
        if not info.builtin:
            continue
        for name in info.backends:
            cls = registry.backends[name]
            if cls.Options.model_fields:
                parts += [f"## `backends.options.{name}`", cls.description[:1].upper() + cls.description[1:] + ".",
                          table(_rows(cls.Options, f"backends.options.{name}."))]
        for kind in info.sources:  # the module's whole docstring: a source's data layout is part of its options
            cls = registry.sources[kind]
            doc = (sys.modules[cls.__module__].__doc__ or "").strip()
            parts += [f"## `source.kind: {kind}`", doc, table(_rows(cls.Options, "source."))]
        for kind in info.sensors:
            cls = registry.sensors[kind]
            doc = (sys.modules[cls.__module__].__doc__ or "").strip().split("\n\n")[0].replace("\n", " ")
            parts += [f"## `sensor.kind: {kind}`", doc, table(_rows(cls.Options, "sensor."))]
        for key in info.extractors:
            sensor, kind = key.split("/")
            cls = registry.extractors[(sensor, kind)]
            doc = (sys.modules[cls.__module__].__doc__ or "").strip().split("\n\n")[0].replace("\n", " ")
            parts += [f"## `sensor.extractor.kind: {kind}` (sensor `{sensor}`)", doc,
                      table(_rows(cls.Options, "sensor.extractor."))]
        for name in info.sinks:
            cls = registry.sinks[name]
            own = cls.Options.__doc__ if cls.Options.__module__ == cls.__module__ else None  # not the base's
            doc = " ".join((own or sys.modules[cls.__module__].__doc__ or "").strip().split("\n\n")[0].split())
            parts += [f"## `output.sinks.{name}`", doc or f"The {name} sink's options.",
                      table(_rows(cls.Options, f"output.sinks.{name}."))]
    return "\n\n".join(parts) + "\n"


if __name__ == "__main__":
    print(reference_markdown(), end="")
