"""`Command`, the base class of every subcommand of `slamcore`, and what the commands share to print."""

from __future__ import annotations

import json
from argparse import ArgumentParser, Namespace
from typing import Any, ClassVar


class Command:
    """One subcommand of `slamcore`. The command line makes one instance a process and calls `add_arguments`
    once, then `run` with the parsed arguments if the command line names it."""

    name: ClassVar[str]
    help: ClassVar[str]

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        name, text = getattr(cls, "name", None), getattr(cls, "help", None)
        if "name" in cls.__dict__ and not (isinstance(name, str) and name and name == name.strip()
                                           and not name.startswith("-") and len(name.split()) == 1):
            raise TypeError(f"command class {cls.__qualname__}: name {name!r} is not a word (slamcore NAME)")
        if "name" in cls.__dict__ and not isinstance(text, str):
            raise TypeError(f"command class {cls.__qualname__}: help {text!r} is not a line of text")

    def add_arguments(self, parser: ArgumentParser) -> None:
        """Declare the command's arguments on `parser` (its own subparser; `--debug` and `--version` are there)."""

    def run(self, args: Namespace) -> int:
        """Do the work for the parsed `args` and return the exit code. A `slamcore.errors.SlamcoreError` raised
        here is one line and its exit code."""
        raise NotImplementedError(f"command '{self.name}' has no run(args)")


def print_json(data: Any) -> None:
    """A command's `--json` output on stdout: indented by 2, as every command writes it."""
    print(json.dumps(data, indent=2))


__all__ = ["Command", "print_json"]
