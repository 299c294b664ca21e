"""`slamcore smooth`: the factor graph of a run on its own logged associations, solved at once (GTSAM)."""

from __future__ import annotations

from argparse import ArgumentParser, Namespace

from slamcore.commands.base import Command, print_json
from slamcore.errors import EXIT_OK, ConfigError


def _m(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.3f} m"


def _ate(figures: dict) -> str:
    """The ATE once where it is against a reference in its own frame (GPS: aligned already), else with the
    SE(2)-aligned figure."""
    if figures["ate_aligned"]:
        return f"{_m(figures['ate_rmse_m'])} (aligned to GPS)"
    return f"{_m(figures['ate_rmse_m'])} (aligned {_m(figures['ate_se2_aligned_rmse_m'])})"


def _relations(block: dict) -> str:
    if "relations" not in block:
        return ""
    f = block["filter"]
    if not block["relations"]:
        return "; no relation in the run's span"
    return (f"; relations ({block['relations']}) smoothed {block['rel_trans_m']:.3f} m {block['rel_rot_deg']:.2f} "
            f"deg, filter {f['rel_trans_m']:.3f} m {f['rel_rot_deg']:.2f} deg")


class Smooth(Command):
    """`slamcore smooth RUN_DIR`: writes trajectory_smoothed.tum, map_smoothed.csv and summary.json's `smoothed`."""

    name = "smooth"
    help = "solve a run's factor graph on its own associations (GTSAM; the [smooth] extra)"

    def add_arguments(self, parser: ArgumentParser) -> None:
        parser.add_argument("run_dir", nargs="?", help="a run's folder (run.mcap, trajectory.tum, summary.json)")
        parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                            help="change the recorded config for the smoother's models (repeatable), e.g. "
                                 "measurement.sigma_bearing_deg=0.5")
        parser.add_argument("--relations", metavar="FILE",
                            help="score both trajectories on a relations file too (ACES: "
                                 "$SLAMCORE_DATA/radish-raw/aces.relations), for a source without ground truth")
        parser.add_argument("--json", action="store_true", help="print the smoothed block as JSON")

    def run(self, args: Namespace) -> int:
        from slamcore.smooth import smooth_run

        if args.run_dir is None:
            raise ConfigError("give a run's folder (RUN_DIR; see --help)")
        block = smooth_run(args.run_dir, args.set, args.relations)
        if args.json:
            print_json(block)
        else:
            print(f"smoothed ATE {_ate(block)}, filter {_ate(block['filter'])}; {block['poses']} poses, "
                  f"{block['landmarks']} landmarks, {block['measurements']} measurements, {block['solve_s']:.1f} s"
                  f"{_relations(block)}")
        return EXIT_OK
