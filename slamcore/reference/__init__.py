"""The reference backend: float64 numpy kernels, one module per block. Other backends port these; a backend that
runs them on its own shards of the particles (plugins/cpu_mp) calls them through `kernel`."""

from __future__ import annotations

from slamcore.reference.backend import kernel

__all__ = ["ancestors", "kernel"]


def ancestors(scheme: str, w, u):
    """FB5's ancestor indices of normalised weights `w` with the uniforms `u` (slamcore.reference.resample)."""
    from slamcore.reference.resample import ancestors as _ancestors

    return _ancestors(scheme, w, u)
