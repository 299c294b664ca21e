"""The `trees` extractor: tree trunks as point landmarks from a 2-D laser scan, the Victoria Park method of Guivant
and Nebot (ACFR; IEEE T-RA 2001), with its published thresholds as the defaults.

1. Returns at or beyond `max_return_m` are no return. The remaining returns are cut into segments where the range
   jumps by more than `jump_m` or more than `max_gap_deg` of returns are missing.
2. Clutter: a segment whose end lies within `isolation_m` of the start of one of the next `isolation_segments`
   segments belongs to a cluster (bushes, a wall behind), and both are dropped. A trunk stands alone.
3. Occlusion: of two segments less than `occlusion_deg` apart in angle, the farther one is partly hidden and its
   width cannot be measured; it is dropped.
4. A trunk is narrow (its ends less than `max_diameter_m` apart), farther than `min_range_m`, not cut off by the
   scan's ends (`edge_deg`), and round: the ranges at its two ends differ by less than `roundness` times its width.
   A slanted piece of wall fails the last test.
5. Its diameter is its angular width (plus one beam) times its mean range; its centre lies half a diameter behind
   the middle beam's return, on the segment's middle angle.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from slamcore.hookspecs import hookimpl
from slamcore.sensor import Extractor, ExtractorOptions
from slamcore.sources import Scan


class TreesOptions(ExtractorOptions):
    kind: str = Field("trees", description="this extractor")
    max_return_m: float = Field(75.0, gt=0, description="returns at or beyond this are no return [m]")
    jump_m: float = Field(1.5, gt=0, description="a range jump this large cuts the scan [m]")
    max_gap_deg: float = Field(5.0, gt=0, description="so do missing returns over more than this angle [deg]")
    isolation_m: float = Field(3.0, ge=0, description="segments with ends this close are clutter [m]")
    isolation_segments: int = Field(3, ge=0, description="how many following segments the clutter test looks at")
    occlusion_deg: float = Field(1.0, ge=0, description="of two segments closer than this in angle the farther "
                                 "one is dropped [deg]")
    max_diameter_m: float = Field(1.0, gt=0, description="widest trunk (chord between its ends) [m]")
    min_range_m: float = Field(1.0, ge=0, description="nearest trunk [m]")
    edge_deg: float = Field(2.94, ge=0, description="segments this near the scan's ends may be cut off [deg]")
    roundness: float = Field(1 / 3, gt=0, description="end ranges differ by less than this times the width")


def extract(scan: Scan, o: TreesOptions) -> np.ndarray:
    """Trunks (N, 3) in one scan: range to the centre [m], beam angle of the centre [rad], diameter [m]."""
    r = np.asarray(scan.ranges, float)
    n = r.size
    angles = np.linspace(scan.angle_min, scan.angle_max, n)
    step = (scan.angle_max - scan.angle_min) / max(n - 1, 1)
    ok = np.isfinite(r) & (r > 0) & (r < o.max_return_m)
    R, A = r[ok], angles[ok]
    if not len(R):
        return np.zeros((0, 3))
    cut = np.nonzero((np.abs(np.diff(R)) > o.jump_m) | (np.diff(A) > np.deg2rad(o.max_gap_deg)))[0]
    s, e = np.r_[0, cut + 1], np.r_[cut, len(R) - 1]  # first and last return of each segment
    ps = np.column_stack([R[s] * np.cos(A[s]), R[s] * np.sin(A[s])])
    pe = np.column_stack([R[e] * np.cos(A[e]), R[e] * np.sin(A[e])])
    drop = np.zeros(len(s), bool)
    for d in range(1, min(o.isolation_segments, len(s) - 1) + 1):
        near = np.hypot(*(ps[d:] - pe[:-d]).T) < o.isolation_m
        drop[:-d] |= near
        drop[d:] |= near
    if len(s) > 1:
        close = np.nonzero(A[s[1:]] - A[e[:-1]] < np.deg2rad(o.occlusion_deg))[0]
        drop[close + (R[s[1:]] > R[e[:-1]])[close]] = True
    width = (A[e] - A[s] + step) * 0.5 * (R[s] + R[e])
    edge = np.deg2rad(o.edge_deg)
    keep = (~drop & (np.hypot(*(ps - pe).T) < o.max_diameter_m) & (R[s] > o.min_range_m)
            & (A[s] > scan.angle_min + edge) & (A[e] < scan.angle_max - edge)
            & (np.abs(R[s] - R[e]) < o.roundness * width))
    s, e, width = s[keep], e[keep], width[keep]
    mid = 0.5 * (s + e)
    middle = 0.5 * (R[np.floor(mid).astype(int)] + R[np.ceil(mid).astype(int)])
    return np.column_stack([middle + 0.5 * width, 0.5 * (A[s] + A[e]), width])


class Trees(Extractor):
    sensor = "laser"
    kind = "trees"
    Options = TreesOptions

    def extract(self, reading: Scan) -> np.ndarray:
        return extract(reading, self.options)


@hookimpl
def register_extractors(register):
    register(Trees)
