"""Closed-form small-matrix algebra on components (the same formulas the GPU kernels use).

Matrices are tuples of equally shaped arrays: a symmetric 2x2 is (xx, xy, yy); a symmetric 3x3 (pose order
x, y, theta) is (xx, xy, xt, yy, yt, tt); a general 2x2 or 2x3 is its entries row by row. Working on contiguous
component arrays is several times faster in numpy than batched matmul on (N, 2, 2) stacks.
"""

from __future__ import annotations

import numpy as np

LOG_2PI_SQ = 2.0 * np.log(2.0 * np.pi)


def sym2(A: np.ndarray) -> tuple:
    """Components of a stack of symmetric 2x2 matrices (..., 2, 2)."""
    return A[..., 0, 0], A[..., 0, 1], A[..., 1, 1]


def sym3(A: np.ndarray) -> tuple:
    return A[..., 0, 0], A[..., 0, 1], A[..., 0, 2], A[..., 1, 1], A[..., 1, 2], A[..., 2, 2]


def quad2(H: tuple, P: tuple) -> tuple:
    """H P H^T for a general 2x2 H and a symmetric 2x2 P: a symmetric 2x2."""
    a, b, c, d = H
    p, q, r = P
    t00, t01 = a * p + b * q, a * q + b * r
    t10, t11 = c * p + d * q, c * q + d * r
    return t00 * a + t01 * b, t00 * c + t01 * d, t10 * c + t11 * d


def quad23(H: tuple, R: tuple) -> tuple:
    """H R H^T for a 2x3 H and a symmetric 3x3 R: a symmetric 2x2."""
    h0, h1, h2, h3, h4, h5 = H
    xx, xy, xt, yy, yt, tt = R
    u0, u1, u2 = h0 * xx + h1 * xy + h2 * xt, h0 * xy + h1 * yy + h2 * yt, h0 * xt + h1 * yt + h2 * tt
    v0, v1, v2 = h3 * xx + h4 * xy + h5 * xt, h3 * xy + h4 * yy + h5 * yt, h3 * xt + h4 * yt + h5 * tt
    return u0 * h0 + u1 * h1 + u2 * h2, u0 * h3 + u1 * h4 + u2 * h5, v0 * h3 + v1 * h4 + v2 * h5


def inv_sym2(S: tuple) -> tuple[tuple, np.ndarray]:
    """Inverse and determinant of a symmetric 2x2."""
    a, b, d = S
    det = a * d - b * b
    inv = 1.0 / det
    return (d * inv, -b * inv, a * inv), det


def loglik2(n0, n1, S: tuple):
    """log N(nu; 0, S) for 2-vectors nu = (n0, n1) and symmetric 2x2 S."""
    (i00, i01, i11), det = inv_sym2(S)
    maha = n0 * n0 * i00 + 2.0 * n0 * n1 * i01 + n1 * n1 * i11
    return -0.5 * maha - 0.5 * (LOG_2PI_SQ + np.log(det))


def chol3(S: tuple, jitter: float = 1e-6, floor: float = 1e-18) -> tuple:
    """Lower Cholesky factor (l00, l10, l11, l20, l21, l22) of S + jitter * trace(S) * I for a symmetric PSD 3x3.
    A pose covariance from two noise sources (one control reading) is singular, and rounding decides whether its
    null pivot comes out 1e-20 or -1e-9 (float32 input from another backend); a floored pivot then divides
    rounding noise into a draw of a tenth of a radian. The jitter keeps every pivot at least jitter * trace, so
    the factor stays within sqrt(trace) and the sampled covariance within 1e-6 of the trace of S."""
    s00, s01, s02, s11, s12, s22 = S
    d = jitter * (np.abs(s00) + np.abs(s11) + np.abs(s22))
    l00 = np.sqrt(np.maximum(s00 + d, floor))
    l10 = s01 / l00
    l20 = s02 / l00
    l11 = np.sqrt(np.maximum(s11 + d - l10 * l10, floor))
    l21 = (s12 - l20 * l10) / l11
    l22 = np.sqrt(np.maximum(s22 + d - l20 * l20 - l21 * l21, floor))
    return l00, l10, l11, l20, l21, l22
