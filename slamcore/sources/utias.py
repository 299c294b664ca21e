"""UTIAS MRCLAM (Leung et al., IJRR 2011): odometry (v, w), range-bearing sightings of barcoded landmarks, Vicon
ground truth, surveyed landmarks. `source.kind: utias`.

A step is made at every measurement time, and at least every `max_step_s` between them, so that the trajectory is
sampled through gaps without sightings; its controls are the piecewise-constant odometry over the step
(`slamcore.sources.piecewise_controls`), integrated in one FB1 pass. Barcodes are mapped to subject numbers
(the landmark ids); sightings of the other robots, and of barcodes that Barcodes.dat does not list (one in
robot 1's log), are not of landmarks and are dropped. What is read is checked by `slamcore.inputs` (time order,
repeated odometry times, negative ranges, whole-number ids, barcodes and subjects listed once). The odometry's
time stamps run ahead of the motion that Vicon and the camera see by about 0.2 s on every robot; `odometry_lag_s`
shifts them (default 0: the log as recorded; docs/accuracy.md has the fit and what the shift does to the filter).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field

from slamcore.errors import ConfigError
from slamcore.hookspecs import hookimpl
from slamcore.inputs import input_path, integer_ids, open_text, ordered_times, unique_keys, valid_ranges
from slamcore.models.motion import wrap_angle
from slamcore.sources.base import Source, SourceOptions, Step, check_start, piecewise_controls, step_times

ROBOT_SUBJECTS = range(1, 6)


def load_table(path: Path, columns: int | None, folder: str = "the MRCLAM_DatasetN folder",
               timed: bool = True, repeats: Literal["keep", "drop"] = "keep") -> np.ndarray:
    """A table of numbers separated by spaces or commas, '#' comments, as (N, columns) float64 (any number of
    columns, the same on every line, when `columns` is None), read through `slamcore.inputs.open_text` (a regular
    file, plain, .gz or .bz2; lines of at most 1 MiB; the file at most a share of the memory). When
    `timed`, its first column is times checked by `slamcore.inputs.ordered_times`: never going back, and with
    `repeats="drop"` (a stream of readings held until the next) a row whose time repeats in the next one dropped
    (said once). One clear line when it is missing or bad."""
    try:
        with open_text(path, f"a table of {folder}", missing=f"is source.path {folder}?", errors="strict") as f, \
                warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # numpy's "input contained no data": the line below says it
            a = np.loadtxt((line.replace(",", " ") for line in f), comments="#", ndmin=2)
    except (ValueError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: malformed ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})") \
            from None
    if a.size == 0 or (columns is not None and a.shape[1] != columns):
        raise ConfigError(f"{path}: expected {columns or 'some'} columns, found {a.shape[1] if a.size else 0}")
    if not np.all(np.isfinite(a)):
        row = int(np.nonzero(~np.isfinite(a).all(1))[0][0])
        raise ConfigError(f"{path}: NaN or infinite value in data row {row + 1}")
    if timed:
        a = a[ordered_times(a[:, 0], str(path), "rows", repeats=repeats)]
    return a


class UtiasOptions(SourceOptions):
    kind: str = Field("utias", description="this source")
    path: str = Field(..., description="the MRCLAM_DatasetN folder")
    robot: int = Field(1, ge=1, le=5, description="robot number")
    start_s: float = Field(0.0, ge=0, description="skip this much of the robot's log [s]")
    duration_s: float | None = Field(None, gt=0, description="use this much of it [s] (default: all)")
    max_step_s: float = Field(1.0, gt=0, description="longest step without a measurement [s]")
    hide_ids: bool = Field(False, description="drop the landmark ids (unknown data association)")
    odometry_lag_s: float = Field(0.0, description="shift the odometry's time stamps by this much (Vicon sees the "
                                  "robots move about 0.2 s after them: docs/accuracy.md) [s]")


class UtiasSource(Source):
    kind = "utias"
    Options = UtiasOptions

    def __init__(self, options: UtiasOptions, config):
        super().__init__(options, config)
        root = input_path(options.path, "source.path (MRCLAM_Dataset6, or 1..9)", "folder",
                          missing="point source.path at MRCLAM_Dataset6 (or 1..9)")
        r = options.robot
        self.odo = load_table(root / f"Robot{r}_Odometry.dat", 3, repeats="drop")
        self.odo[:, 0] += options.odometry_lag_s
        meas = load_table(root / f"Robot{r}_Measurement.dat", 4)  # sightings of one frame share its time
        self.gt = load_table(root / f"Robot{r}_Groundtruth.dat", 4, repeats="drop")
        barcodes = load_table(root / "Barcodes.dat", 2, timed=False)
        lm = load_table(root / "Landmark_Groundtruth.dat", 5, timed=False)
        where = str(root / "Barcodes.dat")
        subject = integer_ids(barcodes[:, 0], where, "subjects")
        barcode = integer_ids(barcodes[:, 1], where, "barcodes")
        unique_keys(barcode, where, "barcode")
        unique_keys(subject, where, "subject")
        lm_where = str(root / "Landmark_Groundtruth.dat")
        unique_keys(integer_ids(lm[:, 0], lm_where, "subjects"), lm_where, "subject")
        subject_of = dict(zip(barcode.tolist(), subject.tolist(), strict=True))
        where = str(root / f"Robot{r}_Measurement.dat")
        seen = integer_ids(meas[:, 1], where, "barcodes")
        subjects = np.array([subject_of.get(b, -1) for b in seen.tolist()], np.int64).reshape(-1)
        keep = (subjects > 0) & ~np.isin(subjects, ROBOT_SUBJECTS)  # the other robots, unlisted barcodes: no landmark
        rows = np.nonzero(keep)[0]
        rows = rows[valid_ranges(meas[rows, 2], where, "sightings of landmarks")]
        self.meas = meas[rows]
        self.subjects = subjects[rows]
        self._landmark_ids = lm[:, 0].astype(int)
        self._landmarks = lm[:, 1:3]
        check_start(options.start_s, self.odo[0, 0], self.odo[-1, 0], f"robot {options.robot}'s log")
        t0 = self.odo[0, 0] + options.start_s
        t1 = np.inf if options.duration_s is None else t0 + options.duration_s
        t1 = min(t1, self.odo[-1, 0], self.gt[-1, 0])
        self.window = (max(t0, self.gt[0, 0]), t1)

    def landmarks(self) -> np.ndarray:
        return self._landmarks

    def landmark_ids(self) -> np.ndarray:
        return self._landmark_ids

    def truth_at(self, t: np.ndarray) -> np.ndarray:
        gt = self.gt
        th = np.unwrap(gt[:, 3])
        return np.column_stack([np.interp(t, gt[:, 0], gt[:, 1]), np.interp(t, gt[:, 0], gt[:, 2]),
                                wrap_angle(np.interp(t, gt[:, 0], th))])

    def initial_pose(self) -> np.ndarray:
        return self.truth_at(np.array([self.window[0]]))[0]

    def step_times(self) -> np.ndarray:
        return step_times(self.meas[:, 0], *self.window, self.options.max_step_s)

    def length(self) -> int:
        return len(self.step_times())

    def carries_ids(self) -> bool:
        """The landmarks' subject numbers, unless `hide_ids`."""
        return not self.options.hide_ids

    def steps(self) -> Iterator[Step]:
        t0 = self.window[0]
        T = self.step_times()
        controls, bounds = piecewise_controls(self.odo[:, 0], self.odo[:, 1:3], t0, T)
        mt = self.meas[:, 0]
        mb = np.searchsorted(mt, T, side="left")
        me = np.searchsorted(mt, T, side="right")
        truth = self.truth_at(T)
        for k, t in enumerate(T):
            rows = slice(mb[k], me[k])
            z = self.meas[rows, 2:4]
            ids = None if self.options.hide_ids else self.subjects[rows].astype(np.int64)
            yield Step(t=float(t), controls=controls[bounds[k]:bounds[k + 1]], z=z, ids=ids, truth=truth[k])


@hookimpl
def register_sources(register):
    register(UtiasSource)
