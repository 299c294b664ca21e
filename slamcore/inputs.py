"""What slamcore reads from the user's disk: regular files and folders only (issue 27, rule 7).

A FIFO, a character or block device or a socket given as a dataset, a log, a config or a TUM file would block a
reader forever (a FIFO nobody writes to), or stream without end (`/dev/zero`, `/dev/urandom`). Every reader opens
its input through `input_path` (a path it stats) or `open_input` (a file it opens: the kind is checked on the open
descriptor, which was opened without blocking, so a FIFO swapped in after the check cannot hang it either). Either
refuses anything else in one line (ConfigError, exit 2) naming the path, what it is and what was expected.
`/dev/null` is taken as the empty file it reads as (`slamcore run /dev/null` runs the defaults).
"""

from __future__ import annotations

import io
import os
import stat
from pathlib import Path
from typing import IO, Literal

import numpy as np

from slamcore.errors import ConfigError, warn_once

Kind = Literal["file", "folder", "any"]


def _what(mode: int) -> str:
    """The kind of a non-regular file, in words."""
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def _is_dev_null(st: os.stat_result) -> bool:
    """Whether `st` is /dev/null: the empty file of every Unix (`slamcore run /dev/null` is the defaults)."""
    try:
        null = os.stat(os.devnull)
    except OSError:
        return False
    return stat.S_ISCHR(st.st_mode) and st.st_rdev == null.st_rdev


def _check_mode(p: Path, st: os.stat_result, kind: Kind, what: str) -> None:
    mode = st.st_mode
    if stat.S_ISREG(mode) and kind in ("file", "any") or stat.S_ISDIR(mode) and kind in ("folder", "any"):
        return
    if kind in ("file", "any") and _is_dev_null(st):  # reads as an empty file: never blocks, never streams
        return
    expected = {"file": "a regular file", "folder": "a folder", "any": "a regular file or a folder"}[kind]
    found = "a folder" if stat.S_ISDIR(mode) else "a regular file" if stat.S_ISREG(mode) else _what(mode)
    raise ConfigError(f"{p}: {found}, but {what} must be {expected}; give the path of one")


def input_path(path: str | Path, what: str = "an input", kind: Kind = "any", missing: str | None = None) -> Path:
    """`path` as a Path once it is a regular file (kind "file"), a folder ("folder") or either ("any"), symbolic
    links followed; one line (ConfigError) for anything else: a FIFO, a device, a socket, a missing path (with the
    hint `missing` when given) or one that cannot be examined."""
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise ConfigError(f"{p}: missing; {missing}" if missing else
                          f"{p}: cannot read (No such file or directory); check the path of {what}") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read ({exc.strerror}); check the path of {what}") from None
    _check_mode(p, st, kind, what)
    return p


