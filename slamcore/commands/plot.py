"""`slamcore plot`: draw a run's figures again from its folder (trajectory.png, diagnostics.png)."""

from __future__ import annotations

from argparse import ArgumentParser, Namespace
from pathlib import Path

from slamcore.commands.base import Command
from slamcore.errors import EXIT_OK


class Plot(Command):
    """`slamcore plot`: draw a run's figures again from its folder (trajectory.png, diagnostics.png)."""

    name = "plot"
    help = "draw a run's figures again from its folder (trajectory.png, diagnostics.png)"

    def add_arguments(self, parser: ArgumentParser) -> None:
        parser.add_argument("run", help="a run's --out folder")
        parser.add_argument("-o", "--out", dest="output", help="folder to write the figures to (default: the run's)")

    def run(self, args: Namespace) -> int:
        from slamcore.plot import PLOT_FILES, from_run_dir, plot_run

        data = from_run_dir(args.run)
        inputs = [p for p in Path(args.run).iterdir() if p.name not in PLOT_FILES]  # what it was drawn from
        for path in plot_run(args.output or args.run, data, inputs):
            print(path)
        if data.neff is None:
            print("no run.mcap in the folder: N_eff, resampling and block times are not drawn")
        return EXIT_OK
