"""What slamcore reads from the user's disk: regular files and folders only (issue 27, rule 7).

A FIFO, a character or block device or a socket given as a dataset, a log, a config or a TUM file would block a
reader forever (a FIFO nobody writes to), or stream without end (`/dev/zero`, `/dev/urandom`). Every reader opens
its input through `input_path` (a path it stats) or `open_input` (a file it opens: the kind is checked on the open
descriptor, which was opened without blocking, so a FIFO swapped in after the check cannot hang it either). Either
refuses anything else in one line (ConfigError, exit 2) naming the path, what it is and what was expected.
"""

from __future__ import annotations

import io
import os
import stat
from pathlib import Path
from typing import IO, Literal

from slamcore.errors import ConfigError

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


def _check_mode(p: Path, mode: int, kind: Kind, what: str) -> None:
    if stat.S_ISREG(mode) and kind in ("file", "any") or stat.S_ISDIR(mode) and kind in ("folder", "any"):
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
        mode = p.stat().st_mode
    except FileNotFoundError:
        raise ConfigError(f"{p}: missing; {missing or f'check the path of {what}'}") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read ({exc.strerror}); check the path of {what}") from None
    _check_mode(p, mode, kind, what)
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
        raise ConfigError(f"{p}: missing; {missing or f'check the path of {what}'}") from None
    except IsADirectoryError:
        raise ConfigError(f"{p}: a folder, but {what} must be a regular file; give the path of one") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read ({exc.strerror}); check the path of {what}") from None
    try:
        _check_mode(p, os.fstat(fd).st_mode, "file", what)
        os.set_blocking(fd, True)
        raw = io.FileIO(fd, "rb", closefd=True)
    except BaseException:
        os.close(fd)
        raise
    buffered = io.BufferedReader(raw)
    return buffered if mode == "rb" else io.TextIOWrapper(buffered, errors=errors)


__all__ = ["input_path", "open_input"]
