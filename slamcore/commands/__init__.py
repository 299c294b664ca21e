"""The subcommands of `slamcore`: one module each, registered through the `register_commands` hook.

A command is a `Command` subclass (defined in `slamcore.commands.base`): `name` is its word on the command line
(`slamcore NAME`), `help` its line in `slamcore --help`, `add_arguments(parser)` declares its arguments on an
argparse parser and `run(args)` does the work and returns the exit code (`slamcore.errors`: `EXIT_OK`,
`EXIT_RUNTIME`, `EXIT_USAGE`). The built-in ones (`slamcore.commands.builtin`) come through the entry-point group
as a third party's do; `slamcore.cli` builds the parser from the registry's commands and turns what a command
raises into one line and an exit code. A third party's command is a contained plugin call
(`slamcore.boundary.contained`): an exception it raises is one line naming the plugin and the command, exit 1.
"""

from slamcore.commands.base import Command, print_json

__all__ = ["Command", "print_json"]
