"""A run's output folder: one run or none, never two mixed and never half of one.

A run with `--out runs/a` writes into `runs/a.partial/`, which it holds locked (a second run into the same
`--out` stops at once with one line naming the first's pid), and renames it to `runs/a` when it ends: at the end
of its steps, after a failure or Ctrl-C alike. A folder that was there (an earlier run's) is replaced as a whole at
that moment. A run killed with SIGKILL or by a power cut leaves `runs/a.partial/`, whose run.mcap holds every
complete chunk (`slamcore recover`); the next run into `runs/a` refuses to start until that folder is moved away,
so nothing logged is lost.

`--out` must be new, empty or an earlier run's folder (it holds config.yaml): a folder with other files is
refused, so that `--out .` or `--out ~/data` never replaces a user's files.
"""

from __future__ import annotations

import fcntl
import os
import shutil
from pathlib import Path
from typing import IO

from slamcore.errors import ConfigError

LOCK = ".slamcore.lock"
SUFFIX = ".partial"
RUN_MARK = "config.yaml"  # every run folder has it (the files sink writes it first)


class OutputFolder:
    """The folder a run's sinks write into (`path`, the `.partial` one) until `commit` renames it to `final`.
    `owned`: the caller owns `final` whatever it holds (a sweep's job folder), and an unfinished folder left by a
    killed run there is discarded rather than refused."""

    def __init__(self, final: str | Path, owned: bool = False):
        self.final = Path(os.path.abspath(final))
        self.path = self.final.with_name(self.final.name + SUFFIX)
        if self.final.is_dir() and not owned and any(self.final.iterdir()) \
                and not (self.final / RUN_MARK).exists():
            example = sorted(p.name for p in self.final.iterdir())[0]
            raise ConfigError(f"{final}: holds files that are not a slamcore run's (such as '{example}'); a run "
                              "replaces its --out folder as a whole, so choose a new or empty folder")
        if self.final.exists() and not self.final.is_dir():
            raise ConfigError(f"{final}: is a file; --out names a folder")
        self.path.mkdir(parents=True, exist_ok=True)
        self._lock: IO[str] | None = self._take_lock(final, owned)

    def _take_lock(self, final: str | Path, owned: bool) -> IO[str]:
        f = open(self.path / LOCK, "a+")  # noqa: SIM115 (held open for the run: closing it releases the lock)
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.seek(0)
            holder = f.read().strip() or "another process"
            f.close()
            raise ConfigError(f"{final}: another slamcore run (pid {holder}) is writing into this folder; wait for "
                              "it to end or choose another --out") from None
        f.seek(0)
        left = f.read().strip()
        if [p for p in self.path.iterdir() if p.name != LOCK]:
            if not owned:
                f.close()
                raise ConfigError(f"{self.path}: an unfinished run (pid {left or 'unknown'}, killed?) left its "
                                  f"files here; its log keeps every complete chunk (slamcore recover "
                                  f"{self.path / 'run.mcap'} -o FIXED.mcap); move or remove the folder, then run "
                                  "again")
            for p in self.path.iterdir():
                if p.name != LOCK:
                    shutil.rmtree(p) if p.is_dir() and not p.is_symlink() else p.unlink()
        f.seek(0)
        f.truncate()
        f.write(str(os.getpid()))
        f.flush()
        return f

    def commit(self) -> None:
        """Put the run's files in place as `final` (an earlier folder there is replaced) and release the lock."""
        if self._lock is None:
            return
        (self.path / LOCK).unlink(missing_ok=True)  # the lock stays held on the open file until it is closed
        old = None
        if self.final.exists():
            old = self.final.with_name(f".{self.final.name}.replaced-{os.getpid()}")
            self.final.rename(old)
        self.path.rename(self.final)
        self._lock.close()
        self._lock = None
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


__all__ = ["LOCK", "OutputFolder"]
