"""The plugin manager: every plugin comes through the `slamcore` entry-point group.

`SLAMCORE_PLUGINS` (comma-separated entry-point names) is an allowlist: when it is set, only those load.
A plugin that fails to import, or registers a clashing name, is recorded with the reason and skipped.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from importlib.metadata import entry_points

import pluggy

from slamcore import hookspecs
from slamcore.errors import ConfigError

ENTRY_POINT_GROUP = "slamcore"
#: The distribution whose entry points are the built-in plugins (slamcore's own pyproject.toml).
DISTRIBUTION = "slamcore"


@dataclass
class PluginInfo:
    """One entry point and what became of it."""

    name: str
    value: str
    distribution: str
    loaded: bool
    reason: str = ""
    backends: list[str] = field(default_factory=list)
    sources: list[str] = field(default_factory=list)
    sensors: list[str] = field(default_factory=list)
    extractors: list[str] = field(default_factory=list)  # "sensor/kind"
    sinks: list[str] = field(default_factory=list)

    @property
    def builtin(self) -> bool:
        """Whether slamcore's own distribution lists this plugin."""
        return self.distribution == DISTRIBUTION


class Registry:
    """The loaded plugins and what they registered."""

    def __init__(self, pm: pluggy.PluginManager):
        self.pm = pm
        self.backends: dict[str, type] = {}
        self.sources: dict[str, type] = {}
        self.sensors: dict[str, type] = {}
        self.extractors: dict[tuple[str, str], type] = {}
        self.sinks: dict[str, type] = {}
        self.plugins: list[PluginInfo] = []

    def backend(self, name: str) -> type:
        try:
            return self.backends[name]
        except KeyError:
            raise ConfigError(
                f"unknown backend '{name}' (installed: {', '.join(sorted(self.backends)) or 'none'}; "
                "see `slamcore plugins`)"
            ) from None

    def source(self, kind: str) -> type:
        try:
            return self.sources[kind]
        except KeyError:
            raise ConfigError(
                f"source.kind: unknown source '{kind}' (installed: {', '.join(sorted(self.sources)) or 'none'})"
            ) from None

    def sensor(self, kind: str) -> type:
        try:
            return self.sensors[kind]
        except KeyError:
            raise ConfigError(
                f"sensor.kind: unknown sensor '{kind}' (installed: {', '.join(sorted(self.sensors)) or 'none'})"
            ) from None

    def extractor(self, sensor: str, kind: str) -> type:
        try:
            return self.extractors[(sensor, kind)]
        except KeyError:
            known = sorted(k for s, k in self.extractors if s == sensor)
            raise ConfigError(
                f"sensor.extractor.kind: unknown {sensor} extractor '{kind}' (installed: {', '.join(known) or 'none'})"
            ) from None


def _allowlist() -> set[str] | None:
    raw = os.environ.get("SLAMCORE_PLUGINS")
    if raw is None:
        return None
    return {p.strip() for p in raw.split(",") if p.strip()}


def _collect(registry: Registry, info: PluginInfo, module: object) -> None:
    found_backends: list[type] = []
    found_sources: list[type] = []
    found_sensors: list[type] = []
    found_extractors: list[type] = []
    found_sinks: list[type] = []
    caller = registry.pm.subset_hook_caller  # call this plugin's hooks only
    others = [p for p in registry.pm.get_plugins() if p is not module]
    caller("register_backends", others)(register=found_backends.append)
    caller("register_sources", others)(register=found_sources.append)
    caller("register_sensors", others)(register=found_sensors.append)
    caller("register_extractors", others)(register=found_extractors.append)
    caller("register_sinks", others)(register=found_sinks.append)
    for cls in found_backends:
        if cls.name in registry.backends:
            raise ValueError(f"backend '{cls.name}' is already registered by another plugin")
        registry.backends[cls.name] = cls
        info.backends.append(cls.name)
    for cls in found_sources:
        if cls.kind in registry.sources:
            raise ValueError(f"source '{cls.kind}' is already registered by another plugin")
        registry.sources[cls.kind] = cls
        info.sources.append(cls.kind)
    for cls in found_sensors:
        if cls.kind in registry.sensors:
            raise ValueError(f"sensor '{cls.kind}' is already registered by another plugin")
        registry.sensors[cls.kind] = cls
        info.sensors.append(cls.kind)
    for cls in found_extractors:
        key = (cls.sensor, cls.kind)
        if key in registry.extractors:
            raise ValueError(f"{cls.sensor} extractor '{cls.kind}' is already registered by another plugin")
        registry.extractors[key] = cls
        info.extractors.append(f"{cls.sensor}/{cls.kind}")
    for cls in found_sinks:
        if cls.name in registry.sinks:
            raise ValueError(f"sink '{cls.name}' is already registered by another plugin")
        registry.sinks[cls.name] = cls
        info.sinks.append(cls.name)


def register_module(registry: Registry, module: object, name: str, value: str = "", dist: str = "") -> PluginInfo:
    """Register one plugin module (what entry-point loading does; tests use it for in-process plugins)."""
    info = PluginInfo(name, value or getattr(module, "__name__", name), dist, loaded=True)
    registry.pm.register(module, name=name)
    try:
        _collect(registry, info, module)
    except Exception as exc:  # a plugin's own bug must not take the others down
        registry.pm.unregister(module)
        info.loaded, info.reason = False, f"{type(exc).__name__}: {exc}"
    registry.plugins.append(info)
    return info


def load_plugins() -> Registry:
    """Load every allowed plugin of the entry-point group."""
    pm = pluggy.PluginManager("slamcore")
    pm.add_hookspecs(hookspecs)
    registry = Registry(pm)
    allow = _allowlist()
    seen = set()
    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        if ep.name in seen:
            continue
        seen.add(ep.name)
        dist = ep.dist.name if ep.dist else ""
        if allow is not None and ep.name not in allow:
            registry.plugins.append(PluginInfo(ep.name, ep.value, dist, False, "not in SLAMCORE_PLUGINS"))
            continue
        try:
            module = ep.load()
        except Exception as exc:
            registry.plugins.append(PluginInfo(ep.name, ep.value, dist, False, f"{type(exc).__name__}: {exc}"))
            continue
        register_module(registry, module, ep.name, ep.value, dist)
    return registry


_REGISTRY: Registry | None = None


def get_registry(reload: bool = False) -> Registry:
    """The process-wide registry, loaded on first use."""
    global _REGISTRY
    if _REGISTRY is None or reload:
        _REGISTRY = load_plugins()
    return _REGISTRY
