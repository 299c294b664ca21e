"""Where slamcore writes: nothing it did not create is ever replaced, truncated or followed (issue 27, rule 1).

**Folders.** A run with `--out runs/a` writes into `runs/a.partial/`, which it holds locked (a second run into the
same `--out` stops at once with one line naming the first's pid), and renames it to `runs/a` when it ends: at the end
of its steps, after a failure or Ctrl-C alike. A folder is a run's only if slamcore marked it: every run folder
holds `.slamcore-run` (`RUN_MARK`: the run's id, pid, time and version), written when the folder is created.

**The mark is a manifest.** The mark lists what slamcore wrote into the folder (`files`: every entry's path relative
to the folder, folders ending in `/`). The run's mark gets its list when the run ends, just before its folder is
renamed into place (`OutputFolder.commit`), and every single file slamcore writes later into a marked folder
(`output_file`: a sweep's `job.json`, `plot`'s figures, a sweep's tables) is added to it. The one rule, in
`_foreign`, which every door goes through (`OutputFolder` for `run`, `replay` and a sweep's jobs, `claim_folder`,
`in_marked`): **a folder is replaced only if every entry in it is in its mark's list (the mark itself aside)**, and a
file in a marked folder is replaced only if it is listed. So a user's `notes.md` or `analysis/` put into a run's
folder, or a mark copied into a folder of the user's (its list names another run's files), makes the folder a
user's: it is refused in one line naming the entry, never replaced. A folder without a mark (a `config.yaml` or
`summary.json` is no mark) is refused the same way, so `--out .` or `--out ~/data` never replaces a user's files.
A sweep's folder is marked `.slamcore-sweep` (`SWEEP_MARK`, `claim_folder`); it is never replaced as a whole, so
files of the user's in it are kept, and each of its tables is replaced only if the mark lists it. A run killed
with SIGKILL or by a power cut leaves `runs/a.partial/`, whose run.mcap holds every complete chunk (`slamcore
recover`); the next run into `runs/a` refuses to start until that folder is moved away, so nothing logged is lost.

**Links.** `--out`, its `.partial` twin, the lock and every output file are opened without following a symbolic
link (O_NOFOLLOW), and new files are created exclusively (O_EXCL): a link, a FIFO or a hard-linked lock there is
refused in one line, never written through.

**Inputs.** No command writes over what it reads (`check_not_input`): an output that is one of the command's
inputs (by resolved path or, through hard links, by `os.path.samefile`), or a folder that holds one, is refused.

**Single files** (`write_output`: `export -o`, `recover -o`, `import -o`, `bench --json/--plot`, `plot -o`, a
sweep's tables): written into a temporary file in the same folder, then renamed over the path (os.replace), so a
file is whole or absent. An existing file there is replaced only if it is a file of the same kind slamcore wrote:
an MCAP whose header names slamcore as its writer, a TUM file whose first line starts with `# slamcore`, a PNG
whose `Software` text names slamcore, `slamcore bench --json` records, or a file listed in the mark of the folder
it lies in; anything else is refused with one line saying to remove it or choose another path.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import secrets
import shutil
import stat
import struct
import time
import uuid
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from slamcore.errors import ConfigError, RunError

LOCK = ".slamcore.lock"
SUFFIX = ".partial"
RUN_MARK = ".slamcore-run"  # a run's folder: written by OutputFolder when it creates the folder
SWEEP_MARK = ".slamcore-sweep"  # a sweep's folder: written by claim_folder
OWN = {LOCK, RUN_MARK}  # what a .partial folder holds before its run writes anything
_NOFOLLOW = os.O_NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK  # NONBLOCK: a FIFO there is refused, never waited on


def _lstat(path: Path) -> os.stat_result | None:
    try:
        return os.lstat(path)
    except FileNotFoundError:
        return None


def is_marked(folder: str | Path, mark: str = RUN_MARK) -> bool:
    """Whether `folder` is a real folder (not a link) holding `mark` as a regular file (not a link): slamcore
    created it."""
    st, inner = _lstat(Path(folder)), _lstat(Path(folder) / mark)
    return (st is not None and stat.S_ISDIR(st.st_mode) and inner is not None and stat.S_ISREG(inner.st_mode))


def open_new(path: str | Path, mode: str = "wb") -> IO:
    """A new file at `path`, created exclusively and never through a link (O_CREAT | O_EXCL | O_NOFOLLOW); a
    ConfigError when something is there already."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    except FileExistsError:
        raise ConfigError(f"{path}: is there already (a file, folder or link slamcore did not create); remove it or "
                          "choose another path") from None
    return os.fdopen(fd, mode)


