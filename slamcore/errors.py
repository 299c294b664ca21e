"""Errors that the CLI turns into one line and an exit code (no traceback unless --debug)."""

from __future__ import annotations

import sys

_WARNED: set[str] = set()

EXIT_OK = 0
EXIT_RUNTIME = 1
EXIT_USAGE = 2


class SlamcoreError(Exception):
    """An anticipated failure: its message is the one line the user sees."""

    exit_code = EXIT_RUNTIME


class ConfigError(SlamcoreError):
    """A bad configuration, command line or unavailable backend (exit 2)."""

    exit_code = EXIT_USAGE


class RunError(SlamcoreError):
    """A failure while running (bad data, full map under `map_full: error`; exit 1)."""

    exit_code = EXIT_RUNTIME


def warn_once(message: str) -> None:
    """One line on stderr (`slamcore: warning: ...`), the first time this message comes in this process: for
    input that runs but will not give what the user asked for."""
    if message not in _WARNED:
        _WARNED.add(message)
        print(f"slamcore: warning: {message}", file=sys.stderr, flush=True)
