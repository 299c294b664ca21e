"""The `poles` extractor: reflective poles or tape, from the intensities of a 2-D laser scan.

Returns at least as bright as `min_intensity` are kept; neighbouring bright returns (at most `max_gap_beams` dim
beams between them, ranges within `cluster_m`) form one cluster, and a cluster no wider than `max_width_m` is a
pole. Its point is the centroid of its returns; the descriptor is its width. A scan without intensities has no
poles.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from slamcore.hookspecs import hookimpl
from slamcore.sensor import Extractor, ExtractorOptions
from slamcore.sources import Scan


class PolesOptions(ExtractorOptions):
    kind: str = Field("poles", description="this extractor")
    min_intensity: float = Field(1.0, description="a return this bright is a reflector (in the scan's units)")
    cluster_m: float = Field(0.3, gt=0, description="bright returns this close in range are one pole [m]")
    max_gap_beams: int = Field(1, ge=0, description="dim beams allowed inside one pole")
    max_width_m: float = Field(0.5, gt=0, description="widest pole [m]")
    max_return_m: float = Field(80.0, gt=0, description="returns beyond this are no return [m]")


def extract(scan: Scan, o: PolesOptions) -> np.ndarray:
    """Poles (N, 3): range [m] and beam angle [rad] of each cluster's centroid, and its width [m]."""
    if scan.intensities is None:
        return np.zeros((0, 3))
    r = np.asarray(scan.ranges, float)
    angles = np.linspace(scan.angle_min, scan.angle_max, r.size)
    bright = np.nonzero(np.isfinite(r) & (r > 0) & (r < o.max_return_m)
                        & (np.asarray(scan.intensities, float) >= o.min_intensity))[0]
    if not len(bright):
        return np.zeros((0, 3))
    cut = np.nonzero((np.diff(bright) > o.max_gap_beams + 1) | (np.abs(np.diff(r[bright])) > o.cluster_m))[0]
    out = []
    for group in np.split(bright, cut + 1):
        p = np.column_stack([r[group] * np.cos(angles[group]), r[group] * np.sin(angles[group])])
        width = float(np.hypot(*(p[-1] - p[0])))
        if width <= o.max_width_m:
            c = p.mean(axis=0)
            out.append((np.hypot(*c), np.arctan2(c[1], c[0]), width))
    return np.array(out, float).reshape(-1, 3)


class Poles(Extractor):
    sensor = "laser"
    kind = "poles"
    Options = PolesOptions
    needs = ("intensities",)

    def extract(self, reading: Scan) -> np.ndarray:
        return extract(reading, self.options)


@hookimpl
def register_extractors(register):
    register(Poles)
