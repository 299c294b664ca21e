"""The plugin manager: every plugin comes through the `slamcore` entry-point group.

Built-in plugins (slamcore's own distribution) load first, then third-party ones in name order. A name a plugin
registers (a backend, source, sensor, extractor or sink) that is already taken stays with the plugin that took it
first, so a built-in's name cannot be taken silently: the later plugin is refused as a whole and the clash is one
line naming both distributions (`Registry.clashes`, printed by every command). An entry point whose name is
already taken is refused the same way.

`SLAMCORE_PLUGINS` chooses what loads: comma-separated entry-point names (`NAME` or `DIST:NAME`). Plain names
form an allowlist (only those load, and the built-in commands and models: `KEPT_BY_ALLOWLIST`); names prefixed
with `-` are left out (`-numpy` or `-slamcore:numpy`: everything but the built-in numpy, so that a third party's
`numpy` backend can take the name).
A plugin that fails to import or to register is recorded with the reason and skipped; an unknown backend,
source or sensor names the plugins that failed.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
import weakref
from dataclasses import dataclass, field
from importlib.metadata import entry_points

import pluggy

from slamcore import hookspecs
from slamcore.errors import ConfigError
from slamcore.signals import RunningClock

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
    models: list[str] = field(default_factory=list)  # "role/name"
    modalities: list[str] = field(default_factory=list)
    commands: list[str] = field(default_factory=list)
    import_s: float = 0.0  # how long importing it took: every command pays it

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
        self.models: dict[tuple[str, str], type] = {}  # (role, name): ("motion", "diff_drive")
        self.modalities: dict[str, type] = {}
        self.commands: dict[str, type] = {}
        self.plugins: list[PluginInfo] = []
        self.owner: dict[tuple[str, str], PluginInfo] = {}  # (what, name) -> the plugin that registered it
        self.clashes: list[str] = []  # one line each: a name a later plugin tried to take

    def failed(self) -> str:
        """'; plugins that failed to load: NAME (DIST): REASON, ...' for every plugin that did not load for a
        reason other than SLAMCORE_PLUGINS, else ''."""
        bad = [f"{p.name} ({p.distribution or 'unknown distribution'}): {p.reason}" for p in self.plugins
               if not p.loaded and not p.reason.startswith("left out by SLAMCORE_PLUGINS")]
        return f"; plugins that failed to load: {'; '.join(bad)}" if bad else ""

    def unknown(self, what: str, name: str, known) -> ConfigError:
        """The one line of a name no plugin registered, with the installed ones and the plugins that failed."""
        return ConfigError(f"unknown {what} '{name}' (installed: {', '.join(sorted(known)) or 'none'}; see "
                           f"`slamcore plugins`){self.failed()}")

    def backend(self, name: str) -> type:
        try:
            return self.backends[name]
        except KeyError:
            raise self.unknown("backend", name, self.backends) from None

    def source(self, kind: str) -> type:
        try:
            return self.sources[kind]
        except KeyError:
            raise ConfigError(f"source.kind: {self.unknown('source', kind, self.sources)}") from None

    def sensor(self, kind: str) -> type:
        try:
            return self.sensors[kind]
        except KeyError:
            raise ConfigError(f"sensor.kind: {self.unknown('sensor', kind, self.sensors)}") from None

    def model(self, role: str, name: str) -> type:
        """The model class registered as `role.model: name` ("motion", "diff_drive"); an unknown name is one line
        naming the installed models of that role."""
        try:
            return self.models[(role, name)]
        except KeyError:
            known = [n for r, n in self.models if r == role]
            left_out = any(p.builtin and p.name == "models" and p.reason.startswith("left out by SLAMCORE_PLUGINS")
                           for p in self.plugins)
            hint = ("; the built-in models are the plugin `models`, which SLAMCORE_PLUGINS leaves out: remove -models"
                    if left_out else "")
            raise ConfigError(f"{role}.model: {self.unknown(f'{role} model', name, known)}{hint}") from None

    def model_code(self, model: object) -> int:
        """The device code of a model instance: 1 + its class's place among the registered models of its role
        (the built-ins: diff_drive 1, unicycle 2, ackermann 3; range_bearing 1, camera 2)."""
        role = type(model).role  # type: ignore[attr-defined]
        ranked = [cls for (r, _), cls in self.models.items() if r == role]
        if type(model) not in ranked:
            raise ConfigError(f"{role} model {type(model).__name__} is not registered (a plugin's "
                              "register_models registers it); see `slamcore plugins`")
        return 1 + ranked.index(type(model))

    def extractor(self, sensor: str, kind: str) -> type:
        try:
            return self.extractors[(sensor, kind)]
        except KeyError:
            known = [k for s, k in self.extractors if s == sensor]
            raise ConfigError(f"sensor.extractor.kind: {self.unknown(f'{sensor} extractor', kind, known)}") from None


#: Built-in plugins that an allowlist keeps though it does not name them: the command line itself (without it no
#: command would run, not even `slamcore plugins` to say what the list left out) and the built-in models (without
#: them no config validates: the default motion model is diff_drive). `-commands`, `-models` still leave them out.
KEPT_BY_ALLOWLIST = frozenset({f"{DISTRIBUTION}:commands", f"{DISTRIBUTION}:models"})


@dataclass
class Selection:
    """SLAMCORE_PLUGINS: what it allows (None: everything) and what it leaves out, by `NAME` or `DIST:NAME`."""

    allow: set[str] | None
    deny: set[str]

    @classmethod
    def from_env(cls) -> Selection:
        items = [p.strip() for p in os.environ.get("SLAMCORE_PLUGINS", "").split(",") if p.strip()]
        allow = {p for p in items if not p.startswith("-")}
        return cls(allow or None, {p[1:].strip() for p in items if p.startswith("-")})

    def reason_to_skip(self, name: str, dist: str) -> str:
        keys = {name, f"{dist}:{name}"}
        if keys & self.deny:
            return "left out by SLAMCORE_PLUGINS"
        if self.allow is not None and not keys & self.allow and f"{dist}:{name}" not in KEPT_BY_ALLOWLIST:
            return "left out by SLAMCORE_PLUGINS (not in its list)"
        return ""


_ORIGIN: weakref.WeakKeyDictionary[type, PluginInfo] = weakref.WeakKeyDictionary()


def origin(cls: type) -> PluginInfo | None:
    """The plugin (entry point and distribution) that registered a backend, source, sensor, extractor or sink
    class, None for a class no registry took: what a contained call's line names (`slamcore.boundary`)."""
    return _ORIGIN.get(cls)


