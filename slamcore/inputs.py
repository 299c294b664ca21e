"""What slamcore reads from the user's disk: regular files and folders only (issue 27, rule 7).

A FIFO, a character or block device or a socket given as a dataset, a log, a config or a TUM file would block a
reader forever (a FIFO nobody writes to), or stream without end (`/dev/zero`, `/dev/urandom`). Every reader opens
its input through `input_path` (a path it stats) or `open_input` (a file it opens: the kind is checked on the open
descriptor, which was opened without blocking, so a FIFO swapped in after the check cannot hang it either). Either
refuses anything else in one line (ConfigError, exit 2) naming the path, what it is and what was expected.
`/dev/null` is taken as the empty file it reads as (`slamcore run /dev/null` runs the defaults).
"""

from __future__ import annotations

import bz2
import contextlib
import gzip
import io
import os
import stat
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Literal

import numpy as np

from slamcore import memory
from slamcore.errors import ConfigError, warn_once
from slamcore.units import size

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


def is_dev_null(path: str | Path) -> bool:
    """Whether `path` is /dev/null (under any name)."""
    try:
        return _is_dev_null(os.stat(path))
    except OSError:
        return False


def _check_mode(p: Path, st: os.stat_result, kind: Kind, what: str) -> None:
    mode = st.st_mode
    if stat.S_ISREG(mode) and kind in ("file", "any") or stat.S_ISDIR(mode) and kind in ("folder", "any"):
        return
    if kind in ("file", "any") and _is_dev_null(st):  # reads as an empty file: never blocks, never streams
        return
    expected = {"file": "a regular file", "folder": "a folder", "any": "a regular file or a folder"}[kind]
    found = "a folder" if stat.S_ISDIR(mode) else "a regular file" if stat.S_ISREG(mode) else _what(mode)
    if stat.S_ISDIR(mode) and (p / "run.mcap").is_file():  # a run's folder where its log was meant
        found += f" (a run's: its log is {p / 'run.mcap'})"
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


# --- text: plain, .gz or .bz2, bounded (issue 27, rules 4 and 7) ---------------------------------------------------
#: the longest line a text reader takes (as configs: slamcore.yaml_strict), in characters
MAX_LINE = 2**20
#: a text file may hold at most this share of the memory the process may use (`slamcore.memory.memory_limit`):
#: numbers read as float64 take up to 4 times their text ("1 " is 2 bytes, 8 as a float), and a reader keeps a
#: copy or two (sorted, cut to the run's window)
MEMORY_SHARE = 16
_COMPRESSED = {".gz": (b"\x1f\x8b", "gzip"), ".bz2": (b"BZh", "bzip2")}


