"""The source contract: `Source`, its `Options`, a `Step` and its raw data, and the helpers sources share."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pydantic import ConfigDict

from slamcore.errors import ConfigError
from slamcore.models.motion import wrap_angle
from slamcore.schema import Checked

if TYPE_CHECKING:
    from slamcore.config import RunConfig


@dataclass
class Scan:
    """A raw 2-D laser scan (logged as foxglove.LaserScan): ranges over [angle_min, angle_max] in the sensor frame,
    the sensor mounted at (x, y, yaw) on the vehicle; a range of +inf is no return. `intensities` (one per beam,
    in the scanner's units) where the scanner reports them."""

    t: float
    ranges: np.ndarray
    angle_min: float
    angle_max: float
    mount: tuple[float, float, float] = (0.0, 0.0, 0.0)
    intensities: np.ndarray | None = None


#: The modalities of a step's raw data (the keys of `Step.raw`) and what each holds. A sensor names the one it
#: reads (`Sensor.modality`); the log records a key whose modality a plugin registers (`slamcore.record.Modality`:
#: the camera and laser plugins register `camera` and `laser`; replay reads them back); `points` is truth.
CAMERA = "camera"  # the camera image (H, W) uint8 at t
LASER = "laser"  # the raw laser scans since the previous step, list[Scan]
POINTS = "points"  # rendered sources: the world point (H, W, 3) under each pixel (ground truth for matches)


def raw(**data: Any) -> dict[str, Any]:
    """A step's raw data by modality, without the modalities this step has none of (None)."""
    return {k: v for k, v in data.items() if v is not None}


@dataclass
class Step:
    """One time step: control readings since the previous step, observations, ground truth if known, and the raw
    sensor data behind the observations by modality (`raw[CAMERA]`, `raw[LASER]`, ...)."""

    t: float
    controls: np.ndarray  # (n, 3)
    z: np.ndarray  # (K, 2)
    ids: np.ndarray | None = None  # (K,)
    truth: np.ndarray | None = None  # (3,)
    desc: np.ndarray | None = None  # (K,) a descriptor per observation (Victoria Park: the trunk's diameter)
    raw: dict[str, Any] = field(default_factory=dict)  # modality -> its data at this step


def check_start(start_s: float, t_first: float, t_last: float, where: str) -> None:
    """`source.start_s` must leave some of the log: one line saying how long the log is otherwise."""
    if t_first + start_s >= t_last:
        raise ConfigError(f"source.start_s: {start_s:g} s is at or beyond the end of {where}, which lasts "
                          f"{t_last - t_first:.1f} s; choose a smaller start")


def step_times(events: np.ndarray, t0: float, t1: float, max_step: float) -> np.ndarray:
    """Step times for a run over (t0, t1]: every event time (an observation) and t1, with steps added so that no
    step is longer than max_step (so that the trajectory is sampled through gaps without observations)."""
    ev = np.unique(events[(events > t0) & (events <= t1)])
    edges = np.concatenate([[t0], ev, [t1] if (not ev.size or ev[-1] < t1) else []])
    fill = np.ceil(np.diff(edges) / max_step).astype(int) - 1
    extra = [a + (b - a) * np.arange(1, n + 1) / (n + 1)
             for a, b, n in zip(edges[:-1], edges[1:], fill, strict=True) if n > 0]
    return np.unique(np.concatenate([edges[1:], *extra]))


def piecewise_controls(tau: np.ndarray, values: np.ndarray, t0: float, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rate readings `values` (n, 2) taken at times `tau`, each holding until the next, cut into the steps ending
    at times T (after start t0). Returns the rows (u1, u2, dt) of every step, concatenated, and the step bounds:
    step k's controls are rows[bounds[k]:bounds[k + 1]]. Neighbouring pieces of one step under equal readings are
    merged (rate noise scales with dt, so merging changes nothing but the number of rows)."""
    cuts = np.unique(np.concatenate([tau[(tau > t0) & (tau < T[-1])], T, [t0]]))
    start, end = cuts[:-1], cuts[1:]
    reading = np.clip(np.searchsorted(tau, start, side="right") - 1, 0, len(tau) - 1)
    step_of = np.searchsorted(T, end, side="left")
    vw = values[reading]
    new = np.ones(len(start), bool)
    new[1:] = (step_of[1:] != step_of[:-1]) | np.any(vw[1:] != vw[:-1], axis=1)
    first = np.nonzero(new)[0]
    rows = np.column_stack([vw[first], np.add.reduceat(end - start, first)])
    bounds = np.searchsorted(step_of[first], np.arange(len(T) + 1), side="left")
    return rows, bounds


def pose_controls(poses: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Unicycle readings (v, w, dt) between consecutive odometry poses (N, 3) at times t (N,): the displacement
    along the mid-step heading (as eq. 2 moves) and the heading change, over dt (at least 1 us), (N - 1, 3)."""
    d = np.diff(poses, axis=0)
    dth = wrap_angle(d[:, 2])
    mid = poses[:-1, 2] + 0.5 * dth
    fwd = np.cos(mid) * d[:, 0] + np.sin(mid) * d[:, 1]
    dt = np.maximum(np.diff(t), 1e-6)
    return np.column_stack([fwd / dt, dth / dt, dt])


class SourceOptions(Checked):
    """Base of a source's options (the `source` section without `kind`)."""

    model_config = ConfigDict(extra="forbid")


class Source:
    """Base class of sources."""

    kind: ClassVar[str] = ""
    Options: ClassVar[type[SourceOptions]] = SourceOptions

    def __init__(self, options: SourceOptions, config: RunConfig):
        self.options = options
        self.config = config

    def resolve_config(self, config: RunConfig) -> RunConfig:
        """The run's config with what this source's data knows filled in (KITTI: the camera's intrinsics and
        image size), checked against what the config sets itself; the session builds the filter from the
        result, and the run records it. Default: the config unchanged."""
        return config

    def initial_pose(self) -> np.ndarray:
        """The pose the filter starts from (the first ground-truth pose when there is one)."""
        return np.zeros(3)

    def landmarks(self) -> np.ndarray | None:
        """True landmark positions (N, 2), or (N, 3) for points in space (the camera's worlds), when known."""
        return None

    #: whether the reference trajectory is in its own frame (the ATE is then taken after SE(2) alignment)
    align_reference = False
    #: the vehicle-fixed point (x forward, y left of the pose's origin) whose track the reference measures
    reference_point: tuple[float, float] = (0.0, 0.0)

    def reference(self) -> tuple[np.ndarray, np.ndarray] | None:
        """A ground-truth trajectory sampled at its own times, (t (N,), xy (N, 2)), for sources whose truth does
        not come with every step (GPS); None otherwise."""
        return None

    def landmark_ids(self) -> np.ndarray | None:
        """The ids of `landmarks()` as the observations carry them (default: their index)."""
        lm = self.landmarks()
        return None if lm is None else np.arange(len(lm))

    def length(self) -> int | None:
        """How many steps `steps()` will yield, when known before the first (datasets know it): the progress
        bar's total. Default: not known."""
        return None

    def carries_ids(self) -> bool | None:
        """Whether the observations of the steps carry landmark ids, known before the first step: True; False
        (none, or `hide_ids`: then `filter.association.method: known` is refused before the run,
        `slamcore.session.check_association`); None when only the data can tell (the default, for a plugin's
        source: the first step without ids then says so)."""
        return None

    def steps(self) -> Iterator[Step]:
        raise NotImplementedError

    def metadata(self) -> dict[str, Any]:
        """What a log keeps of the source besides its steps (the MCAP's `slamcore.source` record, `RunInfo`'s
        `source_meta`): its kind, initial pose, true landmarks and their ids, and the reference trajectory. Each
        hook is called through `slamcore.boundary.source_call` (contained, its return checked: a PluginError
        naming the source and the hook)."""
        from slamcore.boundary import source_call

        landmarks, ids = source_call(self, "landmarks"), source_call(self, "landmark_ids")
        ref = source_call(self, "reference")
        return {"kind": self.kind, "initial_pose": source_call(self, "initial_pose").tolist(),
                "landmarks": None if landmarks is None else landmarks.tolist(),
                "landmark_ids": None if ids is None else ids.tolist(),
                "reference": None if ref is None else np.column_stack([ref[0], ref[1]]).tolist(),
                "align_reference": bool(self.align_reference),
                "reference_point": [float(v) for v in self.reference_point]}


def no_metadata(kind: str, pose: np.ndarray | None = None) -> dict[str, Any]:
    """`Source.metadata` of a source whose hooks failed: its kind and `pose`, none of the rest."""
    return {"kind": kind, "initial_pose": np.asarray(pose if pose is not None else np.zeros(3), float).tolist(),
            "landmarks": None, "landmark_ids": None, "reference": None, "align_reference": False,
            "reference_point": [0.0, 0.0]}


def sensor_at_mount(config: RunConfig, mount: Sequence[float], said_by: str) -> RunConfig:
    """`config` with the range-bearing model's sensor at a laser's `mount` (x, y, yaw on the vehicle): its
    `measurement.offset` the mount's x, y and yaw 0 (the laser sensor's bearings already hold the mount's yaw),
    where the config leaves the offset out; one it sets must agree within 1 mm (ConfigError naming `said_by`,
    where the mount came from). A model without an offset is left as it is."""
    m = config.measurement
    if "offset" not in type(m).model_fields:
        return config
    want = (float(mount[0]), float(mount[1]), 0.0)
    if "offset" not in m.model_fields_set:
        return config.model_copy(update={"measurement": m.model_copy(update={"offset": want})})
    if max(abs(a - b) for a, b in zip(m.offset, want, strict=True)) > 1e-3:
        raise ConfigError(f"measurement.offset is {list(m.offset)} but the laser's mount ({list(mount)}, "
                          f"{said_by}) puts the sensor at {list(want)} (the mount's yaw is in the bearings); "
                          "remove measurement.offset to take it from the mount")
    return config
