"""The `slamcore` command: the parser is built from the registry's commands (`slamcore.commands`, one module each,
the built-in ones registered like a third party's), and every command's errors end here as one line.

Exit codes: 0 success; 1 a runtime failure (bad data, a failed check); 2 a usage or configuration error;
130 interrupted (Ctrl-C, SIGTERM or SIGHUP: the steps so far are written). Anticipated errors print one line;
`--debug` shows the traceback. A third party's command is a contained plugin call: what it raises is one line
naming the plugin and the command (exit 1), and a name it takes from another plugin is refused as a whole plugin
(the warning line every command prints).
"""

from __future__ import annotations

import argparse
import sys
import traceback
from typing import TYPE_CHECKING, NoReturn

from slamcore.errors import (
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_RUNTIME,
    EXIT_USAGE,
    SlamcoreError,
    describe_os_error,
    one_line,
)
from slamcore.units import size  # (the sizes as every command prints them: `slamcore.cli.size` stays)

if TYPE_CHECKING:
    from slamcore.plugins import Registry


class VersionAction(argparse.Action):
    """`--version`: prints `slamcore VERSION` and exits 0, before or after any command's name (as `--help` does);
    the one definition both the top-level parser and every command's (through COMMON) use."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from slamcore.version import __version__

        print(f"slamcore {__version__}")  # on stdout, as argparse's own version action writes it
        parser.exit()


# options every command takes after its name too; SUPPRESS keeps the value given before the command
COMMON = argparse.ArgumentParser(add_help=False)  # (a plain parser: only its arguments are used)
COMMON.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
COMMON.add_argument("--version", action=VersionAction, help="print the version")


class Parser(argparse.ArgumentParser):
    """argparse with a usage error as one line (and exit 2), like every other error of the command."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.warnings: list[str] = []  # (the top-level parser's: what `build_parser` could not add)

    def error(self, message: str):
        print(f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(EXIT_USAGE)


def build_parser(registry: Registry | None = None) -> Parser:
    """The `slamcore` parser: a subcommand for each of the registry's commands, in its order (the built-in ones
    first, in `slamcore.commands.builtin.ORDER`), each with `--debug` and `--version` too. A command that cannot
    be added is a line of the parser's `warnings` (and left out) or, where its own code failed, kept with that
    failure as what it runs (`_add_command`)."""
    from slamcore.plugins import get_registry

    p = Parser(prog="slamcore", description="FastSLAM 2.0 with pluggable compute backends")
    p.add_argument("--version", action=VersionAction, help="print the version")
    p.add_argument("--debug", action="store_true", help="show tracebacks (also after the command)")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, cls in (registry or get_registry()).commands.items():
        _add_command(sub, name, cls, p.warnings)
    return p


def _add_command(sub: argparse._SubParsersAction, name: str, cls: type, warnings: list[str]) -> None:
    """`slamcore NAME`, run by an instance of `cls`. A built-in command's code is slamcore's own (a bug in it is
    `unexpected`); a third party's is contained: its construction and `add_arguments` (a failure there keeps the
    command, which then fails with that line, exit 1, while every other command works) and its `run` (stdout
    its own; an exit code checked)."""
    from slamcore.boundary import contained, describe, exit_code
    from slamcore.commands.base import Command
    from slamcore.plugins import origin

    if not (isinstance(cls, type) and issubclass(cls, Command)):
        warnings.append(f"{describe(cls, 'command', str(name))} is not a slamcore.commands.Command subclass; it is "
                        f"left out")
        return
    parser = sub.add_parser(name, help=cls.help, parents=[COMMON])
    info = origin(cls)
    if info is not None and info.builtin:
        command = cls()
        command.add_arguments(parser)
        parser.set_defaults(func=command.run)
        return
    who = describe(cls, "command")
    try:
        with contained(who, "add_arguments"):
            command = cls()
            command.add_arguments(parser)
    except (SlamcoreError, OSError) as exc:
        failed = Parser(prog=parser.prog, parents=[COMMON])  # in the half-built parser's place: any arguments
        failed.add_argument("arguments", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
        failed.set_defaults(func=lambda args, error=exc: _reraise(error))
        sub.choices[name] = failed
        return

    def run(args: argparse.Namespace) -> int:
        with contained(who, "run", own_stdout=True):
            code = command.run(args)
        return exit_code(who, code)

    parser.set_defaults(func=run)


def _reraise(exc: BaseException) -> NoReturn:
    raise exc


def _keep_freed_memory() -> None:
    """Ask glibc to keep freed blocks instead of unmapping them. The numpy kernels allocate many short-lived
    temporaries of a few hundred kB; by default each one is mmap'd and returned to the OS, and the page faults
    cost about 15% of a 4096-particle step (docs/benchmarks.md). Harmless where it does not apply."""
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6")
        libc.mallopt(-3, 256 << 20)  # M_MMAP_THRESHOLD
        libc.mallopt(-1, 1 << 30)  # M_TRIM_THRESHOLD
        libc.mallopt(-2, 64 << 20)  # M_TOP_PAD
    except (OSError, AttributeError):
        pass


def _ignore_signals() -> None:
    from slamcore.signals import ignore_stop_signals

    ignore_stop_signals()


def _terminate(signum, frame) -> None:
    from slamcore.signals import on_stop_signal

    on_stop_signal(signum)  # SIGHUP: the terminal is gone; stop writing to it
    raise KeyboardInterrupt  # SIGTERM and SIGHUP end a command as Ctrl-C does: a run's steps are written, exit 130


def _quiet_stdout() -> None:
    """stdout at /dev/null, so that Python's last flush at exit finds no broken pipe to report."""
    import os

    try:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, sys.stdout.fileno())
        os.close(null)
    except (OSError, ValueError, AttributeError):  # (not a real file: an in-process caller's StringIO)
        pass


def _interrupted() -> int:
    _ignore_signals()
    print("slamcore: interrupted", file=sys.stderr)
    return EXIT_INTERRUPTED


def main(argv: list[str] | None = None) -> int:
    """Run the command line `argv` and return its exit code.

    A broken stdout pipe is handled here, once for every command (`slamcore --version | head -c0`, `slamcore
    plugins | head -1`, `slamcore info L --json | head -c0`), wherever it is met: while the command prints, while
    argparse prints `--help` or `--version`, or at the last flush. The reader of a `| head` closing its end is no
    error for the writer: stdout is pointed at /dev/null (so Python's flush at exit finds no pipe to report) and the
    exit is 0, or 130 after a stop signal (the terminal closed with its whole job), as `slamcore.signals` does for
    a run stopped by one."""
    from slamcore.signals import RECEIVED

    try:
        try:
            code = _command(argv)
        except SystemExit:  # argparse's --help, --version or a usage error: its text goes out first
            sys.stdout.flush()
            raise
        sys.stdout.flush()
        return code
    except BrokenPipeError:
        _quiet_stdout()
        return EXIT_INTERRUPTED if RECEIVED else EXIT_OK


def _command(argv: list[str] | None) -> int:
    """Parse `argv` and run its command: slamcore's own errors, Ctrl-C and any other exception as one line."""
    import signal

    from slamcore.plugins import get_registry
    from slamcore.signals import RECEIVED, STOP_SIGNALS

    RECEIVED.clear()
    try:  # (slamcore.signals: Ctrl-C, SIGTERM and SIGHUP are one line and exit 130 from here on)
        signal.signal(signal.SIGINT, signal.default_int_handler)  # takes over from the import guard
        for sig in STOP_SIGNALS:
            if sig != signal.SIGINT:
                signal.signal(sig, _terminate)
        _keep_freed_memory()
        import warnings

        # numpy's overflow warnings inside the filter: a run checks each step's estimate and stops with one line
        warnings.filterwarnings("ignore", category=RuntimeWarning, module="slamcore")
        registry = get_registry()  # the plugins load here: the commands are among them
        parser = build_parser(registry)
        args = parser.parse_args(argv)
    except KeyboardInterrupt:
        return _interrupted()
    try:
        for line in [*registry.clashes, *parser.warnings]:  # what a plugin could not add: one line each
            print(f"slamcore: warning: {line}", file=sys.stderr)
        return args.func(args)
    except SlamcoreError as exc:
        if args.debug:  # the traceback too, and the same exit code as without --debug
            traceback.print_exc()
        print(f"slamcore: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        return _interrupted()
    except BrokenPipeError:  # the reader of stdout is gone (`| head`): `main` says so for every command
        raise
    except OSError as exc:  # an output that cannot be written: name the file, keep what was written
        if args.debug:
            traceback.print_exc()
        print(f"slamcore: error: {describe_os_error(exc)}", file=sys.stderr)
        return EXIT_RUNTIME
    except (Exception, SystemExit) as exc:  # neither slamcore's own nor contained: one line, exit 1 (never 0)
        from slamcore.boundary import unexpected

        if args.debug:
            traceback.print_exc()
        print(f"slamcore: error: {unexpected(exc)}", file=sys.stderr)
        return EXIT_RUNTIME
    finally:
        _ignore_signals()  # the command is done: a late Ctrl-C must not turn its exit code into a traceback


if __name__ == "__main__":
    sys.exit(main())

__all__ = ["EXIT_INTERRUPTED", "EXIT_OK", "EXIT_RUNTIME", "EXIT_USAGE", "build_parser", "main", "size"]