def open_input(path: str | Path, what: str = "an input", mode: Literal["rb", "r"] = "rb",
               missing: str | None = None, errors: str | None = None) -> IO:
    """A regular file opened for reading (binary, or text with `errors`); one line (ConfigError) for a FIFO, a
    device, a socket, a folder, or a file that is missing or cannot be opened. The file is opened with O_NONBLOCK
    and its kind taken from the open descriptor, so a FIFO cannot block the open."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise ConfigError(f"{p}: missing; {missing}" if missing else
                          f"{p}: cannot read (No such file or directory); check the path of {what}") from None
    except IsADirectoryError:
        raise ConfigError(f"{p}: a folder, but {what} must be a regular file; give the path of one") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read ({exc.strerror}); check the path of {what}") from None
    try:
        _check_mode(p, os.fstat(fd), "file", what)
        os.set_blocking(fd, True)
        raw = io.FileIO(fd, "rb", closefd=True)
    except BaseException:
        os.close(fd)
        raise
    buffered = io.BufferedReader(raw)
    return buffered if mode == "rb" else io.TextIOWrapper(buffered, errors=errors)


__all__ = ["input_path", "open_input"]


# --- what a reader read: checked in one place (issue 27, rule 4) ---------------------------------------------------
#: when more than this share of a stream's records repeat the time before them, its times are too coarse to use
QUANTISED_SHARE = 0.5


def dropped(where: str, count: int, total: int, what: str, why: str) -> None:
    """Say once (a `slamcore: warning:` line) that a reader left `count` of `total` records out, and why."""
    if count:
        warn_once(f"{where}: dropped {count} of {total} {what} ({why})")


def ordered_times(t: np.ndarray, where: str, what: str = "records", *, sort: bool = False,
                  repeats: Literal["keep", "drop"] = "drop") -> np.ndarray:
    """The indices of the records to read, in time order, from their times `t`:

    - a time that is NaN or infinite is refused (one line naming the record);
    - a time before the one above it is refused (the file is to be sorted), or with `sort` (a format whose logs
      are known to carry stamps a little out of order) the records are put in time order, said once with a count;
    - with `repeats="drop"` (a stream of states or readings held until the next: odometry, scans, fixes, frames),
      a record whose time equals the next one's is dropped, the last of a time kept (it is the one in force), said
      once with a count; when more than QUANTISED_SHARE of the records repeat a time, the file's times are too
      coarse to time the steps (a log that printed them with too few digits) and it is refused in one line.
      `repeats="keep"` is for events several of which may share a time (the sightings of one camera frame).
    """
    t = np.asarray(t, float)
    bad = np.nonzero(~np.isfinite(t))[0]
    if bad.size:
        raise ConfigError(f"{where}: record {bad[0] + 1} of its {what} has a NaN or infinite time; fix or "
                          "remove it")
    order = np.arange(len(t))
    back = np.nonzero(np.diff(t) < 0)[0]
    if back.size and not sort:
        i = int(back[0]) + 1
        raise ConfigError(f"{where}: time goes backwards at record {i + 1} of its {what} ({float(t[i])!r} after "
                          f"{float(t[i - 1])!r}); sort the file by time")
    if back.size:
        order = np.argsort(t, kind="stable")
        warn_once(f"{where}: sorted its {what} by time ({back.size} of {len(t)} have a stamp before the one above)")
    if repeats == "drop" and len(t) > 1:
        ts = t[order]
        last = np.ones(len(ts), bool)
        last[:-1] = ts[1:] != ts[:-1]
        n = len(ts) - int(last.sum())
        if n > QUANTISED_SHARE * len(ts):
            distinct = np.unique(ts)
            step = float(np.min(np.diff(distinct))) if len(distinct) > 1 else 0.0
            raise ConfigError(f"{where}: {n} of {len(ts)} {what} share their time with the next one: the file's "
                              f"times are too coarse (only {len(distinct)} distinct"
                              f"{f', {step:g} s apart or more' if step else ''}) to time the steps; use a log "
                              "written with full-precision times")
        dropped(where, n, len(ts), what, "their time repeats in the next one, which is kept")
        order = order[last]
    return order


def valid_ranges(ranges: np.ndarray, where: str, what: str = "detections") -> np.ndarray:
    """A mask of the ranges a reader keeps: finite and not negative (a negative range measures nothing); the
    others are left out, said once with a count. For a scan's beams the caller makes them no return."""
    r = np.asarray(ranges, float)
    ok = np.isfinite(r) & (r >= 0) | (r == np.inf)
    dropped(where, int(r.size - ok.sum()), int(r.size), what, "a negative or NaN range")
    return ok


def integer_ids(values: np.ndarray, where: str, what: str = "ids") -> np.ndarray:
    """`values` as int64 ids; one line when one is not a whole number (a column of another meaning, or a damaged
    file: truncating 5.5 to 5 would pin an observation to the wrong landmark)."""
    v = np.asarray(values, float)
    bad = np.nonzero(~np.isfinite(v) | (v != np.round(v)) | (np.abs(v) > 2**53))[0]
    if bad.size:
        raise ConfigError(f"{where}: {what} must be whole numbers, data row {bad[0] + 1} has {float(v[bad[0]])!r}; fix "
                          "the file")
    return v.astype(np.int64)


def unique_keys(keys: np.ndarray, where: str, what: str = "ids") -> None:
    """One line when a key of a table that maps each key once (a barcode, a landmark's subject) is listed twice:
    which of its rows holds would be a guess."""
    k = np.asarray(keys)
    values, counts = np.unique(k, return_counts=True)
    if np.any(counts > 1):
        twice = values[counts > 1]
        raise ConfigError(f"{where}: {what} {twice[0]} is listed {counts[counts > 1][0]} times"
                          f"{f' ({len(twice)} {what} repeat)' if len(twice) > 1 else ''}; keep one row each")


__all__ += ["QUANTISED_SHARE", "dropped", "integer_ids", "ordered_times", "unique_keys", "valid_ranges"]
