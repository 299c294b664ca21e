"""The plugin hooks of slamcore (pluggy project name "slamcore", entry-point group "slamcore").

A plugin is a module with functions decorated by `slamcore.hookimpl`, named after the specs below, listed under
`[project.entry-points.slamcore]` in its package's pyproject.toml. The built-in backends and sources are plugins
found the same way.
"""

from __future__ import annotations

from collections.abc import Callable

import pluggy

hookspec = pluggy.HookspecMarker("slamcore")
hookimpl = pluggy.HookimplMarker("slamcore")


@hookspec
def register_backends(register: Callable[[type], None]) -> None:
    """Register compute backends: call `register(cls)` with each `slamcore.Backend` subclass the plugin provides.

    The class is registered under `cls.name`; its `blocks` say which of FB1..FB5 and association it runs, and
    `cls.availability()` whether it can run on this machine. Two plugins registering one name is an error.
    """


@hookspec
def register_sources(register: Callable[[type], None]) -> None:
    """Register data sources: call `register(cls)` with each `slamcore.sources.Source` subclass.

    The class is registered under `cls.kind`, the value of `source.kind` in a run's config; its `Options`
    (a pydantic model) validates the rest of the `source` section.
    """
