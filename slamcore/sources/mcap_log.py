"""`source.kind: mcap`: the inputs recorded in a slamcore MCAP (a run's run.mcap, or `slamcore import`)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from pydantic import Field

from slamcore.hookspecs import hookimpl
from slamcore.models.camera import Camera
from slamcore.record.reader import read_log
from slamcore.sources.base import Source, SourceOptions, Step


class McapOptions(SourceOptions):
    kind: str = Field("mcap", description="this source")
    path: str = Field(..., description="the MCAP file")


class McapSource(Source):
    kind = "mcap"
    Options = McapOptions

    def __init__(self, options: McapOptions, config):
        super().__init__(options, config)
        self.log = read_log(options.path)

    def resolve_config(self, config):
        """What the config leaves out of the measurement and the dataset's own files said when the log was
        imported or run comes from the log's recorded config: a camera's calibration (Camera.CALIBRATION), a
        range-bearing sensor's offset (a bag's laser mount)."""
        m = config.measurement
        if not self.log.config_yaml:
            return config
        recorded = self.log.config().get("measurement") or {}
        keys = Camera.CALIBRATION if isinstance(m, Camera) else ("offset",) if "offset" in type(m).model_fields \
            else ()
        fill = {k: tuple(v) if isinstance(v := recorded[k], list) else v for k in keys
                if k not in m.model_fields_set and k in recorded and recorded.get("model") == m.model}
        return config.model_copy(update={"measurement": m.model_copy(update=fill)}) if fill else config

    def initial_pose(self) -> np.ndarray:
        return self.log.initial_pose.copy()

    def landmarks(self) -> np.ndarray | None:
        return self.log.landmarks

    def landmark_ids(self) -> np.ndarray | None:
        if "landmark_ids" not in self.log.source:  # a log from before the key was recorded
            return super().landmark_ids()
        ids = self.log.source["landmark_ids"]  # None: a survey without ids (matched by position)
        return None if ids is None else np.asarray(ids)

    def reference(self) -> tuple[np.ndarray, np.ndarray] | None:
        ref = self.log.source.get("reference")
        if ref is None:
            return None
        a = np.asarray(ref, float).reshape(-1, 3)
        return a[:, 0], a[:, 1:3]

    @property
    def align_reference(self) -> bool:  # type: ignore[override]
        return bool(self.log.source.get("align_reference", False))

    @property
    def reference_point(self) -> tuple[float, float]:  # type: ignore[override]
        x, y = self.log.source.get("reference_point", (0.0, 0.0))
        return float(x), float(y)

    def length(self) -> int | None:
        return self.log.step_count

    #: the recorded steps `carries_ids` reads at most, looking for one with observations
    IDS_PEEK_STEPS = 50

    def carries_ids(self) -> bool | None:
        """As the recorded steps: whether the first with observations (of the first `IDS_PEEK_STEPS`) has ids;
        None when none of them has an observation."""
        steps = self.log.steps()
        try:
            for _, step in zip(range(self.IDS_PEEK_STEPS), steps, strict=False):
                if len(step.z):
                    return step.ids is not None
        finally:
            steps.close()
        return None

    def steps(self) -> Iterator[Step]:
        return self.log.steps()


@hookimpl
def register_sources(register):
    register(McapSource)
