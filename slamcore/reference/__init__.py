"""The reference backend: float64 numpy kernels, one module per block. Other backends port these; a backend that
runs them on its own shards of the particles (plugins/cpu_mp) calls them through `kernel`."""

from __future__ import annotations

from collections.abc import Callable


def kernel(spec, block: str) -> Callable:
    """The reference's function for `block` under this run's measurement model: `f(spec, state, inputs) -> dict`,
    on every particle of `state` (a whole set or a `ParticleSet.view` shard). FB5 needs the whole set."""
    from slamcore.models import RangeBearing
    from slamcore.reference.backend import GENERIC, KERNELS

    return (KERNELS if isinstance(spec.measurement, RangeBearing) else GENERIC)[block]


def ancestors(scheme: str, w, u):
    """FB5's ancestor indices of normalised weights `w` with the uniforms `u` (slamcore.reference.resample)."""
    from slamcore.reference.resample import ancestors as _ancestors

    return _ancestors(scheme, w, u)
