"""Victoria Park (Guivant and Nebot, ACFR, 2001): a car in a park, trees as landmarks, GPS as ground truth.
`source.kind: victoria_park`, `source.path` = the victoria-park folder (with rfsslam_ascii/).

Inputs: rear-left wheel speed and steering (the Ackermann model's u1, u2), piecewise constant between readings;
observations: the pre-extracted trees of rfsslam_ascii/measurements.dat (range, bearing about the laser's
forward axis, diameter), one step per laser time with trees and at least every `max_step_s`; no landmark ids
(unknown association). GPS fixes are the reference trajectory: the ATE is taken at GPS times, SE(2)-aligned.
"""

from __future__ import annotations

import gzip
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from pydantic import Field

from slamcore.errors import ConfigError
from slamcore.hookspecs import hookimpl
from slamcore.sources import Scan, Source, SourceOptions, Step, piecewise_controls, step_times
from slamcore.sources.utias import load_table


def drop_gps_outliers(gps: np.ndarray, max_speed: float) -> np.ndarray:
    """Keep the fixes reachable from the previous kept fix at `max_speed` (the log has multipath jumps of 100 m)."""
    keep = [0]
    for i in range(1, len(gps)):
        j = keep[-1]
        dt = max(gps[i, 0] - gps[j, 0], 1e-3)
        if np.hypot(*(gps[i, 1:] - gps[j, 1:])) <= max_speed * dt + 1.0:
            keep.append(i)
    return gps[keep]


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
    gps_max_speed: float = Field(15.0, gt=0, description="drop GPS fixes that imply a faster move [m/s]")
    scans: bool = Field(True, description="log the raw laser scans of acfr_ascii/LASER.txt.gz (foxglove.LaserScan)")


class VictoriaParkSource(Source):
    kind = "victoria_park"
    Options = VictoriaParkOptions
    align_reference = True

    def __init__(self, options: VictoriaParkOptions, config):
        super().__init__(options, config)
        root = Path(options.path) / "rfsslam_ascii"
        self.inputs = load_table(root / "inputs.dat", 3, FOLDER)
        meas = load_table(root / "measurements.dat", 4, FOLDER)
        self.gps = drop_gps_outliers(load_table(root / "gps.dat", 3, FOLDER), options.gps_max_speed)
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

    def steps(self) -> Iterator[Step]:
        T = step_times(self.meas[:, 0], *self.window, self.options.max_step_s)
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
                       scans=scans)


@hookimpl
def register_sources(register):
    register(VictoriaParkSource)
