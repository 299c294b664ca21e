"""Victoria Park (Guivant and Nebot, ACFR, 2001): a car in a park, trees as landmarks, GPS as ground truth.
`source.kind: victoria_park`, `source.path` = the victoria-park folder (with rfsslam_ascii/).

Inputs: rear-left wheel speed and steering (the Ackermann model's u1, u2), piecewise constant between readings;
observations: the pre-extracted trees of rfsslam_ascii/measurements.dat (range, bearing about the laser's
forward axis, diameter), one step per laser time with trees and at least every `max_step_s`; no landmark ids
(unknown association). GPS fixes are the reference trajectory of the laser's position (the point the ACFR vehicle
model tracks): the ATE is taken there, at GPS times, SE(2)-aligned.

It is an instance of the general vehicle source (slamcore.sources.vehicle): the same options, with the ACFR car's
laser mounting, beam angles and GPS point as their defaults, reading the log's own files.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydantic import Field

from slamcore.errors import ConfigError
from slamcore.hookspecs import hookimpl
from slamcore.inputs import input_path, open_text, valid_ranges
from slamcore.sources.utias import load_table
from slamcore.sources.vehicle import VehicleOptions, VehicleSource, scan_rows

LASER_MOUNT = (3.78, 0.50, -np.pi / 2)  # a ahead of the rear axle, b left; beams 0..pi start at the right
FOLDER = "the victoria-park folder (holding rfsslam_ascii/)"


def load_scans(path: Path) -> np.ndarray | None:
    """The raw SICK scans: (N, 362) rows of time and 361 ranges over 0..180 deg (the file is one line of them,
    read as values by `slamcore.inputs.open_text`), checked by `slamcore.inputs` (time order, repeated times
    dropped, negative ranges made no return); None when the file is absent."""
    if not path.exists():
        return None
    with open_text(path, "the raw laser log") as f:  # bounded; a cut or damaged .gz is one line (slamcore.inputs)
        try:
            values = [np.array(chunk, float) for chunk in f.tokens()]
            a = np.concatenate(values).reshape(-1, 362) if values else np.zeros((0, 362))
        except ValueError as exc:
            raise ConfigError(f"{path}: malformed laser log ({exc}); expected records of 362 numbers") from None
    return scan_rows(a, str(path))


class VictoriaParkOptions(VehicleOptions):
    kind: str = Field("victoria_park", description="this source")
    path: str = Field(..., description=FOLDER)
    scans: bool = Field(True, description="log the raw laser scans of acfr_ascii/LASER.txt.gz (foxglove.LaserScan)")
    laser_mount: tuple[float, float, float] = Field(LASER_MOUNT, description="the SICK laser's (x, y [m], yaw "
                                                    "[rad]) on the ACFR car (beams 0..pi start at its right)")
    laser_angles: tuple[float, float] = Field((0.0, np.pi), description="the first and last beam's angle [rad]")
    gps_point: tuple[float, float] = Field(LASER_MOUNT[:2], description="where the ATE is taken: the laser, the "
                                           "point the ACFR vehicle model tracks, as GPS evaluations of this log do")


class VictoriaParkSource(VehicleSource):
    kind = "victoria_park"
    Options = VictoriaParkOptions

    def read(self, root: Path):
        """rfsslam_ascii's inputs, trees (bearing 0..pi in the laser frame, made about its forward axis) and GPS;
        acfr_ascii's raw scans. No surveyed landmarks, no intensities."""
        input_path(root, "source.path", "folder", missing=f"point source.path at {FOLDER}")
        ascii_root = root / "rfsslam_ascii"
        odometry = load_table(ascii_root / "inputs.dat", 3, FOLDER, repeats="drop")
        meas = load_table(ascii_root / "measurements.dat", 4, FOLDER)
        meas = meas[valid_ranges(meas[:, 1], str(ascii_root / "measurements.dat"), "detections")]
        gps = load_table(ascii_root / "gps.dat", 3, FOLDER, repeats="drop")
        meas[:, 2] -= np.pi / 2
        laser = load_scans(root / "acfr_ascii" / "LASER.txt.gz") if self.options.scans else None
        return odometry, meas, gps, None, laser, None


@hookimpl
def register_sources(register):
    register(VictoriaParkSource)
