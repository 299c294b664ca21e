"""Victoria Park (Guivant and Nebot, ACFR, 2001): a car in a park, trees as landmarks, GPS as ground truth.
`source.kind: victoria_park`, `source.path` = the victoria-park folder (with rfsslam_ascii/).

Inputs: rear-left wheel speed and steering (the Ackermann model's u1, u2), piecewise constant between readings;
observations: the pre-extracted trees of rfsslam_ascii/measurements.dat (range, bearing about the laser's
forward axis, diameter), one step per laser time with trees and at least every `max_step_s`; no landmark ids
(unknown association). GPS fixes are the reference trajectory of the laser's position (the point the ACFR vehicle
model tracks): the ATE is taken there, at GPS times, SE(2)-aligned.
"""

from __future__ import annotations

import gzip
from collections.abc import Iterator
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field

from slamcore.errors import ConfigError
from slamcore.hookspecs import hookimpl
from slamcore.sources import Scan, Source, SourceOptions, Step, piecewise_controls, raw, step_times
from slamcore.sources.utias import load_table


def odometry_path_length(inputs: np.ndarray, times: np.ndarray, wheelbase: float, encoder_offset: float) -> np.ndarray:
    """Distance the centre line has travelled by each of `times`, from the (time, wheel speed, steering) readings."""
    v = np.abs(inputs[:, 1] / (1.0 - np.tan(inputs[:, 2]) * encoder_offset / wheelbase))
    cum = np.concatenate([[0.0], np.cumsum(v[:-1] * np.diff(inputs[:, 0]))])
    return np.interp(times, inputs[:, 0], cum)


def drop_gps_outliers(gps: np.ndarray, odometry_s: np.ndarray, max_excess: float, reanchor_s: float) -> np.ndarray:
    """Keep the fixes that moved at most `max_excess` metres further from the last kept fix than the wheels rolled
    since then (`odometry_s`: path length at each fix). The log's multipath jumps move the fix by 5 to 100 m while
    the car stands or crawls; over seconds the wheel speed is good to a few per cent. After `reanchor_s` of
    rejected fixes, the next fix is kept, so a lasting GPS shift cannot empty the reference."""
    keep = [0]
    for i in range(1, len(gps)):
        j = keep[-1]
        moved = np.hypot(*(gps[i, 1:3] - gps[j, 1:3]))
        if moved <= odometry_s[i] - odometry_s[j] + max_excess or gps[i, 0] - gps[j, 0] > reanchor_s:
            keep.append(i)
    return gps[keep]


REANCHOR_S = 30.0
ACFR_L_H = (2.83, 0.76)  # the vehicle's wheelbase and encoder offset [m]
LASER_MOUNT = (3.78, 0.50, -np.pi / 2)  # a ahead of the rear axle, b left; beams 0..pi start at the right
NO_RETURN_M = 80.0
FOLDER = "the victoria-park folder (holding rfsslam_ascii/)"


def load_scans(path: Path) -> np.ndarray | None:
    """The raw SICK scans: (N, 362) rows of time and 361 ranges over 0..180 deg; None when the file is absent."""
    if not path.exists():
        return None
    try:
        with gzip.open(path) as f:
            return np.array(f.read().split(), float).reshape(-1, 362)
    except (OSError, ValueError, EOFError) as exc:
        raise ConfigError(f"{path}: malformed laser log ({exc}); expected records of 362 numbers") from None


class VictoriaParkOptions(SourceOptions):
    kind: str = Field("victoria_park", description="this source")
    path: str = Field(..., description="the victoria-park folder (holding rfsslam_ascii/)")
    start_s: float = Field(0.0, ge=0, description="skip this much of the run [s]")
    duration_s: float | None = Field(None, gt=0, description="use this much of it [s] (default: all)")
    max_step_s: float = Field(1.0, gt=0, description="longest step without a detection [s]")
    max_range: float = Field(30.0, gt=0, description="drop detections farther than this [m]")
    gps_max_excess_m: float = Field(1.5, gt=0, description="drop GPS fixes that moved this much further than the "
                                    "wheels rolled since the last kept fix [m]")
    scans: bool = Field(True, description="log the raw laser scans of acfr_ascii/LASER.txt.gz (foxglove.LaserScan)")
    observations: Literal["detections", "scans"] = Field(
        "detections", description="detections: the pre-extracted trees; scans: a step per raw scan, for "
        "sensor.kind: laser to extract the trees")


