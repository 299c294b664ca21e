"""`slamcore recover`: rewrite what is readable of a truncated or damaged MCAP as a whole one."""

from __future__ import annotations

from argparse import ArgumentParser, Namespace

from slamcore.commands.base import Command
from slamcore.errors import EXIT_OK


class Recover(Command):
    """`slamcore recover`: rewrite what is readable of a truncated or damaged MCAP as a whole one."""

    name = "recover"
    help = "rewrite what is readable of a truncated or damaged MCAP as a whole one"

    def add_arguments(self, parser: ArgumentParser) -> None:
        parser.add_argument("log", help="the damaged MCAP (a killed run's run.mcap)")
        parser.add_argument("-o", "--out", "--output", dest="output", required=True, help="MCAP file to write")

    def run(self, args: Namespace) -> int:
        from slamcore.record.integrity import recover

        r = recover(args.log, args.output)
        print(f"{r['output']}: {r['messages']} messages, {r['metadata']} metadata and {r['attachments']} attachments "
              f"recovered from {r['path']} (copied up to {r['stopped']})")
        return EXIT_OK