def _text_budget() -> tuple[int, int, str] | None:
    """The characters a text file may hold here, the memory that sets it and what limits that memory; None where
    the memory is not known."""
    limit = memory.memory_limit()
    return None if limit is None else (max(limit[0] // MEMORY_SHARE, MAX_LINE), limit[0], limit[1])


class TextInput:
    """A text file as every reader of one takes it: the one place where what a text reader reads is bounded and
    where a damaged compressed file becomes one line. Open it with `open_text`; iterate it for its lines (or take
    `tokens()` for a format of whitespace-separated values that is not cut into lines).

    - **Plain, .gz or .bz2**, by the name's suffix, from a regular file (`open_input`: not a FIFO or a device). A
      .gz or .bz2 that is not of its kind, is cut short (a download or a `head -c` that stopped early; its end
      marker or its CRC missing) or is damaged (a bad CRC, a corrupt block) is one line, `FILE: cannot be read
      past line N (...); the compressed file is cut short or damaged: fetch it again`, never a shorter log read
      silently. Any other error of the read (EIO) is one line naming the file and the line too.
    - **A line is at most `MAX_LINE` characters** (1 Mi), read with a limit, so one line of gigabytes (a .gz
      inflating to one 3 GB line, a table that is one 1.6 GB line) is refused once the limit is passed, never
      held in memory. A value of `tokens()` is bounded the same way.
    - **A file is at most 1/`MEMORY_SHARE` of the memory** the process may use (MemAvailable, RLIMIT_AS, cgroups:
      `slamcore.memory.memory_limit`), in characters read, inflated: a table loaded whole (np.loadtxt) or a log
      kept in memory cannot take the machine's memory; beyond it, one line naming the file, the line and the limit.

    Each refusal is a ConfigError (exit 2). A byte that is not UTF-8 is replaced (`errors="replace"`, the
    default), or raises UnicodeDecodeError for the caller to name (`errors="strict"`)."""

    def __init__(self, path: str | Path, what: str, missing: str | None = None, errors: str = "replace"):
        self.path, self.what = Path(path), what
        self.lineno = 0  # lines read so far: the number of the last line returned
        self.chars = 0  # characters read so far
        self._budget: tuple[int, int, str] | None = None
        self._refused = False  # the file was refused here (its line said): nothing to look for when it closes
        self._raw = open_input(self.path, what, missing=missing)
        try:
            kind = _COMPRESSED.get(self.path.suffix)
            stream: IO[bytes] = self._raw
            if kind is not None:
                magic, name = kind
                head = self._raw.peek(len(magic))[:len(magic)]
                if head != magic:
                    raise ConfigError(f"{self.path}: {'empty' if not head else f'not {name} data'}, though its "
                                      f"name ends in {self.path.suffix}; the compressed file is cut short or "
                                      "damaged: fetch it again (or give it the name of what it holds)")
                stream = gzip.GzipFile(fileobj=self._raw) if name == "gzip" else bz2.BZ2File(self._raw)
            self.compressed = kind is not None
            self._text = io.TextIOWrapper(stream, errors=errors)
            self._budget = _text_budget()
            if not self.compressed:  # a plain file's size is known: refused before a line is read
                n = os.fstat(self._raw.fileno()).st_size
                self._within_budget(n, f"{size(n)} of text")
        except BaseException:
            self._raw.close()
            raise

    def __enter__(self) -> TextInput:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: object) -> None:
        """Closes the file. When the reader failed on what it read (a malformed line, a ValueError of numpy) in a
        compressed file, the rest of the file is inflated first (within the budget): a damaged file decodes into
        garbage before its CRC is met, so the damage, not the garbage, is the line."""
        try:
            if exc is not None and isinstance(exc, Exception) and self.compressed and not self._refused:
                damage = self._rest_damaged()
                if damage is not None:
                    said = str(exc).removeprefix(f"{self.path}").lstrip(":, ")
                    raise ConfigError(f"{self.path}: {damage}, found after line {self.lineno} did not read "
                                      f"({said}); the compressed file is cut short or damaged: fetch it again") \
                        from None
        finally:
            self.close()

    def _rest_damaged(self) -> str | None:
        """What is wrong with the rest of the compressed stream (read without decoding), or None if it is whole
        (or passes the budget first)."""
        raw, left = self._text.buffer, (self._budget[0] if self._budget else 2**62) - self.chars
        try:
            while left > 0 and (block := raw.read(2**20)):
                left -= len(block)
        except (EOFError, OSError, zlib.error) as exc:
            return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        return None

    def close(self) -> None:
        with contextlib.suppress(OSError, EOFError, zlib.error):  # a damaged stream may fail again: said already
            self._text.close()
        self._raw.close()

    def _damaged(self, exc: BaseException) -> ConfigError:
        self._refused = True
        why = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        if self.compressed:
            return ConfigError(f"{self.path}: cannot be read past line {self.lineno} ({why}); the compressed file "
                               "is cut short or damaged: fetch it again")
        return ConfigError(f"{self.path}: cannot be read past line {self.lineno} ({why}); check the file and the "
                           "disk")

    def _within_budget(self, chars: int, amount: str) -> None:
        """One line (ConfigError) when `chars` characters of this file pass the budget; `amount` says them."""
        if self._budget is not None and chars > self._budget[0]:
            self._refused = True
            most, memory, what = self._budget
            raise ConfigError(f"{self.path}: {amount} is more than the {size(most)} {self.what} may take here "
                              f"(1/{MEMORY_SHARE} of the {size(memory)} this process can have, set by {what}); "
                              "give a smaller file or free memory")

    def _count(self, n: int) -> None:
        self.chars += n
        self._within_budget(self.chars, f"the text{' inflated' if self.compressed else ''} up to line {self.lineno}")

    def readline(self) -> str:
        """The next line ('' at the end), at most MAX_LINE characters; one line (ConfigError) for a longer one or
        a damaged file."""
        try:
            line = self._text.readline(MAX_LINE + 1)
        except UnicodeDecodeError:
            raise
        except (EOFError, OSError, zlib.error) as exc:  # a cut or damaged .gz/.bz2; EIO
            raise self._damaged(exc) from None
        if line:
            self.lineno += 1
            self._count(len(line))
            if len(line) > MAX_LINE:
                self._refused = True
                raise ConfigError(f"{self.path}: line {self.lineno} is longer than {MAX_LINE} characters "
                                  f"(1 MiB), longer than any line of {self.what}; is it the right file?")
        return line

    def __iter__(self) -> Iterator[str]:
        while line := self.readline():
            yield line

    def tokens(self, chunk: int = MAX_LINE) -> Iterator[list[str]]:
        """The file's whitespace-separated values, a list of them for each `chunk` characters read (line breaks
        are whitespace too: a format such as Victoria Park's LASER.txt, one 15 MB line). A value longer than
        MAX_LINE is refused like a line; the budget and the damaged file are as for lines."""
        carry = ""
        while True:
            try:
                text = self._text.read(chunk)
            except UnicodeDecodeError:
                raise
            except (EOFError, OSError, zlib.error) as exc:
                raise self._damaged(exc) from None
            self.lineno += text.count("\n")
            self._count(len(text))
            if not text:
                break
            text = carry + text
            parts = text.split()
            carry = parts.pop() if parts and not text[-1].isspace() else ""
            if len(carry) > MAX_LINE:
                self._refused = True
                raise ConfigError(f"{self.path}: a value of more than {MAX_LINE} characters near line "
                                  f"{self.lineno + 1}; is it {self.what}?")
            if parts:
                yield parts
        if carry:
            yield [carry]


def open_text(path: str | Path, what: str = "a text file", missing: str | None = None,
              errors: str = "replace") -> TextInput:
    """`path` opened as text through its bounds (`TextInput`): plain, .gz or .bz2; lines of at most MAX_LINE
    characters; at most 1/MEMORY_SHARE of the memory; a damaged or cut compressed file in one line. Every text
    reader of slamcore opens its file here (CARMEN logs, UTIAS, vehicle, Victoria Park and KITTI tables, KITTI's
    calib.txt, TUM and relations files)."""
    return TextInput(path, what, missing, errors)


__all__ += ["MAX_LINE", "MEMORY_SHARE", "TextInput", "open_text"]


# --- what a reader read: checked in one place (issue 27, rule 4) ---------------------------------------------------
#: when more than this share of a stream's records repeat the time before them, its times are too coarse to use
QUANTISED_SHARE = 0.5


def dropped(where: str, count: int, total: int, what: str, why: str) -> None:
    """Say once (a `slamcore: warning:` line) that a reader left `count` of `total` records out, and why."""
    if count:
        warn_once(f"{where}: dropped {count} of {total} {what} ({why})")


def ordered_times(t: np.ndarray, where: str, what: str = "records", *, sort: float | None = None,
                  repeats: Literal["keep", "drop"] = "drop", lines: np.ndarray | None = None) -> np.ndarray:
    """The indices of the records to read, in time order, from their times `t`:

    - a time that is NaN or infinite is refused (one line naming the record);
    - a time before the one above it is refused (the file is to be sorted). With `sort` (a format whose logs are
      known to carry stamps a little out of order: seconds), a record stamped at most `sort` before the latest
      time above it is put in time order, said once with a count; one stamped further back (a clock reset, an
      edited line, a stamp far ahead that the records after it then fall behind) is refused in one line naming
      both records, since sorting it would move it among records of another time;
    - with `repeats="drop"` (a stream of states or readings held until the next: odometry, scans, fixes, frames),
      a record whose time equals the next one's is dropped, the last of a time kept (it is the one in force), said
      once with a count; when more than QUANTISED_SHARE of the records repeat a time, the file's times are too
      coarse to time the steps (a log that printed them with too few digits) and it is refused in one line.
      `repeats="keep"` is for events several of which may share a time (the sightings of one camera frame).

    `lines`, where given, are the records' line numbers in the file, which the lines then name instead of the
    records' numbers.
    """
    t = np.asarray(t, float)
    bad = np.nonzero(~np.isfinite(t))[0]
    if bad.size:
        raise ConfigError(f"{where}: record {bad[0] + 1} of its {what} has a NaN or infinite time; fix or "
                          "remove it")
    def name(i: int) -> str:
        return f"line {int(lines[i])}" if lines is not None else f"record {i + 1} of its {what}"

    order = np.arange(len(t))
    back = np.nonzero(np.diff(t) < 0)[0]
    if back.size and sort is None:
        i = int(back[0]) + 1
        raise ConfigError(f"{where}: time goes backwards at {name(i)} ({float(t[i])!r} after "
                          f"{float(t[i - 1])!r}); sort the file by time")
    if back.size:
        latest = np.maximum.accumulate(t)
        far = np.nonzero(t[1:] < latest[:-1] - sort)[0]
        if far.size:
            i = int(far[0]) + 1
            j = int(np.argmax(t[:i]))  # the latest record above it
            raise ConfigError(f"{where}: {name(i)} is stamped {float(t[j] - t[i]):g} s before {name(j)} above it "
                              f"({float(t[i])!r} after {float(t[j])!r}), more than the {sort:g} s of jitter "
                              "that is sorted; fix the stamp or sort the file by time")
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


def read_grey_image(path: str | Path, what: str = "an image"):
    """An image file as a grey (H, W) uint8 array, or one line (ConfigError, exit 2) naming the file: the one
    reader of image files (KITTI's frames, any source's). OpenCV's refusals (`cv2.error`: a header declaring more
    pixels than CV_IO_MAX_IMAGE_PIXELS, a damaged file) and its silent None (not an image) are both a dataset
    file that cannot be read, never a plugin's failure."""
    import cv2

    p = input_path(path, what, kind="file")
    try:
        image = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
    except cv2.error as exc:
        cause = " ".join(str(exc).split()).split("error: ", 1)[-1][:200]  # without OpenCV's source path
        raise ConfigError(f"{p}: not a readable image ({cause}); replace the file or leave it out") from None
    if image is None:
        raise ConfigError(f"{p}: not a readable image; replace the file or leave it out")
    return image


__all__ += ["read_grey_image"]
