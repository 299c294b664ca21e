"""Closed-form small-matrix algebra over batches (the same formulas the GPU kernels use)."""

from __future__ import annotations

import numpy as np


def inv2(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse and determinant of a batch of 2x2 matrices (..., 2, 2)."""
    a, b, c, d = A[..., 0, 0], A[..., 0, 1], A[..., 1, 0], A[..., 1, 1]
    det = a * d - b * c
    inv = np.empty_like(A)
    inv[..., 0, 0] = d / det
    inv[..., 0, 1] = -b / det
    inv[..., 1, 0] = -c / det
    inv[..., 1, 1] = a / det
    return inv, det


def symmetrize(A: np.ndarray) -> np.ndarray:
    return 0.5 * (A + np.swapaxes(A, -1, -2))


def chol3(S: np.ndarray, floor: float = 1e-18) -> np.ndarray:
    """Lower Cholesky factor of a batch of 3x3 symmetric PSD matrices; pivots are floored so a singular
    covariance (no noise along some direction) gives a zero column instead of NaN."""
    s00, s10, s11 = S[..., 0, 0], S[..., 1, 0], S[..., 1, 1]
    s20, s21, s22 = S[..., 2, 0], S[..., 2, 1], S[..., 2, 2]
    l00 = np.sqrt(np.maximum(s00, floor))
    l10 = s10 / l00
    l20 = s20 / l00
    l11 = np.sqrt(np.maximum(s11 - l10 * l10, floor))
    l21 = (s21 - l20 * l10) / l11
    l22 = np.sqrt(np.maximum(s22 - l20 * l20 - l21 * l21, floor))
    L = np.zeros(S.shape)
    L[..., 0, 0], L[..., 1, 0], L[..., 2, 0] = l00, l10, l20
    L[..., 1, 1], L[..., 2, 1], L[..., 2, 2] = l11, l21, l22
    return L


def mahalanobis_loglik(nu: np.ndarray, S: np.ndarray) -> np.ndarray:
    """log N(nu; 0, S) for 2-vectors nu (..., 2) and covariances S (..., 2, 2)."""
    Si, det = inv2(S)
    maha = np.einsum("...i,...ij,...j->...", nu, Si, nu)
    return -0.5 * maha - 0.5 * np.log((2.0 * np.pi) ** 2 * det)


def quad(H: np.ndarray, P: np.ndarray) -> np.ndarray:
    """H P H^T over batches."""
    return H @ P @ np.swapaxes(H, -1, -2)
