"""Quantities as people read them in slamcore's one-line messages."""

from __future__ import annotations


def size(n: float) -> str:
    """Bytes: 812 B, 3.4 kB, 1.55 GB (powers of 1000)."""
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if abs(n) < 1000:
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.3g} {unit}"
        n /= 1000
    return f"{n:,.0f} PB"


__all__ = ["size"]
