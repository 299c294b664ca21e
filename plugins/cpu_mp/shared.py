"""Arrays in shared memory that the parent and its workers map without copying (multiprocessing.shared_memory)."""

from __future__ import annotations

from dataclasses import dataclass
from multiprocessing import shared_memory

import numpy as np

from slamcore.signals import start_resource_tracker


@dataclass(frozen=True)
class Spec:
    """Where an array lives: its shared-memory block, shape and dtype (what a worker needs to map it)."""

    block: str
    shape: tuple[int, ...]
    dtype: str


def create(shape: tuple[int, ...], dtype: np.dtype) -> tuple[shared_memory.SharedMemory, np.ndarray, Spec]:
    """A new zeroed shared block holding an array of `shape`, the parent's view of it, and its Spec. The block is
    registered with multiprocessing's resource tracker, started here safe from a SIGHUP to the process group
    (`slamcore.signals.start_resource_tracker`)."""
    start_resource_tracker()
    dtype = np.dtype(dtype)
    nbytes = max(int(np.prod(shape)) * dtype.itemsize, 1)
    shm = shared_memory.SharedMemory(create=True, size=nbytes)
    a = np.ndarray(shape, dtype, buffer=shm.buf)
    a.fill(0)
    return shm, a, Spec(shm.name, tuple(shape), dtype.str)


def attach(spec: Spec, cache: dict[str, shared_memory.SharedMemory]) -> np.ndarray:
    """A worker's view of a shared array (the block is mapped once and kept in `cache`)."""
    if spec.block not in cache:
        # a spawned worker shares the parent's resource tracker, so mapping registers nothing new; the parent owns
        # the block and unlinks it
        cache[spec.block] = shared_memory.SharedMemory(name=spec.block)
    return np.ndarray(spec.shape, np.dtype(spec.dtype), buffer=cache[spec.block].buf)