class NameClashError(ValueError):
    """A plugin registers a name another plugin holds."""


def _collect(registry: Registry, info: PluginInfo, module: object) -> None:
    found_backends: list[type] = []
    found_sources: list[type] = []
    found_sensors: list[type] = []
    found_extractors: list[type] = []
    found_sinks: list[type] = []
    found_models: list[type] = []
    found_modalities: list[type] = []
    found_commands: list[type] = []
    caller = registry.pm.subset_hook_caller  # call this plugin's hooks only
    others = [p for p in registry.pm.get_plugins() if p is not module]
    caller("register_backends", others)(register=found_backends.append)
    caller("register_sources", others)(register=found_sources.append)
    caller("register_sensors", others)(register=found_sensors.append)
    caller("register_extractors", others)(register=found_extractors.append)
    caller("register_sinks", others)(register=found_sinks.append)
    caller("register_models", others)(register=found_models.append)
    caller("register_modalities", others)(register=found_modalities.append)
    caller("register_commands", others)(register=found_commands.append)
    found = [("backend", cls.name, cls, registry.backends, info.backends) for cls in found_backends]
    found += [("source", cls.kind, cls, registry.sources, info.sources) for cls in found_sources]
    found += [("sensor", cls.kind, cls, registry.sensors, info.sensors) for cls in found_sensors]
    found += [("extractor", (cls.sensor, cls.kind), cls, registry.extractors, info.extractors)
              for cls in found_extractors]
    found += [("sink", cls.name, cls, registry.sinks, info.sinks) for cls in found_sinks]
    found += [("model", (cls.role, cls.name), cls, registry.models, info.models) for cls in found_models]
    found += [("modality", cls.key, cls, registry.modalities, info.modalities) for cls in found_modalities]
    found += [("command", cls.name, cls, registry.commands, info.commands) for cls in found_commands]
    for what, key, _, table, _ in found:  # all or nothing: a clash refuses the whole plugin
        if key in table:
            holder = registry.owner[(what, str(key))]
            shown = (f"{key[0]} extractor '{key[1]}'" if what == "extractor" else f"{key[0]} model '{key[1]}'"
                     if what == "model" else f"{what} '{key}'")
            raise NameClashError(f"{shown} is already registered by plugin '{holder.name}' of "
                        f"{holder.distribution or 'an unknown distribution'}"
                        f"{' (built-in)' if holder.builtin else ''}; rename it, or leave that plugin out with "
                        f"SLAMCORE_PLUGINS=-{holder.distribution}:{holder.name}")
    for what, key, cls, table, names in found:
        table[key] = cls
        _ORIGIN[cls] = info
        names.append(f"{key[0]}/{key[1]}" if isinstance(key, tuple) else key)
        registry.owner[(what, str(key))] = info


