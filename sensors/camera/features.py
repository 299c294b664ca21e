"""FAST corners spread over the image, descriptor patches, and the zero-mean SSD of the paper's eq. 1.

    ZSSD(P, Q) = sum_ij ((P_ij - mean P) - (Q_ij - mean Q))^2

over two n x n patches; `zssd` returns it divided by n^2 (a mean squared grey-level difference), so one threshold
serves every patch size.
"""

from __future__ import annotations

import cv2
import numpy as np


def detect(image: np.ndarray, threshold: int, nonmax: bool, cap: int, grid: tuple[int, int],
           margin: int) -> np.ndarray:
    """FAST corners (N, 2) as (u, v), at most `cap`, spread over a `grid` of cells (columns, rows): each cell keeps
    its strongest corners up to an equal share of the cap, so texture-rich corners of the image do not take them
    all. Corners within `margin` pixels of the border (where no whole patch fits) are dropped."""
    fast = cv2.FastFeatureDetector_create(threshold=int(threshold), nonmaxSuppression=bool(nonmax))
    kps = fast.detect(image, None)
    if not kps:
        return np.zeros((0, 2))
    pts = cv2.KeyPoint_convert(kps).astype(np.float64)
    score = np.fromiter((k.response for k in kps), np.float64, len(kps))
    h, w = image.shape[:2]
    ok = (pts[:, 0] >= margin) & (pts[:, 0] < w - margin) & (pts[:, 1] >= margin) & (pts[:, 1] < h - margin)
    pts, score = pts[ok], score[ok]
    cols, rows = grid
    cell = (np.minimum(pts[:, 0] * cols // w, cols - 1) + cols * np.minimum(pts[:, 1] * rows // h, rows - 1))
    share = max(1, cap // (cols * rows))
    order = np.lexsort((-score, cell))
    rank = np.empty(len(order), np.int64)
    c_sorted = cell[order]
    starts = np.r_[0, np.nonzero(np.diff(c_sorted))[0] + 1]
    for a, b in zip(starts, np.r_[starts[1:], len(order)], strict=True):
        rank[order[a:b]] = np.arange(b - a)
    keep = rank < share
    out, s = pts[keep], score[keep]
    return out[np.argsort(-s, kind="stable")][:cap]


def patches(image: np.ndarray, pts: np.ndarray, half: int) -> np.ndarray:
    """The (2 half + 1)^2 patches (N, n, n) around integer-rounded points, as float32."""
    n = 2 * half + 1
    img = image.astype(np.float32)
    u = np.rint(pts[:, 0]).astype(np.int64)
    v = np.rint(pts[:, 1]).astype(np.int64)
    dv, du = np.mgrid[-half:half + 1, -half:half + 1]
    return img[v[:, None, None] + dv, u[:, None, None] + du].reshape(-1, n, n)


def zssd(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Eq. 1 per pixel between patches a (..., n, n) and b (..., n, n) (broadcast)."""
    da = a - a.mean(axis=(-2, -1), keepdims=True)
    db = b - b.mean(axis=(-2, -1), keepdims=True)
    return ((da - db) ** 2).mean(axis=(-2, -1))
