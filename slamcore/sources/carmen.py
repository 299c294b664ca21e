"""CARMEN laser logs (`source.kind: carmen`, `source.path` = a `.clf` or `.log` file, plain, gzip or bzip2), as in
the Freiburg SLAM evaluation collection (Intel, ACES; ../shared/datasets/radish-raw and laser-logs).

Read: `ODOM x y theta tv rv accel timestamp ...` and `FLASER n r1..rn x y theta odom_x odom_y odom_theta timestamp
...` (`RLASER` too, with `source.laser: rear`). A step per laser scan, with the scan (the beams spread evenly over
`fov_deg`, centred on the robot's heading; a range at `max_range` or beyond is no return) for a sensor adapter; its
controls are the unicycle readings (v, w, dt) of the odometry poses' increments since the previous step (the
displacement along the mid-step heading, as eq. 2 moves), so that integrating them gives back the log's odometry
up to its sideways slips. CARMEN logs carry no ground truth;
the benchmark's `.relations` files are scored by `slamcore eval --relations`. Scans are taken in time order (the
Intel logs carry stamps up to 0.9 s out of order; each scan keeps the odometry pose on its own line); a stamp more
than `JITTER_S` before the latest one above it is refused. The file is read through `slamcore.inputs.open_text`:
lines of at most 1 MiB, and a .gz or .bz2 cut short or damaged is one line.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field

from slamcore.errors import ConfigError, warn_once
from slamcore.hookspecs import hookimpl
from slamcore.inputs import dropped, open_text, ordered_times, valid_ranges
from slamcore.sources.base import LASER, Scan, Source, SourceOptions, Step, check_start, pose_controls

#: how far a scan's stamp may lie before the latest one above it and still be put in time order [s]: the Intel
#: logs' scans go back by up to 0.90 s (radish-raw/intel.clf: 1612 of 13631 scans; intel-corrected.log: 0.86 s);
#: further back is a stamp of another time (an edited line, a clock reset), refused in one line
JITTER_S = 2.0


def read_log(path: Path, laser: str) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Odometry poses at the laser times (N, 3), the laser times (N,) and the scans' ranges, checked by
    `slamcore.inputs`: scans without beams are dropped, negative ranges made no return, scans put in time order and
    those sharing a time dropped (each said once with a count). A line's time is its `timestamp` (the robot's
    clock), or its `logger_timestamp` where that one repeats less (a log that printed the first with too few
    digits); a log whose times are too coarse either way is refused in one line."""
    tag = {"front": "FLASER", "rear": "RLASER"}[laser]
    poses, times, logged, scans, where = [], [], [], [], []
    with open_text(path, "a CARMEN log (source.path)", missing="is source.path a CARMEN .clf or .log file?") as f:
        for lineno, line in enumerate(f, 1):  # bounded, and a cut or damaged .gz/.bz2 is one line: slamcore.inputs
            if not line.startswith(tag):
                continue
            parts = line.split()
            try:
                n = int(parts[1])
                ranges = np.array(parts[2:2 + n], float)
                x, y, th = (float(v) for v in parts[2 + n + 3:2 + n + 6])  # the odometry pose of the scan
                t = float(parts[2 + n + 6])
                t_log = float(parts[2 + n + 8]) if len(parts) > 2 + n + 8 else t
            except (ValueError, IndexError) as exc:
                raise ConfigError(f"{path}, line {lineno}: malformed {tag} line ({exc})") from None
            if n < 0 or len(ranges) != n:
                raise ConfigError(f"{path}, line {lineno}: {tag} says {n} beams, has {len(ranges)}")
            if not np.all(np.isfinite((x, y, th, t))):
                raise ConfigError(f"{path}, line {lineno}: NaN or infinite time or odometry pose in a {tag} "
                                  "line; fix or remove the line")
            poses.append((x, y, th))
            times.append(t)
            logged.append(t_log if np.isfinite(t_log) else t)
            scans.append(ranges)
            where.append(lineno)
    if not times:
        raise ConfigError(f"{path}: no {tag} lines; is it a CARMEN log?")
    beams = np.array([len(r) for r in scans])
    dropped(str(path), int(np.sum(beams == 0)), len(scans), f"{tag} scans", "no beams")
    if not np.any(beams):
        raise ConfigError(f"{path}: every {tag} line has 0 beams; nothing to read")
    keep = np.nonzero(beams > 0)[0]
    stamp, logger = np.array(times), np.array(logged)
    if len(np.unique(logger[keep])) > len(np.unique(stamp[keep])):
        warn_once(f"{path}: the {tag} lines' timestamps repeat more often than their logger_timestamps: reading "
                  "the logger_timestamp as the scans' time")
        stamp = logger
    order = keep[ordered_times(stamp[keep], str(path), f"{tag} scans", sort=JITTER_S, lines=np.array(where)[keep])]
    ranges = [scans[i] for i in order]
    flat = np.concatenate(ranges)
    flat[~valid_ranges(flat, str(path), f"{tag} beams")] = np.inf  # no return
    return np.array(poses)[order], stamp[order], np.split(flat, np.cumsum([len(r) for r in ranges])[:-1])


class CarmenOptions(SourceOptions):
    kind: str = Field("carmen", description="this source")
    path: str = Field(..., description="a CARMEN .clf or .log file (plain, .gz or .bz2)")
    laser: Literal["front", "rear"] = Field("front", description="FLASER or RLASER lines")
    fov_deg: float = Field(180.0, gt=0, le=360, description="the beams' spread, centred on the heading [deg]")
    max_range: float = Field(50.0, gt=0, description="ranges at or beyond this are no return [m]")
    start_s: float = Field(0.0, ge=0, description="skip this much of the log [s]")
    duration_s: float | None = Field(None, gt=0, description="use this much of it [s] (default: all)")


class CarmenSource(Source):
    kind = "carmen"
    Options = CarmenOptions

    def __init__(self, options: CarmenOptions, config):
        super().__init__(options, config)
        odo, t, scans = read_log(Path(options.path), options.laser)
        check_start(options.start_s, t[0], t[-1], str(options.path))
        t0 = t[0] + options.start_s
        t1 = np.inf if options.duration_s is None else t0 + options.duration_s
        keep = np.nonzero((t >= t0) & (t <= t1))[0]
        self.odo, self.t = odo[keep], t[keep]
        self.scans = [scans[i] for i in keep]

    def initial_pose(self) -> np.ndarray:
        return np.zeros(3)  # the run's frame starts at the first scan

    def controls(self) -> np.ndarray:
        """(v, w, dt) between consecutive scans from the odometry poses (N - 1, 3)."""
        return pose_controls(self.odo, self.t)

    def length(self) -> int:
        return len(self.t)

    def carries_ids(self) -> bool:
        """Scans only: a laser sensor's features, which have no ids."""
        return False

    def steps(self) -> Iterator[Step]:
        o = self.options
        u = self.controls()
        half = np.deg2rad(o.fov_deg) / 2
        for k in range(len(self.t)):
            r = self.scans[k]
            scan = Scan(float(self.t[k]), np.where(r >= o.max_range, np.inf, r), -half, half, (0.0, 0.0, 0.0))
            yield Step(t=float(self.t[k]), controls=u[k - 1:k] if k else np.zeros((0, 3)), z=np.zeros((0, 2)),
                       raw={LASER: [scan]})


@hookimpl
def register_sources(register):
    register(CarmenSource)
