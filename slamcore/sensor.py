"""Sensor adapters: raw measurements (images, scans) in, observations for FB2-FB4 out.

A sensor is a plugin (hook `register_sensors`); `sensor.kind` in the config picks it (default `none`: the source's
observations pass straight through, as the simulator's and the datasets' pre-extracted ones do). Each step, after
FB1, the run asks the sensor for the step's observations and gives it what the filter expects to see: the
predictions of the highest-weight particle's landmarks (the paper matches on that particle, section 2.1), so one
association serves every particle.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pydantic import ConfigDict, Field

from slamcore.results import Observations, StepRecord
from slamcore.schema import Checked

if TYPE_CHECKING:
    from slamcore.config import RunConfig
    from slamcore.record import LogChannels
    from slamcore.scheduler import Scheduler
    from slamcore.sources import Step


@dataclass
class Prediction:
    """The landmarks the highest-weight particle expects in view after FB1: ids (N,), predicted observations
    z (N, 2) and innovation covariances S (N, 2, 2) = H_s R H_s^T + H_m Sigma H_m^T + Q."""

    ids: np.ndarray
    z: np.ndarray
    S: np.ndarray


class SensorOptions(Checked):
    """Base of every sensor's options: the `sensor` section of the config."""

    model_config = ConfigDict(extra="forbid")
    kind: str = Field("none", description="sensor adapter (`slamcore plugins` lists them); none: pass-through")


class Sensor:
    """Base class of sensor adapters."""

    kind: ClassVar[str] = ""
    Options: ClassVar[type[SensorOptions]] = SensorOptions
    #: the raw data it reads: a `Step.raw` key, that of a registered modality (`slamcore.record.Modality`: the
    #: camera's and laser's, or a plugin's own), which logs it and reads it back for replay
    modality: ClassVar[str] = ""
    #: whether its observations carry landmark ids (True: it tracks them; False: never, so the association must be
    #: maximum likelihood, `slamcore.session.check_association`; None: not known before the run)
    gives_ids: ClassVar[bool | None] = None
    #: the log channels the sensor writes in `write_log`: topic -> Foxglove schema name (`slamcore.record.foxglove`)
    channels: ClassVar[dict[str, str]] = {}

    def __init__(self, options: SensorOptions, config: RunConfig):
        self.options = options
        self.config = config

    def observe(self, step: Step, predicted: Callable[[], Prediction]) -> Observations:
        """The observations of `step` (its image or scans); `predicted()` computes the best particle's
        predictions on demand."""
        raise NotImplementedError

    def write_log(self, log: LogChannels, record: StepRecord) -> None:
        """Write what the sensor saw in the step (`record.observations`) on its own `channels` through
        `log.put(topic, t, message)`; by default nothing."""


class ExtractorOptions(Checked):
    """Base of every extractor's options: the `sensor.extractor` section of the config."""

    model_config = ConfigDict(extra="forbid")
    kind: str = Field(description="feature extractor (`slamcore plugins` lists them)")


class Extractor:
    """Base class of feature extractors: one raw reading in, features out. A plugin registers it (hook
    `register_extractors`) for the adapter named by `sensor`; that adapter's config picks it by `kind`."""

    sensor: ClassVar[str] = ""
    kind: ClassVar[str] = ""
    Options: ClassVar[type[ExtractorOptions]] = ExtractorOptions
    #: the reading's fields the extractor cannot work without (`poles`: a laser's intensities); the adapter says
    #: once when a reading lacks one, instead of finding nothing in silence
    needs: ClassVar[tuple[str, ...]] = ()

    def __init__(self, options: ExtractorOptions):
        self.options = options

    def extract(self, reading: Any) -> np.ndarray:
        """Features (N, 3) of one reading: range [m], bearing [rad] in the reading's own angle frame, and a
        descriptor (a trunk's diameter, a corner's angle)."""
        raise NotImplementedError


def best_particle_prediction(sched: Scheduler) -> Prediction:
    """The predictions of the highest-weight particle's landmarks in view at its predicted pose."""
    m = sched.best_particle()
    f = sched.fetch_particle(m, "pose_pred", "pose_cov", "lm_mean", "lm_cov", "lm_anchor", "lm_id")
    meas = sched.spec.measurement
    occupied = np.nonzero(f["lm_id"] >= 0)[0]
    pose = f["pose_pred"]
    mean, cov, anchor = f["lm_mean"][occupied], f["lm_cov"][occupied], f["lm_anchor"][occupied]
    seen = meas.sees(pose[None, :], mean, anchor) if len(occupied) else np.zeros(0, bool)
    mean, cov, anchor, slots = mean[seen], cov[seen], anchor[seen], occupied[seen]
    if not len(slots):
        return Prediction(np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, 2, 2)))
    z, Hs, Hm = meas.jacobians(np.broadcast_to(pose, (len(slots), 3)), mean, anchor)
    S = Hs @ f["pose_cov"] @ np.swapaxes(Hs, -1, -2) + Hm @ cov @ np.swapaxes(Hm, -1, -2) + meas.Q
    return Prediction(f["lm_id"][slots].astype(np.int64), z, 0.5 * (S + np.swapaxes(S, -1, -2)))


class RenderedTruth:
    """Ground truth from a rendered source (`Step.raw[POINTS]`: the world point under each pixel). A landmark's true
    point is the one under the pixel where the sensor started it; a later match is correct when the point under
    its pixel is within `tolerance` of that."""

    def __init__(self, tolerance: float = 0.1):
        self.tolerance = tolerance
        self.points: dict[int, np.ndarray] = {}
        self.matches = 0
        self.correct = 0

    def update(self, points: np.ndarray, seen: Observations) -> None:
        if seen.ids is None or not len(seen.ids):
            return
        h, w = points.shape[:2]
        u = np.clip(np.rint(seen.z[:, 0]).astype(int), 0, w - 1)
        v = np.clip(np.rint(seen.z[:, 1]).astype(int), 0, h - 1)
        for i, p in zip(seen.ids.tolist(), points[v, u], strict=True):
            known = self.points.get(i)
            if known is None:
                if np.all(np.isfinite(p)):
                    self.points[i] = p.astype(float)
                continue
            self.matches += 1
            self.correct += bool(np.all(np.isfinite(p)) and np.linalg.norm(p - known) <= self.tolerance)

    def landmarks(self) -> tuple[np.ndarray, np.ndarray]:
        """Ids (N,) and true points (N, 3) of the landmarks started so far."""
        ids = np.array(sorted(self.points), np.int64)
        return ids, np.array([self.points[i] for i in ids]).reshape(-1, 3)