class VictoriaParkSource(Source):
    kind = "victoria_park"
    Options = VictoriaParkOptions
    align_reference = True
    reference_point = LASER_MOUNT[:2]  # the ACFR vehicle model tracks the laser, as GPS evaluations of this log do

    def __init__(self, options: VictoriaParkOptions, config):
        super().__init__(options, config)
        root = Path(options.path) / "rfsslam_ascii"
        self.inputs = load_table(root / "inputs.dat", 3, FOLDER)
        meas = load_table(root / "measurements.dat", 4, FOLDER)
        gps = load_table(root / "gps.dat", 3, FOLDER)
        rolled = odometry_path_length(self.inputs, gps[:, 0], *ACFR_L_H)
        self.gps = drop_gps_outliers(gps, rolled, options.gps_max_excess_m, REANCHOR_S)
        meas = meas[meas[:, 1] <= options.max_range]
        meas[:, 2] -= np.pi / 2  # 0..pi in the laser frame -> about the laser's forward axis
        self.meas = meas
        t0 = self.inputs[0, 0] + options.start_s
        t1 = self.inputs[-1, 0] if options.duration_s is None else min(self.inputs[-1, 0], t0 + options.duration_s)
        self.window = (t0, t1)
        self.laser = load_scans(Path(options.path) / "acfr_ascii" / "LASER.txt.gz") if options.scans else None

    def initial_pose(self) -> np.ndarray:
        return np.zeros(3)

    def reference(self) -> tuple[np.ndarray, np.ndarray]:
        """GPS fixes inside the run's window: times (N,) and positions (N, 2)."""
        t0, t1 = self.window
        keep = (self.gps[:, 0] >= t0) & (self.gps[:, 0] <= t1)
        return self.gps[keep, 0], self.gps[keep, 1:3]

    def step_times(self) -> np.ndarray:
        if self.options.observations == "scans":
            if self.laser is None:
                raise ConfigError("source.observations: scans needs acfr_ascii/LASER.txt.gz and source.scans: true")
            return step_times(self.laser[:, 0], *self.window, self.options.max_step_s)
        return step_times(self.meas[:, 0], *self.window, self.options.max_step_s)

    def length(self) -> int:
        return len(self.step_times())

    def steps(self) -> Iterator[Step]:
        if self.options.observations == "scans":
            yield from self.scan_steps()
            return
        T = self.step_times()
        controls, bounds = piecewise_controls(self.inputs[:, 0], self.inputs[:, 1:3], self.window[0], T)
        mt = self.meas[:, 0]
        mb, me = np.searchsorted(mt, T, side="left"), np.searchsorted(mt, T, side="right")
        if self.laser is not None:
            lt = self.laser[:, 0]
            sb = np.searchsorted(lt, np.concatenate([[self.window[0]], T[:-1]]), side="right")
            se = np.searchsorted(lt, T, side="right")
        for k, t in enumerate(T):
            scans = None
            if self.laser is not None:
                rows = self.laser[sb[k]:se[k]]
                scans = [Scan(float(r[0]), np.where(r[1:] >= NO_RETURN_M, np.inf, r[1:]), 0.0, np.pi, LASER_MOUNT)
                         for r in rows]
            yield Step(t=float(t), controls=controls[bounds[k]:bounds[k + 1]], z=self.meas[mb[k]:me[k], 1:3],
                       desc=self.meas[mb[k]:me[k], 3], raw=raw(laser=scans))


    def scan_steps(self) -> Iterator[Step]:
        """A step per raw scan (and at least every max_step_s), each with its scan and no observations."""
        T = self.step_times()
        lt = self.laser[:, 0]
        controls, bounds = piecewise_controls(self.inputs[:, 0], self.inputs[:, 1:3], self.window[0], T)
        row = np.searchsorted(lt, T)
        for k, t in enumerate(T):
            scans = None
            if row[k] < len(lt) and lt[row[k]] == t:
                r = self.laser[row[k]]
                scans = [Scan(float(t), np.where(r[1:] >= NO_RETURN_M, np.inf, r[1:]), 0.0, np.pi, LASER_MOUNT)]
            yield Step(t=float(t), controls=controls[bounds[k]:bounds[k + 1]], z=np.zeros((0, 2)), raw=raw(laser=scans))


@hookimpl
def register_sources(register):
    register(VictoriaParkSource)
