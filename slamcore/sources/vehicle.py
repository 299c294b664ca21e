"""A car with odometry, a 2-D laser and GPS (`source.kind: vehicle`): any such log in a documented folder layout,
its geometry in the config. Victoria Park (`source.kind: victoria_park`) is one instance, reading its own files.

The folder (`source.path`) holds plain text files, one record a line, numbers separated by spaces or commas,
`#` starting a comment, each file in time order:

- `odometry.txt` (required): `t u1 u2`, the motion model's readings, piecewise constant until the next one
  (`motion.model: ackermann`: wheel speed [m/s] and steering angle [rad]; `unicycle`: v [m/s] and w [rad/s]);
- `laser.txt`: `t r_1 ... r_N`, a scan's N ranges [m] over `laser_angles` in the laser's frame;
  `laser_intensities.txt`: `t i_1 ... i_N` for the same scans, where the scanner reports them (the `poles`
  extractor needs them);
- `detections.txt`: `t range bearing [descriptor]`, features already extracted, in the laser's frame (bearing
  about its forward axis);
- `gps.txt`: `t x y`, fixes in a local metric frame (the reference trajectory; its frame is the GPS's own, so the
  ATE is SE(2)-aligned unless `align_gps: false`);
- `landmarks.txt`: `x y` surveyed landmarks in the GPS frame (then `map_se2_aligned_rmse_m` compares the map).

Steps: with `observations: detections`, one step per detection time and at least every `max_step_s`; with
`scans`, one step per scan (for `sensor.kind: laser`). The ATE is taken at `gps_point`, the vehicle-fixed point
the antenna measures; fixes that moved `gps_max_excess_m` further than the wheels rolled since the last kept fix
are dropped (multipath), and after `gps_reanchor_s` of dropped fixes the next is kept. `odometry_lag_s` shifts
the odometry's clock against the others (benchmarks/fit_victoria_park.py fits it for Victoria Park).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field

from slamcore.errors import ConfigError
from slamcore.hookspecs import hookimpl
from slamcore.inputs import input_path, ordered_times, valid_ranges
from slamcore.sources.base import (
    Scan,
    Source,
    SourceOptions,
    Step,
    check_start,
    piecewise_controls,
    raw,
    sensor_at_mount,
    step_times,
)
from slamcore.sources.utias import load_table

FOLDER = "a vehicle log folder (odometry.txt; laser.txt, detections.txt, gps.txt, landmarks.txt as it has them)"


def scan_rows(a: np.ndarray, where: str) -> np.ndarray:
    """Laser rows (time, then the ranges) as a reader keeps them: one line when they have no beams; by
    `slamcore.inputs.ordered_times` (repeated times dropped, said once); negative or NaN ranges no return."""
    if a.shape[1] < 2:
        raise ConfigError(f"{where}: its scans have no beams (one number a row, the time); expected t r_1 ... r_N")
    a = a[ordered_times(a[:, 0], where, "scans")]
    r = a[:, 1:]
    r[~valid_ranges(r, where, "beams")] = np.inf
    return a


def path_length(odometry: np.ndarray, times: np.ndarray, motion) -> np.ndarray:
    """Distance the vehicle has rolled by each of `times`, from the (t, u1, u2) readings through the motion
    model (each reading held until the next)."""
    rows = np.column_stack([odometry[:-1, 1:3], np.diff(odometry[:, 0])])
    ds, _ = motion.displacement(rows)
    cum = np.concatenate([[0.0], np.cumsum(np.abs(ds))])
    return np.interp(times, odometry[:, 0], cum)


def drop_gps_outliers(gps: np.ndarray, rolled: np.ndarray, max_excess: float, reanchor_s: float) -> np.ndarray:
    """Keep the fixes that moved at most `max_excess` metres further from the last kept fix than the wheels rolled
    since then (`rolled`: path length at each fix). Multipath jumps move a fix by metres while the car stands or
    crawls; over seconds the wheel speed is good to a few per cent. After `reanchor_s` of rejected fixes the next
    fix is kept, so a lasting GPS shift cannot empty the reference."""
    keep = [0]
    for i in range(1, len(gps)):
        j = keep[-1]
        moved = np.hypot(*(gps[i, 1:3] - gps[j, 1:3]))
        if moved <= rolled[i] - rolled[j] + max_excess or gps[i, 0] - gps[j, 0] > reanchor_s:
            keep.append(i)
    return gps[keep]


class VehicleOptions(SourceOptions):
    kind: str = Field("vehicle", description="this source")
    path: str = Field(..., description=FOLDER)
    start_s: float = Field(0.0, ge=0, description="skip this much of the run [s]")
    duration_s: float | None = Field(None, gt=0, description="use this much of it [s] (default: all)")
    max_step_s: float = Field(1.0, gt=0, description="longest step without a detection [s]")
    max_range: float = Field(30.0, gt=0, description="drop detections farther than this [m]")
    observations: Literal["detections", "scans"] = Field(
        "detections", description="detections: detections.txt; scans: a step per laser scan, for sensor.kind: "
        "laser to extract the features")
    scans: bool = Field(True, description="read the laser scans (logged as foxglove.LaserScan; needed by "
                        "observations: scans)")
    laser_mount: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="the laser's (x, y [m], yaw "
                                                    "[rad]) on the vehicle")
    laser_angles: tuple[float, float] = Field((-np.pi / 2, np.pi / 2), description="the first and last beam's "
                                              "angle in the laser's frame [rad]")
    no_return_m: float = Field(80.0, gt=0, description="a range this long or longer is no return")
    gps_point: tuple[float, float] = Field((0.0, 0.0), description="the vehicle-fixed point (x ahead, y left [m]) "
                                           "whose track the GPS measures: where the ATE is taken")
    align_gps: bool = Field(True, description="the GPS has a frame of its own: take the ATE after SE(2) alignment")
    initial_pose: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="the vehicle's pose at the first "
                                                     "step (x, y [m], heading [rad]); in the GPS frame, when known, "
                                                     "for align_gps: false")
    gps_max_excess_m: float | None = Field(1.5, gt=0, description="drop GPS fixes that moved this much further than "
                                           "the wheels rolled since the last kept fix [m] (null: keep every fix)")
    gps_reanchor_s: float = Field(30.0, gt=0, description="after this long without a kept fix, keep the next [s]")
    odometry_lag_s: float = Field(0.0, description="shift the odometry's time stamps by this much against the laser's "
                                  "and the GPS's (later: positive) [s]")


class VehicleSource(Source):
    kind = "vehicle"
    Options = VehicleOptions

    def __init__(self, options: VehicleOptions, config):
        super().__init__(options, config)
        if config.motion.model not in ("ackermann", "unicycle"):
            raise ConfigError(f"source.kind: {self.kind} reads rates (speed and steering, or v and w) held until the "
                              f"next reading; motion.model: {config.motion.model} takes increments: use ackermann "
                              "or unicycle")
        odometry, detections, gps, landmarks, laser, intensities = self.read(Path(options.path))
        if options.odometry_lag_s:
            odometry = odometry.copy()
            odometry[:, 0] += options.odometry_lag_s
        self.inputs = odometry
        if gps is not None and options.gps_max_excess_m is not None and len(gps):
            rolled = path_length(odometry, gps[:, 0], config.motion)
            gps = drop_gps_outliers(gps, rolled, options.gps_max_excess_m, options.gps_reanchor_s)
        self.gps = gps
        self._landmarks = landmarks
        self.meas = None if detections is None else detections[detections[:, 1] <= options.max_range]
        self.laser = laser if options.scans else None
        self.intensities = intensities if options.scans else None
        if options.observations == "detections" and self.meas is None:
            raise ConfigError(f"{options.path}: no detections.txt; set source.observations: scans (and sensor.kind: "
                              "laser) to extract features from laser.txt")
        if options.observations == "scans" and self.laser is None:
            raise ConfigError(f"{options.path}: source.observations: scans needs the laser scans (laser.txt) and "
                              "source.scans: true")
        check_start(options.start_s, odometry[0, 0], odometry[-1, 0], "the odometry")
        t0 = odometry[0, 0] + options.start_s
        t1 = odometry[-1, 0] if options.duration_s is None else min(odometry[-1, 0], t0 + options.duration_s)
        self.window = (t0, t1)

    def read(self, root: Path):
        """The log's arrays: odometry (N, 3); detections (K, 3 or 4) with bearing about the laser's axis, or None;
        GPS fixes (G, 3), surveyed landmarks (L, 2), scans (S, 1 + beams) and their intensities, or None each.
        A format of another layout overrides this (Victoria Park)."""
        input_path(root, "source.path", "folder", missing=f"point source.path at {FOLDER}")

        def table(name: str, columns: int | None, timed: bool = True, repeats: str = "drop") -> np.ndarray | None:
            path = root / name
            if not path.exists():
                return None
            return load_table(path, columns, FOLDER, timed=timed, repeats=repeats)

        odometry = table("odometry.txt", 3)
        if odometry is None:
            raise ConfigError(f"{root / 'odometry.txt'}: missing; every vehicle log needs its odometry "
                              "(t u1 u2 a line)")
        detections = table("detections.txt", None, repeats="keep")  # the trees of one scan share its time
        if detections is not None and detections.shape[1] not in (3, 4):
            raise ConfigError(f"{root / 'detections.txt'}: {detections.shape[1]} columns; expected t range bearing "
                              "[descriptor]")
        if detections is not None:
            detections = detections[valid_ranges(detections[:, 1], str(root / "detections.txt"), "detections")]
        gps = table("gps.txt", 3)
        landmarks = table("landmarks.txt", 2, timed=False)
        laser, intensities = table("laser.txt", None), table("laser_intensities.txt", None)
        laser = None if laser is None else scan_rows(laser, str(root / "laser.txt"))
        if laser is not None and intensities is not None and (intensities.shape != laser.shape
                                                              or not np.array_equal(intensities[:, 0], laser[:, 0])):
            raise ConfigError(f"{root / 'laser_intensities.txt'}: its rows are not laser.txt's scans (same times "
                              "and beams, one row each)")
        return odometry, detections, gps, landmarks, laser, intensities

    # the reference: GPS of its own frame and times, measuring gps_point
    @property
    def align_reference(self) -> bool:  # type: ignore[override]
        return self.options.align_gps

    @property
    def reference_point(self) -> tuple[float, float]:  # type: ignore[override]
        return tuple(self.options.gps_point)

    def reference(self) -> tuple[np.ndarray, np.ndarray] | None:
        """GPS fixes inside the run's window: times (N,) and positions (N, 2)."""
        if self.gps is None:
            return None
        t0, t1 = self.window
        keep = (self.gps[:, 0] >= t0) & (self.gps[:, 0] <= t1)
        return self.gps[keep, 0], self.gps[keep, 1:3]

    def landmarks(self) -> np.ndarray | None:
        return self._landmarks

    def landmark_ids(self) -> np.ndarray | None:
        """None: a survey has no ids of the map's, so each mapped landmark is matched to its nearest surveyed one."""
        return None

    def resolve_config(self, config):
        """With `laser_mount` set and the scans observed: the range-bearing model's sensor at the mount
        (`sensor_at_mount`; a `measurement.offset` the config sets must agree)."""
        if self.options.observations == "scans" and "laser_mount" in self.options.model_fields_set:
            return sensor_at_mount(config, self.options.laser_mount, "source.laser_mount")
        return config

    def initial_pose(self) -> np.ndarray:
        return np.asarray(self.options.initial_pose, float)

    def step_times(self) -> np.ndarray:
        events = self.laser[:, 0] if self.options.observations == "scans" else self.meas[:, 0]
        return step_times(events, *self.window, self.options.max_step_s)

    def length(self) -> int:
        return len(self.step_times())

    def carries_ids(self) -> bool:
        """Detections and scans without ids (a survey has none of the map's)."""
        return False

    def scan(self, row: int) -> Scan:
        o = self.options
        r = self.laser[row]
        return Scan(float(r[0]), np.where(r[1:] >= o.no_return_m, np.inf, r[1:]), *o.laser_angles, o.laser_mount,
                    None if self.intensities is None else self.intensities[row, 1:])

    def steps(self) -> Iterator[Step]:
        T = self.step_times()
        controls, bounds = piecewise_controls(self.inputs[:, 0], self.inputs[:, 1:3], self.window[0], T)
        if self.options.observations == "scans":
            lt = self.laser[:, 0]
            row = np.searchsorted(lt, T)
            for k, t in enumerate(T):
                scans = [self.scan(int(row[k]))] if row[k] < len(lt) and lt[row[k]] == t else None
                yield Step(t=float(t), controls=controls[bounds[k]:bounds[k + 1]], z=np.zeros((0, 2)),
                           raw=raw(laser=scans))
            return
        mt = self.meas[:, 0]
        mb, me = np.searchsorted(mt, T, side="left"), np.searchsorted(mt, T, side="right")
        if self.laser is not None:
            lt = self.laser[:, 0]
            sb = np.searchsorted(lt, np.concatenate([[self.window[0]], T[:-1]]), side="right")
            se = np.searchsorted(lt, T, side="right")
        for k, t in enumerate(T):
            scans = None if self.laser is None else [self.scan(i) for i in range(sb[k], se[k])]
            rows = self.meas[mb[k]:me[k]]
            yield Step(t=float(t), controls=controls[bounds[k]:bounds[k + 1]], z=rows[:, 1:3],
                       desc=rows[:, 3] if rows.shape[1] > 3 else None, raw=raw(laser=scans))


@hookimpl
def register_sources(register):
    register(VehicleSource)
