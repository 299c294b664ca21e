"""The `trees` extractor: tree trunks as point landmarks from a 2-D laser scan (the Victoria Park method of
Guivant and Nebot, IEEE T-RA 2001).

The scan is cut into segments where the range jumps by more than `jump_m` (or a beam has no return). A segment is a
trunk when it stands in front of what is beside it (both neighbours farther by more than `jump_m`, or no return),
it has at least `min_beams` beams, and its width, the angle it spans times its range, is a trunk's diameter
(`min_diameter_m` to `max_diameter_m`). The trunk's centre lies half a diameter behind its nearest return, on the
segment's middle bearing. Returns (range, bearing about the laser's forward axis, diameter) rows.
"""

from __future__ import annotations

import numpy as np


def extract(ranges: np.ndarray, angle_min: float, angle_max: float, jump_m: float = 1.0, min_beams: int = 1,
            min_diameter_m: float = 0.05, max_diameter_m: float = 2.0, max_range_m: float = 70.0,
            forward: float = np.pi / 2) -> np.ndarray:
    """Trunks (N, 3) in one scan: range to the centre [m], bearing about the laser's forward axis [rad] (the
    beam angle minus `forward`), diameter [m]."""
    r = np.asarray(ranges, float)
    n = r.size
    step = (angle_max - angle_min) / (n - 1)
    valid = np.isfinite(r) & (r <= max_range_m)
    rr = np.where(valid, r, np.inf)
    # a cut between beams i-1 and i where the range jumps or either is no return
    cut = np.ones(n + 1, bool)
    with np.errstate(invalid="ignore"):  # inf - inf between two beams without return
        cut[1:n] = ~(valid[1:] & valid[:-1] & (np.abs(rr[1:] - rr[:-1]) <= jump_m))
    starts = np.nonzero(cut[:n])[0]
    ends = np.r_[starts[1:], n] - 1  # inclusive
    out = []
    for a, b in zip(starts, ends, strict=True):
        if not valid[a] or b - a + 1 < min_beams:
            continue
        near = rr[a:b + 1].min()
        left = rr[a - 1] if a > 0 else np.inf
        right = rr[b + 1] if b + 1 < n else np.inf
        if left - near <= jump_m or right - near <= jump_m:
            continue  # not in front of both neighbours: a wall or a bush, not a trunk
        diameter = (b - a + 1) * step * near
        if not (min_diameter_m <= diameter <= max_diameter_m):
            continue
        bearing = angle_min + 0.5 * (a + b) * step - forward
        out.append((near + 0.5 * diameter, bearing, diameter))
    return np.array(out, float).reshape(-1, 3)