def _entries(folder: Path, skip: Iterable[str] = ()) -> Iterator[str]:
    """Every entry under `folder`, in sorted order, as a path relative to it (a folder ends in `/` and is followed
    by its own entries); links are listed, never followed. `skip`: names left out at the top level."""
    def walk(at: Path, prefix: str) -> Iterator[str]:
        for e in sorted(os.scandir(at), key=lambda e: e.name):
            if not prefix and e.name in skip:
                continue
            if e.is_dir(follow_symlinks=False):
                yield f"{prefix}{e.name}/"
                yield from walk(Path(e.path), f"{prefix}{e.name}/")
            else:
                yield prefix + e.name

    return walk(folder, "")


def _read_mark(folder: Path, mark: str) -> dict | None:
    """The record in `folder`'s mark (a regular file, read without following a link), else None."""
    if not is_marked(folder, mark):
        return None
    try:
        rec = json.loads(_head(folder / mark, 16 << 20))
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) else None


def manifest(folder: str | Path, mark: str = RUN_MARK) -> frozenset[str] | None:
    """What slamcore wrote into `folder`, as its mark lists it (`_entries`' paths); None when the folder is not
    marked or its mark has no list (an older slamcore's, or not one slamcore wrote)."""
    rec = _read_mark(Path(folder), mark)
    files = None if rec is None else rec.get("files")
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        return None
    return frozenset(files)


def _put_mark(folder: Path, mark: str, rec: dict) -> None:
    """Write `rec` as `folder`'s mark: a new file renamed over the mark (os.replace), never through a link."""
    p = folder / mark
    st = _lstat(p)
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise ConfigError(f"{p}: is not a file slamcore wrote (a link or a folder); remove it and run again")
    tmp = folder / f"{mark}.{secrets.token_hex(4)}{SUFFIX}"
    try:
        with open_new(tmp, "w") as f:
            f.write(json.dumps(rec) + "\n")
        os.replace(tmp, p)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


