"""The base class of sinks and of their options (docs/architecture.md, "The flow of a step")."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from pydantic import ConfigDict, Field, ValidationError

from slamcore.errors import ConfigError
from slamcore.schema import Checked

if TYPE_CHECKING:
    from slamcore.config import RunConfig
    from slamcore.results import RunInfo, RunResult, StepRecord


class SinkOptions(Checked):
    """Base of a sink's options: the config's `output.sinks.NAME` section (`false` is short for `enabled: false`).
    A sink's own `Options` subclass adds its keys; an unknown key is refused (exit 2) like anywhere in a config."""

    model_config = ConfigDict(extra="forbid")
    enabled: bool = Field(True, description="whether the run uses this sink")


class Sink:
    """Base class of sinks. Subclasses set `name`, say in `wants` whether a run needs them, and override the
    calls they use; `self.config` is the run's config, `self.options` its `output.sinks.NAME` section validated
    by `Options`, and `self.out` its output folder (None without one)."""

    name: ClassVar[str] = ""
    Options: ClassVar[type[SinkOptions]] = SinkOptions
    #: whether the sink writes files into the output folder (a run with --out and no such sink is refused)
    writes_files: ClassVar[bool] = True
    #: when `on_finish` is called, in ascending order: 0 for a sink that records no summary, 1 for run.mcap, 2 for
    #: the files sink (summary.json), so the sinks that record the summary see an earlier sink's failure
    finish_order: ClassVar[int] = 0

    def __init__(self, config: RunConfig, out: Path | None):
        self.config = config
        self.out = out
        self.options = self.options_in(config)

    @classmethod
    def options_in(cls, config: RunConfig) -> Any:
        """This sink's `output.sinks.NAME` section of `config`, validated by `Options` (its defaults when the
        config has none); a bad one is one line naming the key (ConfigError, exit 2)."""
        section = config.output.sinks.get(cls.name, {})
        if isinstance(section, bool):
            section = {"enabled": section}
        if isinstance(section, cls.Options):
            return section
        if section is not None and not isinstance(section, dict):
            raise ConfigError(f"config: output.sinks.{cls.name}: give the sink's options as a mapping, or false to "
                              f"leave it out (got {section!r})")
        try:
            return cls.Options.model_validate(section if section is not None else {})
        except ValidationError as exc:
            from slamcore.config import describe_validation_error

            raise ConfigError(f"config: {describe_validation_error(exc, f'output.sinks.{cls.name}.', cls.Options)}"
                              ) from None

    @classmethod
    def wants(cls, config: RunConfig, out: Path | None) -> bool:
        """Whether this run needs the sink (default: when it has an output folder and `enabled` is not false)."""
        return out is not None and cls.options_in(config).enabled is not False

    def reads_particles(self, step: int) -> bool:
        """Whether `on_step` of step `step` reads the record's particle set (`StepRecord.particles`). Under
        `backends.chunk`, steps run in chunks whose inner steps keep no particle set, so a chunk ends at each step
        where a sink answers True; the default, True, is safe for a sink that reads them at any step."""
        return True

    def on_start(self, info: RunInfo) -> None:
        """Before the first step."""

    def on_step(self, record: StepRecord) -> None:
        """After each step."""

    def on_finish(self, result: RunResult) -> None:
        """Once, after the last step (also after a failure or an interrupt: `result.summary` says which)."""
