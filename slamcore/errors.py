"""Errors that the CLI turns into one line and an exit code (no traceback unless --debug)."""

from __future__ import annotations

import sys

_WARNED: set[str] = set()

EXIT_OK = 0
EXIT_RUNTIME = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130  # Ctrl-C, SIGTERM or SIGHUP: the steps so far are written (slamcore.signals)


# what str.splitlines() breaks a line at: a name or value the user gave (a file name, a YAML string) may hold one
_BREAKS = {c: f"\\x{c:02x}" if c < 0x100 else f"\\u{c:04x}"
           for c in (0x0A, 0x0D, 0x0B, 0x0C, 0x1C, 0x1D, 0x1E, 0x85, 0x2028, 0x2029)}


def one_line(text: str) -> str:
    """`text` as one line: every character a terminal or `str.splitlines` breaks a line at written as its escape
    (a user's file name or value with a newline in it stays in the one line that names it)."""
    return text.translate(_BREAKS)


class SlamcoreError(Exception):
    """An anticipated failure: its message is the one line the user sees (`one_line`, whatever it quotes)."""

    exit_code = EXIT_RUNTIME

    def __str__(self) -> str:
        return one_line(super().__str__())


class ConfigError(SlamcoreError):
    """A bad configuration, command line or unavailable backend (exit 2)."""

    exit_code = EXIT_USAGE


class RunError(SlamcoreError):
    """A failure while running (bad data, full map under `map_full: error`; exit 1)."""

    exit_code = EXIT_RUNTIME


def install_hint(extra: str) -> str:
    """How to install one of slamcore's extras, from a package index or in a clone of the repository."""
    return f"pip install 'slamcore[{extra}]' (in a clone: pip install -e '.[{extra}]')"


def describe_os_error(exc: OSError) -> str:
    """One line for a file that cannot be read or written: the file, the reason, what to do."""
    import errno

    where = f"{exc.filename}: " if exc.filename else ""
    what = exc.strerror or str(exc)
    if exc.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT):
        return one_line(f"{where}{what}: the disk is full or the file reached a size limit; what was written is "
                        "kept (a log is readable to its last chunk: slamcore recover); free space and run again")
    return one_line(f"{where}{what}; check the path and permissions")


def warn_once(message: str) -> None:
    """One line on stderr (`slamcore: warning: ...`), the first time this message comes in this process: for
    input that runs but will not give what the user asked for."""
    if message not in _WARNED:
        _WARNED.add(message)
        print(f"slamcore: warning: {one_line(message)}", file=sys.stderr, flush=True)