def write_mark(folder: str | Path, mark: str = RUN_MARK, files: Iterable[str] | None = None) -> None:
    """Mark `folder` as slamcore's with a fresh mark (`mark`: a new id, the pid, time and version), replacing a
    mark already there. Its list (`files`) is what slamcore wrote there: by default every entry there now."""
    from slamcore.version import __version__

    folder = Path(folder)
    listed = sorted(_entries(folder, {mark, LOCK}) if files is None else files)
    _put_mark(folder, mark, {"id": uuid.uuid4().hex, "pid": os.getpid(), "version": __version__,
                             "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "files": listed})


def note_written(path: str | Path) -> None:
    """Add `path` to the list of the mark of the folder it lies in (a run's or a sweep's), when that folder is
    marked: a file slamcore wrote there after the run (a sweep's `job.json`, `plot`'s figures) stays slamcore's,
    so it does not make the folder a user's."""
    p = Path(path)
    for mark in (RUN_MARK, SWEEP_MARK):
        rec = _read_mark(p.parent, mark)
        if rec is not None and isinstance(rec.get("files"), list) and p.name not in rec["files"]:
            rec["files"] = sorted([*rec["files"], p.name])
            _put_mark(p.parent, mark, rec)


def _refuse_link(path: Path, what: str) -> os.stat_result | None:
    st = _lstat(path)
    if st is not None and stat.S_ISLNK(st.st_mode):
        raise ConfigError(f"{path}: is a symbolic link; slamcore never writes through one: {what}")
    return st


def _foreign(folder: Path, mark: str, what: str = "--out", shown: str | Path | None = None) -> str | None:
    """The rule every door that replaces or claims a folder goes through: why slamcore may not take `folder` (one
    line naming the first entry that is not slamcore's), else None. A folder may be taken when it is empty, or
    marked with `mark` and every entry in it (the mark and a lock aside) is in the mark's list: what slamcore
    wrote there (`manifest`). A sweep's folder (`SWEEP_MARK`) is never replaced as a whole, so being marked is
    enough: a user's files in it are kept as they are. `shown`: the folder as the user named it."""
    kind = "sweep" if mark == SWEEP_MARK else "run" if mark == RUN_MARK else "export"
    shown = folder if shown is None else shown
    names = sorted(p.name for p in folder.iterdir())
    if not names:
        return None
    if not is_marked(folder, mark):
        how = ("a run replaces its --out folder as a whole, and only one slamcore marked as a run's, so choose a new "
               "or empty folder" if mark == RUN_MARK and what == "--out" else
               f"slamcore writes only into a folder it created, so choose a new or empty folder for {what}")
        return f"{shown}: holds files that are not a slamcore {kind}'s (such as '{names[0]}'); {how}"
    if mark == SWEEP_MARK:
        return None
    listed = manifest(folder, mark)
    why = (f"its {mark} lists what it wrote" if listed is not None else
           f"its {mark} lists no files: an older slamcore's, or not one slamcore wrote")
    for entry in _entries(folder, {mark, LOCK}):
        if entry not in (listed or ()):
            return (f"{shown}: holds '{entry}', which is not a slamcore {kind}'s: the {kind} there did not write "
                    f"it ({why}); slamcore replaces a folder only when it holds nothing else, so move '{entry}' "
                    f"out of it or choose another {what}")
    return None


def claim_folder(folder: str | Path, mark: str, what: str = "--out") -> Path:
    """A folder slamcore may write into, marked `mark`: new (created), empty or already marked so (`_foreign`'s
    rule); a link, a file or a folder of other files is refused in one line."""
    p = Path(os.path.abspath(folder))
    st = _refuse_link(p, f"choose a real folder for {what}")
    if st is not None and not stat.S_ISDIR(st.st_mode):
        raise ConfigError(f"{folder}: is a file; {what} names a folder")
    if st is not None and (why := _foreign(p, mark, what, folder)) is not None:
        raise ConfigError(why)
    p.mkdir(parents=True, exist_ok=True)
    if not is_marked(p, mark):
        write_mark(p, mark)
    return p


def _real(path: Path) -> Path:
    return Path(os.path.realpath(path))


def check_not_input(output: str | Path, inputs: Iterable[str | Path | None], what: str = "-o",
                    folder: bool = False) -> None:
    """Refuse (ConfigError, one line) an `output` that is one of `inputs`: the same path once links are resolved,
    the same file through a hard link (os.path.samefile) or, when the output is a `folder` it replaces, a folder
    that holds an input. An output file inside an input folder (a dataset's folder: `import KIND DS -o DS/new.mcap`)
    is refused too, whether or not it exists yet; links in either path are resolved first."""
    out = Path(output)
    real_out = _real(out)
    for given in inputs:
        if given is None or not str(given):
            continue
        inp = Path(given)
        real_in = _real(inp)
        same = real_in == real_out
        if not same and out.exists() and inp.exists():
            with contextlib.suppress(OSError):
                same = os.path.samefile(out, inp)
        inside = folder and real_out in real_in.parents
        holds = not folder and inp.is_dir() and real_in in real_out.parents
        if same or inside or holds:
            why = ("is the command's input" if same else f"holds the command's input {given}" if inside
                   else f"lies in the command's input {given}")
            raise ConfigError(f"{output}: {why}; a command never writes over what it reads, so choose another {what}")


@dataclass(frozen=True)
class Kind:
    """A kind of file slamcore writes: its name, and how a file of it written by slamcore is recognised."""

    name: str
    ours: Callable[[Path], bool]


def _head(path: Path, n: int) -> bytes:
    fd = os.open(path, os.O_RDONLY | _NOFOLLOW)
    try:
        return os.read(fd, n)
    finally:
        os.close(fd)


def _mcap_ours(path: Path) -> bool:
    """An MCAP whose header record's library names slamcore (the run's writer, `recover` and `import`)."""
    b = _head(path, 4096)
    if not b.startswith(b"\x89MCAP0\r\n") or len(b) < 21 or b[8] != 0x01:
        return False
    (n,) = struct.unpack_from("<I", b, 17)
    at = 21 + n
    if len(b) < at + 4:
        return False
    (m,) = struct.unpack_from("<I", b, at)
    return b[at + 4:at + 4 + m].startswith(b"slamcore")


def _tum_ours(path: Path) -> bool:
    return _head(path, 256).startswith(TUM_HEADER.encode())


def _png_ours(path: Path) -> bool:
    b = _head(path, 1 << 16)
    return b.startswith(b"\x89PNG\r\n\x1a\n") and b"tEXtSoftware\x00slamcore" in b


def _bench_ours(path: Path) -> bool:
    if os.lstat(path).st_size > 64 << 20:
        return False
    try:
        recs = json.loads(_head(path, 64 << 20))
    except ValueError:
        return False
    return (isinstance(recs, list) and all(isinstance(r, dict) and {"backend", "particles", "block"} <= r.keys()
                                           for r in recs))


TUM_HEADER = "# slamcore"  # the first line of every TUM file `slamcore export` writes starts with it
PNG_SOFTWARE = {"Software": "slamcore"}  # savefig(metadata=...) of every figure written through write_output
MCAP = Kind("a slamcore MCAP", _mcap_ours)
TUM = Kind("a TUM file slamcore exported", _tum_ours)
PNG = Kind("a figure slamcore drew", _png_ours)
BENCH_JSON = Kind("slamcore bench records", _bench_ours)


def in_marked(mark: str) -> Kind:
    """A file its folder's mark `mark` lists (`manifest`): a sweep's tables, a job's `job.json`."""
    return Kind(f"a file slamcore wrote into a folder it marked {mark}",
                lambda p: p.name in (manifest(p.parent, mark) or ()))


def check_output_file(path: str | Path, kind: Kind, inputs: Iterable[str | Path | None] = (),
                      what: str = "-o") -> None:
    """Refuse, in one line, writing `path` unless it is new or an existing file of `kind` that slamcore wrote; a
    link, a folder or another special file is always refused, and so is one of the command's `inputs`."""
    p = Path(path)
    check_not_input(p, inputs, what)
    st = _refuse_link(p, f"remove the link or choose another {what}")
    if st is None:
        if not p.parent.is_dir():
            raise ConfigError(f"{path}: its folder {p.parent} does not exist; create it or choose another {what}")
        return
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(f"{path}: is {'a folder' if stat.S_ISDIR(st.st_mode) else 'not a regular file'}; "
                          f"{what} names a file slamcore writes; choose another path")
    try:
        ours = kind.ours(p)
    except OSError:
        ours = False
    if not ours:
        raise ConfigError(f"{path}: exists and is not {kind.name}, so slamcore does not replace it; remove it or "
                          f"choose another {what}")


@contextlib.contextmanager
def output_file(path: str | Path, kind: Kind, inputs: Iterable[str | Path | None] = (),
                what: str = "-o") -> Iterator[Path]:
    """The one way slamcore writes a single output file: checked by `check_output_file`, then the caller writes
    the temporary path this yields (create it with `open_new`), which replaces `path` (os.replace) when the
    block ends without an error, and is removed when it does not."""
    p = Path(path)
    inputs = list(inputs)
    check_output_file(p, kind, inputs, what)
    tmp = p.with_name(f".{p.name}.{secrets.token_hex(4)}{SUFFIX}")
    try:
        yield tmp
        check_output_file(p, kind, inputs, what)  # (again: nothing put there while it was written is replaced)
        os.replace(tmp, p)
        note_written(p)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


def write_output(path: str | Path, kind: Kind, data: bytes | str | Callable[[IO[bytes]], None],
                 inputs: Iterable[str | Path | None] = (), what: str = "-o") -> None:
    """Write `data` (bytes, text, or a function writing to a binary file) as `path` through `output_file`."""
    with output_file(path, kind, inputs, what) as tmp, open_new(tmp) as f:
        if callable(data):
            data(f)
        else:
            f.write(data.encode() if isinstance(data, str) else data)


class OutputFolder:
    """The folder a run's sinks write into (`path`, the `.partial` one) until `commit` renames it to `final`.
    `final` must be new, empty or a marked run's folder, and must not hold one of the run's `inputs`.
    `owned`: the caller owns `final` (a sweep's job folder), and an unfinished folder a killed run left there is
    discarded rather than refused."""

    def __init__(self, final: str | Path, owned: bool = False, inputs: Iterable[str | Path | None] = ()):
        self.final = Path(os.path.abspath(final))
        if not self.final.name:
            raise ConfigError(f"{final}: the root folder is never a run's folder; choose another --out")
        self.path = self.final.with_name(self.final.name + SUFFIX)
        st = _refuse_link(self.final, "choose a real folder for --out")
        if st is not None and not stat.S_ISDIR(st.st_mode):
            raise ConfigError(f"{final}: is a file; --out names a folder")
        check_not_input(self.final, inputs, "--out", folder=True)
        if st is not None and (why := _foreign(self.final, RUN_MARK, "--out", final)) is not None:
            raise ConfigError(why)
        pst = _refuse_link(self.path, "move the link away, then run again")
        if pst is not None and not stat.S_ISDIR(pst.st_mode):
            raise ConfigError(f"{self.path}: is a file, where the run writes its folder; move it away, then run again")
        if pst is not None and not is_marked(self.path, RUN_MARK):
            # A .partial slamcore did not make (no mark) is refused before anything is created in it, the lock
            # included; only a lock (a run killed between its lock and its mark) or nothing may be there.
            theirs = sorted(p.name for p in self.path.iterdir() if p.name != LOCK)
            if theirs:
                raise ConfigError(f"{self.path}: holds files that are not a slamcore run's (such as '{theirs[0]}'), "
                                  "where the run writes its folder; move it away, then run again")
        self.path.mkdir(parents=True, exist_ok=True)
        _refuse_link(self.path, "move the link away, then run again")  # (one put there since the check above)
        self._lock: int | None = self._take_lock(final, owned)
        write_mark(self.path, RUN_MARK)

    def _take_lock(self, final: str | Path, owned: bool) -> int:
        lock = self.path / LOCK
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | _NOFOLLOW, 0o644)
        except OSError as exc:
            if exc.errno != errno.ELOOP:
                raise
            raise ConfigError(f"{lock}: is a symbolic link; slamcore never opens its lock through one; remove it, "
                              "then run again") from None
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_nlink != 1:
            os.close(fd)
            what = "a hard link" if stat.S_ISREG(st.st_mode) else "not a regular file"
            raise ConfigError(f"{lock}: is not the lock slamcore creates ({what}); remove it, then run again")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "another process"
            os.close(fd)
            raise ConfigError(f"{final}: another slamcore run (pid {holder}) is writing into this folder; wait for "
                              "it to end or choose another --out") from None
        left = os.pread(fd, 64, 0).decode(errors="replace").strip()
        others = [p for p in self.path.iterdir() if p.name not in OWN]
        if others:
            if not owned or not is_marked(self.path, RUN_MARK):
                os.close(fd)
                if not is_marked(self.path, RUN_MARK):
                    raise ConfigError(f"{self.path}: holds files that are not a slamcore run's (such as "
                                      f"'{sorted(p.name for p in others)[0]}'), where the run writes its folder; "
                                      "move it away, then run again")
                raise ConfigError(f"{self.path}: an unfinished run (pid {left or 'unknown'}, killed?) left its "
                                  f"files here; its log keeps every complete chunk (slamcore recover "
                                  f"{self.path / 'run.mcap'} -o FIXED.mcap); move or remove the folder, then run "
                                  "again")
            for p in others:  # a killed job's files, in a folder slamcore marked: rmtree and unlink follow no link
                shutil.rmtree(p) if p.is_dir() and not p.is_symlink() else p.unlink()
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        return fd

    def commit(self) -> None:
        """Put the run's files in place as `final` (a marked run's folder there is replaced) and release the lock.
        Should `final` have become something else while the run wrote, it is left as it is and the run's files stay
        in the `.partial` folder (RunError)."""
        if self._lock is None:
            return
        (self.path / LOCK).unlink(missing_ok=True)  # the lock stays held on the open file until it is closed
        fd, self._lock = self._lock, None
        try:
            rec = _read_mark(self.path, RUN_MARK) or {}
            _put_mark(self.path, RUN_MARK, {**rec, "files": list(_entries(self.path, {RUN_MARK, LOCK}))})
            st = _lstat(self.final)
            if st is not None and (not stat.S_ISDIR(st.st_mode) or _foreign(self.final, RUN_MARK) is not None):
                raise RunError(f"{self.final}: became something other than a slamcore run's folder while the run "
                               f"wrote, so it is kept; the run's files are in {self.path}")
            old = None
            if st is not None:
                old = self.final.with_name(f".{self.final.name}.replaced-{os.getpid()}-{secrets.token_hex(4)}")
                self.final.rename(old)
            self.path.rename(self.final)
        finally:
            os.close(fd)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


__all__ = ["BENCH_JSON", "LOCK", "MCAP", "PNG", "PNG_SOFTWARE", "RUN_MARK", "SWEEP_MARK", "TUM", "TUM_HEADER", "Kind",
           "OutputFolder", "check_not_input", "check_output_file", "claim_folder", "in_marked", "is_marked",
           "manifest", "note_written", "open_new", "output_file", "write_mark", "write_output"]
