"""Counter-based random numbers: Philox4x32-10, identical on every backend.

Counter layout (four uint32 words): (particle, draw, block, step); key: the 64-bit seed as two words.
Only uint32 multiplies, xors and adds are used, so OpenCL C and GLSL reproduce every word bit for bit.
"""

from __future__ import annotations

import numpy as np

PHILOX_M0 = np.uint64(0xD2511F53)
PHILOX_M1 = np.uint64(0xCD9E8D57)
PHILOX_W0 = 0x9E3779B9
PHILOX_W1 = 0xBB67AE85
_MASK32 = np.uint64(0xFFFFFFFF)
_SHIFT32 = np.uint64(32)

# Block numbers in the counter's third word.
BLOCK_IDS = {"FB1": 1, "FB2": 2, "FB3": 3, "FB4": 4, "FB5": 5}


def philox4x32_10(counter: np.ndarray, key: tuple[int, int]) -> np.ndarray:
    """Philox4x32-10 of each row of `counter` ((N, 4) uint32) under `key`; returns (N, 4) uint32."""
    c = np.asarray(counter, dtype=np.uint32).astype(np.uint64)
    c0, c1, c2, c3 = c[:, 0], c[:, 1], c[:, 2], c[:, 3]
    k0, k1 = int(key[0]) & 0xFFFFFFFF, int(key[1]) & 0xFFFFFFFF
    for r in range(10):
        if r:
            k0 = (k0 + PHILOX_W0) & 0xFFFFFFFF
            k1 = (k1 + PHILOX_W1) & 0xFFFFFFFF
        p0 = PHILOX_M0 * c0
        p1 = PHILOX_M1 * c2
        c0, c1, c2, c3 = (
            (p1 >> _SHIFT32) ^ c1 ^ np.uint64(k0),
            p1 & _MASK32,
            (p0 >> _SHIFT32) ^ c3 ^ np.uint64(k1),
            p0 & _MASK32,
        )
    return np.stack([c0, c1, c2, c3], axis=1).astype(np.uint32)


def seed_key(seed: int) -> tuple[int, int]:
    """The Philox key of a 64-bit seed."""
    seed = int(seed) & 0xFFFFFFFFFFFFFFFF
    return seed & 0xFFFFFFFF, seed >> 32


def words(seed: int, step: int, block: str, particles: np.ndarray, draw: np.ndarray | int = 0) -> np.ndarray:
    """The 4 random words of each (particle, draw) at this step and block: shape (N, 4) uint32."""
    p = np.asarray(particles, dtype=np.uint32).ravel()
    d = np.broadcast_to(np.asarray(draw, dtype=np.uint32), p.shape)
    counter = np.empty((p.size, 4), np.uint32)
    counter[:, 0] = p
    counter[:, 1] = d
    counter[:, 2] = BLOCK_IDS[block]
    counter[:, 3] = np.uint32(step & 0xFFFFFFFF)
    return philox4x32_10(counter, seed_key(seed))


def to_uniform(w: np.ndarray) -> np.ndarray:
    """((w >> 9) + 0.5) * 2^-23: exact in float32, strictly inside (0, 1)."""
    return ((w >> np.uint32(9)).astype(np.float64) + 0.5) * 2.0**-23


def box_muller(u: np.ndarray) -> np.ndarray:
    """Four standard normals from four uniforms: Box-Muller on (u0, u1) and (u2, u3)."""
    r01 = np.sqrt(-2.0 * np.log(u[:, 0]))
    r23 = np.sqrt(-2.0 * np.log(u[:, 2]))
    a01 = 2.0 * np.pi * u[:, 1]
    a23 = 2.0 * np.pi * u[:, 3]
    return np.stack([r01 * np.cos(a01), r01 * np.sin(a01), r23 * np.cos(a23), r23 * np.sin(a23)], axis=1)


def uniforms(seed: int, step: int, block: str, particles: np.ndarray, draw: np.ndarray | int = 0) -> np.ndarray:
    """(N, 4) uniforms in (0, 1)."""
    return to_uniform(words(seed, step, block, particles, draw))


def normals(seed: int, step: int, block: str, particles: np.ndarray, draw: np.ndarray | int = 0) -> np.ndarray:
    """(N, 4) standard normals."""
    return box_muller(uniforms(seed, step, block, particles, draw))
