"""The built-in simulated world: point landmarks around a rounded-rectangle loop, noisy odometry for the run's
motion model, and observations for its measurement model: range-bearing, or for the camera the pixels of 3-D points
(heights up to `max_height`) with known ids. Deterministic from `source.seed` (default: the run's `seed`)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from pydantic import Field, PositiveFloat, model_validator

from slamcore.errors import ConfigError
from slamcore.hookspecs import hookimpl
from slamcore.models.camera import Camera
from slamcore.models.motion import compose, wrap_angle
from slamcore.sources.base import Source, SourceOptions, Step


class SimOptions(SourceOptions):
    kind: str = Field("sim", description="this source")
    path: str | None = Field(None, description="unused (the world is built in)")
    seed: int | None = Field(None, description="world and noise seed (default: the run's seed)")
    steps: int = Field(1000, gt=0, le=10**7, description="time steps")
    dt: float = Field(0.1, gt=0, le=60, description="seconds per step")
    readings_per_step: int = Field(4, ge=1, le=1000, description="odometry readings per step")
    speed: float = Field(1.0, gt=0, le=100, description="forward speed [m/s]")
    loop: tuple[PositiveFloat, PositiveFloat] = Field((30.0, 20.0), description="loop size [m]")
    corner_radius: float = Field(4.0, gt=0, description="radius of the loop's corners [m]")
    landmarks: int = Field(70, ge=0, le=100_000, description="number of landmarks")
    margin: float = Field(8.0, ge=0, description="landmarks lie up to this far outside the loop [m]")
    min_separation: float = Field(1.5, ge=0, description="minimum distance between landmarks [m]")
    hide_ids: bool = Field(False, description="drop the landmark ids (unknown data association)")
    max_height: float = Field(2.5, gt=0, description="camera worlds: landmark heights up to this [m]")

    @model_validator(mode="after")
    def _corners_fit(self) -> SimOptions:
        if 2 * self.corner_radius > min(self.loop):
            raise ValueError(f"corner_radius {self.corner_radius} does not fit the loop {list(self.loop)} (at most "
                             "half its shorter side)")
        return self


class SimSource(Source):
    kind = "sim"
    Options = SimOptions

    def __init__(self, options: SimOptions, config):
        super().__init__(options, config)
        o = options
        self.seed = config.seed if o.seed is None else o.seed
        self.rng = np.random.default_rng([self.seed, 0x51A])
        w, h = o.loop
        self.start = np.array([-w / 2 + o.corner_radius, -h / 2, 0.0])
        self._landmarks = self._place_landmarks()
        if isinstance(config.measurement, Camera):  # drawn after the 2-D layout, which stays the same
            z = self.rng.uniform(0.1, o.max_height, len(self._landmarks))
            self._landmarks = np.column_stack([self._landmarks, z])

    def _place_landmarks(self) -> np.ndarray:
        """`landmarks` points drawn uniformly over the loop and its margin, off the corridor the robot drives
        along and at least `min_separation` apart (rejection sampling, the n-th accepted point the n-th landmark).
        The candidates are drawn in batches and checked against a grid of cells `min_separation` wide, so a
        large count is linear, not quadratic; the random stream is left where one-at-a-time draws would leave it
        (the noise after the layout does not change). Fewer than asked is one line (ConfigError), at once when
        they cannot fit (discs of half the separation around each would overlap), else after the tries run out."""
        o = self.options
        n, d = o.landmarks, o.min_separation
        w, h = o.loop
        lo = np.array([-w / 2 - o.margin, -h / 2 - o.margin])
        hi = -lo
        span = hi - lo
        if d > 0 and n > (span[0] + d) * (span[1] + d) / (np.pi * d * d / 4):
            raise ConfigError(self._too_many(0, 0))
        pts: list[np.ndarray] = []
        grid: dict[tuple[int, int], list[int]] = {}
        tries, limit = 0, max(100_000, 20 * n)
        while len(pts) < n and tries < limit:
            state = self.rng.bit_generator.state
            batch = int(min(limit - tries, max(1024, 4 * (n - len(pts)))))
            cand = self.rng.uniform(lo, hi, size=(batch, 2))
            x, y = cand[:, 0], cand[:, 1]
            # keep the corridor the robot drives along free of landmarks
            free = ~((np.abs(np.abs(x) - w / 2) < 1.0) & (np.abs(y) < h / 2)
                     | (np.abs(np.abs(y) - h / 2) < 1.0) & (np.abs(x) < w / 2))
            used = batch
            for i in np.nonzero(free)[0]:
                p = cand[i]
                if d > 0:
                    cx, cy = int(np.floor(p[0] / d)), int(np.floor(p[1] / d))
                    near = (j for a in (cx - 1, cx, cx + 1) for b in (cy - 1, cy, cy + 1) for j in grid.get((a, b), ()))
                    if not all(np.hypot(*(p - pts[j])) >= d for j in near):
                        continue
                    grid.setdefault((cx, cy), []).append(len(pts))
                pts.append(p)
                if len(pts) == n:
                    used = int(i) + 1
                    break
            tries += used
            if used < batch:  # leave the stream where one draw a try would have
                self.rng.bit_generator.state = state
                self.rng.uniform(lo, hi, size=(used, 2))
        if len(pts) < n:
            raise ConfigError(self._too_many(len(pts), tries))
        return np.array(pts).reshape(-1, 2)

    def _too_many(self, placed: int, tries: int) -> str:
        o = self.options
        w, h = o.loop
        got = (f"only {placed} were placed in {tries} tries" if tries else "that many cannot fit")
        return (f"source.landmarks: {o.landmarks} asked, but {got} at least source.min_separation={o.min_separation:g}"
                f" m apart in the {w + 2 * o.margin:g} x {h + 2 * o.margin:g} m area of the loop and its margin; "
                "ask for fewer, or lower min_separation, or widen source.margin")

    def landmarks(self) -> np.ndarray:
        return self._landmarks

    def initial_pose(self) -> np.ndarray:
        return self.start.copy()

    def _yaw_rate(self, s: float) -> float:
        """Yaw rate along the loop at arc length s: straights then quarter circles."""
        o = self.options
        w, h = o.loop
        r = o.corner_radius
        segs = [w - 2 * r, np.pi * r / 2, h - 2 * r, np.pi * r / 2] * 2
        s = s % sum(segs)
        for j, length in enumerate(segs):
            if s < length:
                return 0.0 if j % 2 == 0 else o.speed / r
            s -= length
        return 0.0

    def motion(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Per step: the noisy odometry readings (n, 3) and the true pose after them."""
        o, motion = self.options, self.config.motion
        n = o.readings_per_step
        dt = o.dt / n
        truth = self.start.copy()
        s = 0.0
        for _ in range(o.steps):
            controls = np.empty((n, 3))
            for r in range(n):
                w = self._yaw_rate(s + 0.5 * o.speed * dt)
                ds, dth = o.speed * dt, w * dt
                truth = compose(truth, ds, dth)
                s += ds
                u = motion.controls(np.array(ds), np.array(dth), dt)
                std = motion.control_std(u)
                controls[r, :2] = u[:2] + std * self.rng.standard_normal(2)
                controls[r, 2] = dt
            yield controls, truth.copy()

    def length(self) -> int:
        return self.options.steps

    def carries_ids(self) -> bool:
        """The landmarks' ids, unless `hide_ids`."""
        return not self.options.hide_ids

    def steps(self) -> Iterator[Step]:
        o, meas = self.options, self.config.measurement
        Q_std = np.sqrt(np.diag(meas.Q))
        for k, (controls, truth) in enumerate(self.motion()):
            if isinstance(meas, Camera):
                z_true, in_view = meas.project_points(truth[None, :], self._landmarks)
                seen = np.nonzero(in_view)[0]
                z = z_true[seen] + Q_std * self.rng.standard_normal((seen.size, 2))
            else:
                z_true = meas.predict(truth[None, :], self._landmarks)
                seen = np.nonzero(meas.in_view(z_true))[0]
                z = z_true[seen] + Q_std * self.rng.standard_normal((seen.size, 2))
                z[:, 1] = wrap_angle(z[:, 1])
            ids = None if o.hide_ids else seen.astype(np.int64)
            yield Step(t=(k + 1) * o.dt, controls=controls, z=z, ids=ids, truth=truth)


@hookimpl
def register_sources(register):
    register(SimSource)