def register_module(registry: Registry, module: object, name: str, value: str = "", dist: str = "") -> PluginInfo:
    """Register one plugin module (what entry-point loading does; tests use it for in-process plugins)."""
    info = PluginInfo(name, value or getattr(module, "__name__", name), dist, loaded=True)
    registry.pm.register(module, name=name)
    try:
        with contextlib.redirect_stdout(sys.stderr):  # stdout is slamcore's own (--json)
            _collect(registry, info, module)
    except NameClashError as exc:
        registry.pm.unregister(module)
        info.loaded, info.reason = False, str(exc)
        registry.clashes.append(f"plugin '{name}' of {dist or 'an unknown distribution'} not loaded: {exc}")
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # a plugin's own bug, or its sys.exit, must not take the others down
        registry.pm.unregister(module)
        info.loaded, info.reason = False, f"{type(exc).__name__}: {exc}"
    registry.plugins.append(info)
    return info


TIMEOUT_ENV = "SLAMCORE_PLUGIN_TIMEOUT"


def import_timeout() -> float:
    """Seconds a plugin's import may take before it is left behind (`SLAMCORE_PLUGIN_TIMEOUT`, default 30)."""
    try:
        return max(0.1, float(os.environ.get(TIMEOUT_ENV, "30")))
    except ValueError:
        return 30.0


def _load(ep, timeout: float) -> tuple[object | None, str | None]:
    """Import an entry point in a thread of its own: (module, None), or (None, why it is not loaded). An import
    that does not end in `timeout` seconds is left running in its daemon thread, so it stalls nothing else."""
    import threading

    result: dict[str, object] = {}

    def target() -> None:
        try:
            result["module"] = ep.load()
        except BaseException as exc:  # SystemExit and any other exit end only this plugin
            result["failure"] = f"{type(exc).__name__}: {exc}"

    thread = threading.Thread(target=target, name=f"slamcore-plugin-{ep.name}", daemon=True)
    with contextlib.redirect_stdout(sys.stderr):  # an import's prints never reach --json's stdout
        thread.start()
        # the limit counts only time this process ran (Ctrl-Z during the imports stalls nothing)
        RunningClock().until(lambda slice_s: (thread.join(slice_s), not thread.is_alive())[1], timeout)
    if thread.is_alive():
        return None, (f"its import did not finish in {timeout:g} s (stuck?); every command would wait for it. "
                      f"{TIMEOUT_ENV} sets the limit")
    return result.get("module"), result.get("failure")  # type: ignore[return-value]


def load_plugins() -> Registry:
    """Load every allowed plugin of the entry-point group."""
    pm = pluggy.PluginManager("slamcore")
    pm.add_hookspecs(hookspecs)
    registry = Registry(pm)
    selection = Selection.from_env()
    seen: dict[str, str] = {}  # entry-point name -> its distribution

    def order(ep) -> tuple[bool, str]:  # the built-ins first
        return ((ep.dist.name if ep.dist else "") != DISTRIBUTION, ep.name)

    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=order):
        dist = ep.dist.name if ep.dist else ""
        skip = selection.reason_to_skip(ep.name, dist)
        if skip:
            registry.plugins.append(PluginInfo(ep.name, ep.value, dist, False, skip))
            continue
        if ep.name in seen:
            if seen[ep.name] == dist:  # the same distribution found twice on the path
                continue
            reason = (f"entry point name '{ep.name}' is taken by {seen[ep.name]}; rename it, or leave that one "
                      f"out with SLAMCORE_PLUGINS=-{seen[ep.name]}:{ep.name}")
            registry.plugins.append(PluginInfo(ep.name, ep.value, dist, False, reason))
            registry.clashes.append(f"plugin '{ep.name}' of {dist or 'an unknown distribution'} not loaded: {reason}")
            continue
        seen[ep.name] = dist
        t0 = time.perf_counter()
        module, failure = _load(ep, import_timeout())
        if failure is not None:  # a plugin that exits, raises or hangs at import ends only itself
            registry.plugins.append(PluginInfo(ep.name, ep.value, dist, False, failure,
                                               import_s=time.perf_counter() - t0))
            continue
        register_module(registry, module, ep.name, ep.value, dist).import_s = time.perf_counter() - t0
    return registry


_REGISTRY: Registry | None = None


def get_registry(reload: bool = False) -> Registry:
    """The process-wide registry, loaded on first use."""
    global _REGISTRY
    if _REGISTRY is None or reload:
        _REGISTRY = load_plugins()
    return _REGISTRY
