"""`slamcore eval`: ATE and RPE of a TUM trajectory against another."""

from __future__ import annotations

from argparse import ArgumentParser, Namespace

from slamcore.commands.arguments import point, positive_float, positive_int
from slamcore.commands.base import Command, print_json
from slamcore.errors import EXIT_OK, ConfigError, RunError


class Eval(Command):
    """`slamcore eval`: ATE and RPE of a TUM trajectory against another."""

    name = "eval"
    help = "ATE and RPE of a TUM trajectory against another"

    def add_arguments(self, parser: ArgumentParser) -> None:
        parser.add_argument("estimate", help="TUM trajectory to score (a run's trajectory.tum)")
        parser.add_argument("groundtruth", nargs="?", help="TUM ground truth (optional with --relations)")
        parser.add_argument("--relations", help="a .relations file (Kuemmerle et al. 2009): its translational and "
                            "rotational errors")
        parser.add_argument("--align", action="store_true", help="SE(2)-align the estimate to the ground truth first")
        parser.add_argument("--max-dt", type=positive_float, default=0.02, help="largest time difference of matched "
                            "poses [s]")
        parser.add_argument("--delta", type=positive_int, default=1, help="RPE step in poses (all pairs i, i+delta: "
                            "evo_rpe's --all_pairs --delta_unit f)")
        parser.add_argument("--point", type=point, metavar="X,Y", help="move the estimate to this vehicle-fixed point "
                            "[m] first (x forward, y left): where the ground truth measures the vehicle, such as a "
                            "GPS antenna; groundtruth.tum's header names it")
        parser.add_argument("--interpolate", action="store_true", help="interpolate the estimate at the ground truth's "
                            "times (inside its span) instead of pairing poses nearest in time: how summary.json "
                            "scores a ground truth of its own times (GPS)")
        parser.add_argument("--json", action="store_true", help="print the figures as JSON")

    def run(self, args: Namespace) -> int:
        import numpy as np

        from slamcore.metrics import evaluate, is_position_only, read_relations, read_tum, relations_errors

        t_e, est = read_tum(args.estimate)
        if args.relations:
            trans, rot = relations_errors(t_e, est, read_relations(args.relations))
            if not len(trans):
                raise RunError(f"{args.relations}: no relation lies inside the trajectory's times "
                               f"({t_e[0]:.3f} to {t_e[-1]:.3f} s)")
            deg = np.degrees(rot)
            if args.json and args.groundtruth is None:
                print_json({"relations": len(trans), "trans_mean_m": float(trans.mean()),
                            "trans_std_m": float(trans.std()), "rot_mean_deg": float(deg.mean()),
                            "rot_std_deg": float(deg.std())})
                return EXIT_OK
            print(f"relations used: {len(trans)}")
            print(f"translational error: mean {trans.mean():.4f} m, std {trans.std():.4f} m")
            print(f"rotational error: mean {deg.mean():.4f} deg, std {deg.std():.4f} deg")
            if args.groundtruth is None:
                return EXIT_OK
        if args.groundtruth is None:
            raise ConfigError("eval: give a ground-truth TUM file, or --relations FILE")
        t_g, gt = read_tum(args.groundtruth)
        position_only = is_position_only(args.groundtruth)
        ev = evaluate(t_e, est, t_g, gt, align=args.align, max_dt=args.max_dt, delta=args.delta, point=args.point,
                      interpolate=args.interpolate, position_only=position_only)
        if args.json:
            print_json({"pairs": ev.pairs, "ate_rmse_m": ev.ate_rmse_m, "aligned": ev.alignment is not None,
                        "alignment": None if ev.alignment is None else [float(v) for v in ev.alignment],
                        "rpe_delta": args.delta, "rpe_trans_m": None if position_only else ev.rpe_trans_m,
                        "rpe_rot_deg": None if position_only else ev.rpe_rot_deg, "position_only": position_only})
            return EXIT_OK
        print(f"poses matched: {ev.pairs}")
        if ev.alignment is not None:
            x, y, th = ev.alignment
            print(f"SE(2) alignment: x {x:.4f} m, y {y:.4f} m, theta {th:.5f} rad")
        print(f"ATE RMSE: {ev.ate_rmse_m:.4f} m")
        if position_only:
            print("RPE: not defined (the ground truth has positions only)")
        else:
            print(f"RPE (delta {args.delta}, all pairs): {ev.rpe_trans_m:.4f} m, {ev.rpe_rot_deg:.4f} deg")
        return EXIT_OK
