"""Argument types the commands share: each turns a word of the command line into a value, or says in one line what
it expected (argparse then exits 2 with that line)."""

from __future__ import annotations

import argparse


def positive_int(text: str) -> int:
    """An integer above 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """A finite number above 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (value > 0 and value < float("inf")):  # NaN fails both
        raise argparse.ArgumentTypeError(f"expected a positive, finite number, got {text!r}")
    return value


def csv_ints(text: str) -> list[int]:
    """Comma-separated integers above 0 (`16,256,1024`)."""
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values or min(values) <= 0:
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return values


def point(text: str) -> tuple[float, float]:
    """`X,Y` in metres, both finite."""
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y in metres, got {text!r}") from None
    if not (abs(x) < 1e9 and abs(y) < 1e9):  # NaN fails too: a NaN point would make every figure NaN
        raise argparse.ArgumentTypeError(f"expected finite X,Y in metres, got {text!r}")
    return x, y



def csv_list(text: str) -> list[str]:
    """Comma-separated words (`numpy,opencl`), blanks left out."""
    return [v.strip() for v in text.split(",") if v.strip()]


__all__ = ["csv_ints", "csv_list", "point", "positive_float", "positive_int"]
