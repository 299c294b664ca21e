"""The `corners` extractor: corners of walls from a 2-D laser scan, for indoor buildings.

Split-and-merge (Pavlidis and Horowitz 1974; Nguyen et al., "A comparison of line extraction algorithms using 2D
laser rangefinder for indoor mobile robotics", IROS 2005): the scan's points are cut where consecutive returns are
more than `gap_m` apart; each run is split recursively at the point farthest from the chord between its ends while
that distance exceeds `split_m`; pieces with at least `min_points` points and `min_length_m` are fitted with a
total-least-squares line. Where two consecutive lines of one run meet at an angle between `min_angle_deg` and
180 - `min_angle_deg`, their intersection is a corner. Returns (range, bearing, corner angle) rows in the sensor's
frame.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from slamcore.hookspecs import hookimpl
from slamcore.sensor import Extractor, ExtractorOptions
from slamcore.sources import Scan


class CornersOptions(ExtractorOptions):
    kind: str = Field("corners", description="this extractor")
    gap_m: float = Field(0.3, gt=0, description="points farther apart than this cut a wall [m]")
    split_m: float = Field(0.05, gt=0, description="split a wall where a point is this far off its chord [m]")
    min_points: int = Field(6, ge=2, description="points a wall has at least")
    min_length_m: float = Field(0.4, gt=0, description="shortest wall [m]")
    min_angle_deg: float = Field(45.0, gt=0, lt=90, description="walls meet at least this sharply [deg]")
    max_return_m: float = Field(30.0, gt=0, description="returns beyond this are no return [m]")


def _split(p: np.ndarray, a: int, b: int, split_m: float, out: list[tuple[int, int]]) -> None:
    """Indices [a, b] of p split at the farthest point from the chord while it is farther than split_m."""
    if b - a < 2:
        out.append((a, b))
        return
    d = p[b] - p[a]
    n = np.hypot(*d)
    rel = p[a + 1:b] - p[a]
    dist = np.abs(d[0] * rel[:, 1] - d[1] * rel[:, 0]) / max(n, 1e-12)
    i = int(np.argmax(dist))
    if dist[i] > split_m:
        _split(p, a, a + 1 + i, split_m, out)
        _split(p, a + 1 + i, b, split_m, out)
    else:
        out.append((a, b))


def fit_line(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Total least squares: a point on the line (the centroid) and its unit direction."""
    c = p.mean(axis=0)
    _, _, vt = np.linalg.svd(p - c, full_matrices=False)
    return c, vt[0]


def extract(ranges: np.ndarray, angle_min: float, angle_max: float, gap_m: float = 0.3, split_m: float = 0.05,
            min_points: int = 6, min_length_m: float = 0.4, min_angle_deg: float = 45.0,
            max_range_m: float = 30.0) -> np.ndarray:
    """Corners (N, 3): range [m] and bearing [rad] of the corner point about the sensor's axis, and the angle
    between the two walls [rad]."""
    r = np.asarray(ranges, float)
    angles = np.linspace(angle_min, angle_max, r.size)
    ok = np.isfinite(r) & (r <= max_range_m) & (r > 0)
    pts = np.column_stack([r * np.cos(angles), r * np.sin(angles)])[ok]
    if len(pts) < 2 * min_points:
        return np.zeros((0, 3))
    jumps = np.nonzero(np.hypot(*np.diff(pts, axis=0).T) > gap_m)[0]
    bounds = np.r_[0, jumps + 1, len(pts)]
    out = []
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        pieces: list[tuple[int, int]] = []
        _split(pts, a, b - 1, split_m, pieces)
        lines = []
        for i, j in pieces:
            seg = pts[i:j + 1]
            if len(seg) >= min_points and np.hypot(*(seg[-1] - seg[0])) >= min_length_m:
                lines.append((i, j, *fit_line(seg)))
        for (_, j0, c0, d0), (i1, _, c1, d1) in zip(lines, lines[1:], strict=False):
            if i1 - j0 > 2:  # not neighbours: something lies between them
                continue
            cross = d0[0] * d1[1] - d0[1] * d1[0]
            angle = np.arccos(np.clip(abs(d0 @ d1), 0.0, 1.0))  # between the lines, 0..pi/2
            if angle < np.deg2rad(min_angle_deg):
                continue
            s = ((c1 - c0)[0] * d1[1] - (c1 - c0)[1] * d1[0]) / cross
            q = c0 + s * d0
            if min(np.hypot(*(q - pts[j0])), np.hypot(*(q - pts[i1]))) > 2 * gap_m:
                continue  # the lines meet far from where their points end: not a corner seen here
            out.append((np.hypot(*q), np.arctan2(q[1], q[0]), np.pi - angle))
    return np.array(out, float).reshape(-1, 3)


class Corners(Extractor):
    sensor = "laser"
    kind = "corners"
    Options = CornersOptions

    def extract(self, reading: Scan) -> np.ndarray:
        o = self.options
        return extract(reading.ranges, reading.angle_min, reading.angle_max, o.gap_m, o.split_m, o.min_points,
                       o.min_length_m, o.min_angle_deg, o.max_return_m)


@hookimpl
def register_extractors(register):
    register(Corners)
