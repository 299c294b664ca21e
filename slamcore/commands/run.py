"""`slamcore run`: run FastSLAM 2.0 from a YAML config."""

from __future__ import annotations

import json
from argparse import ArgumentParser, BooleanOptionalAction, Namespace
from pathlib import Path
from typing import TYPE_CHECKING

from slamcore.blocks import ONE_CALL
from slamcore.commands.base import Command, print_json
from slamcore.errors import EXIT_INTERRUPTED, EXIT_OK, ConfigError
from slamcore.live import DEFAULT_HOST, DEFAULT_PORT, check_address, parse_address, require_sdk
from slamcore.units import size

if TYPE_CHECKING:
    from slamcore.config import RunConfig
    from slamcore.results import RunResult, RunSummary


class Run(Command):
    """`slamcore run`: run FastSLAM 2.0 from a YAML config."""

    name = "run"
    help = "run FastSLAM 2.0 from a YAML config"

    def add_arguments(self, parser: ArgumentParser) -> None:
        parser.add_argument("config", nargs="?", help="YAML config (see configs/sim.yaml)")
        run_options(parser)

    def run(self, args: Namespace) -> int:
        from slamcore.config import load_config
        from slamcore.run import run

        args.config = positional(args, "config", "a YAML config")
        check_out(args.out)
        if args.out:  # the config file is an input too (the source's path is checked with the folder)
            from slamcore.outdir import check_not_input

            check_not_input(args.out, [args.config], "--out", folder=True)
        cfg = load_config(args.config, args.set + live_overrides(args))
        check_live(cfg, args)
        result = run(cfg, args.out, progress=args.progress)
        print_summary(result, cfg, args.out, args.json)
        return EXIT_INTERRUPTED if result.interrupted else EXIT_OK


def run_options(parser: ArgumentParser) -> None:
    """What `run` and `replay` share."""
    parser.add_argument("-o", "--out", help="output folder: trajectory.tum, groundtruth.tum, summary.json, "
                        "config.yaml, trajectory.png, run.mcap (default: write nothing)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key (value "
                        "read as YAML; repeatable)")
    parser.add_argument("--progress", action=BooleanOptionalAction, default=None, help="progress bar (default: a bar "
                        "on a terminal, else a plain line every 10 s)")
    parser.add_argument("--json", action="store_true", help="print summary.json's content instead of the text")
    parser.add_argument("--live", nargs="?", const=f"{DEFAULT_HOST}:{DEFAULT_PORT}", metavar="HOST:PORT",
                        help="serve the run's channels live over the Foxglove WebSocket protocol (default "
                        f"{DEFAULT_HOST}:{DEFAULT_PORT}, loopback only; port 0 picks a free one; needs "
                        "slamcore[live])")
    parser.add_argument("--realtime", action="store_true", help="with --live: pace the steps to the log's clock")
    parser.add_argument("--wait-for-viewer", action="store_true", help="with --live: hold the first step until "
                        "a viewer subscribes")


def positional(args: Namespace, name: str, what: str) -> str:
    """The command's one positional argument, also where `--live` (whose address is optional) took it:
    `slamcore run --live configs/sim.yaml` serves the default address. Without it, one line (exit 2)."""
    value = getattr(args, name)
    if value is None and args.live is not None and Path(args.live).exists():
        value, args.live = args.live, f"{DEFAULT_HOST}:{DEFAULT_PORT}"
    if value is None:
        raise ConfigError(f"give {what} ({name.upper()}; see --help)")
    return value


def live_overrides(args: Namespace) -> list[str]:
    """`--live`, `--realtime` and `--wait-for-viewer` as the config keys they set (`output.sinks.live`); a bad
    HOST:PORT is one line (exit 2)."""
    keys = []
    if args.live is not None:
        host, port = parse_address(args.live)
        keys += ["output.sinks.live.enabled=true", f"output.sinks.live.host={json.dumps(host)}",
                 f"output.sinks.live.port={port}"]
    keys += [f"output.sinks.live.{key}=true" for key, on in (("realtime", args.realtime),
                                                             ("wait_for_viewer", args.wait_for_viewer)) if on]
    return keys


def check_live(cfg: RunConfig, args: Namespace) -> None:
    """`--realtime` or `--wait-for-viewer` for a run with no live view is refused (exit 2): they would do nothing.
    A live view's address is checked before anything runs (`check_address`)."""
    from slamcore.sinks.mcap import LiveSink

    live = LiveSink.options_in(cfg)
    for flag, on in (("--realtime", args.realtime), ("--wait-for-viewer", args.wait_for_viewer)):
        if on and not live.enabled:
            raise ConfigError(f"{flag} holds the live view's steps: add --live (or set output.sinks.live.enabled)")
    if live.enabled:
        require_sdk()
        check_address(live.host, live.port)


def check_out(out: str | None) -> None:
    """`--out` of `run` and `replay`: an empty name is refused (exit 2) before anything runs."""
    if out is not None and not out.strip():
        raise ConfigError("--out: an empty name; name the folder the run writes to (or leave --out out)")


def print_summary(result: RunResult, cfg: RunConfig, out: str | None, as_json: bool = False) -> None:
    """What `run` and `replay` print at the end: the summary's figures as lines, or summary.json's content."""
    s = result.summary
    if as_json:  # summary.json's content on stdout
        print_json(s.dump())
        return
    path = getattr(cfg.source, "path", None)
    source = cfg.source.kind + (f" {Path(path).name}" if isinstance(path, str) else "")
    print(f"FastSLAM 2.0: {s.steps} steps of {source}, {s.particles} particles, seed {s.seed}, "
          f"{s.wall_s:.2f} s wall{' (interrupted)' if s.interrupted else ''}")
    if s.ate_rmse_m is not None:
        if s.ate_aligned:  # a reference of its own frame (GPS): the aligned figure is the only one
            print(f"ATE RMSE {s.ate_rmse_m:.3f} m after SE(2) alignment "
                  f"(dead reckoning {s.dead_reckoning_ate_rmse_m:.3f} m)")
        else:
            aligned = "" if s.ate_se2_aligned_rmse_m is None else \
                f"; SE(2)-aligned {s.ate_se2_aligned_rmse_m:.3f} m, rotated {s.alignment_rotation_deg:+.1f} deg"
            print(f"ATE RMSE {s.ate_rmse_m:.3f} m{aligned} (dead reckoning {s.dead_reckoning_ate_rmse_m:.3f} m)")
    if s.best_path_ate_rmse_m is not None:
        print(f"best particle's path: ATE RMSE {s.best_path_ate_rmse_m:.3f} m (best_path.tum)")
    if s.map_landmarks:
        print(f"map RMSE {s.map_rmse_m:.3f} m over {s.map_landmarks} landmarks")
    if s.matches:
        print(f"matches: {s.matches}, {100 * s.matches_correct:.1f}% on the landmark's own point")
    if s.map_well_seen is not None:
        print(f"landmarks seen more than 10 times: {s.map_well_seen}, "
              f"{100 * s.map_well_seen_within:.0f}% within 0.2 m of the truth")
    one_call = s.block_ms.get(ONE_CALL)
    blocks = "  ".join(f"{b} {ms:.3f}" for b, ms in s.block_ms.items() if b != ONE_CALL)
    if one_call is not None and s.steps:  # the steps' blocks went in one call, but the first's (the first uploads)
        print(f"median ms per step to issue the step's blocks in one call (backends.sync: step; a step, its "
              f"estimate, health check and outputs took {1e3 * s.wall_s / s.steps:.3f} ms on average): "
              f"{one_call:.3f}; the steps that issued each block on its own (the first, which uploads the initial "
              f"state): {blocks}")
    elif cfg.backends.sync == "step" and s.steps:  # the blocks' figures are what issuing them cost the host
        print(f"median ms per step to issue each block (backends.sync: step; a step took {1e3 * s.wall_s / s.steps:.3f}"
              f" ms on average): {blocks}")
    else:
        print(f"median ms per step: {blocks}")
    line = chunks_line(cfg, s, one_call is not None)
    if line:
        print(line)
    if s.map_drops:
        print(f"map full: {s.map_drops} new landmarks replaced the least-seen ones "
              f"(filter.map_capacity={cfg.filter.map_capacity}; raise it to keep them)")
    backends = sorted(set(s.backends.values()))
    print(f"backends: {', '.join(backends)}; transfers {size(s.transfer_bytes)}")
    if out:
        print(f"outputs in {out}/")


def chunks_line(cfg: RunConfig, s: RunSummary, one_call: bool) -> str | None:
    """What `backends.chunk` did: how many steps went in chunks, or why none did, where chunks could have formed
    (a step went in one call) or the config names a chunk; None for a step at a time or a default not in play."""
    k = cfg.backends.chunk
    if k == 1 or not s.steps or not (one_call or "chunk" in cfg.backends.model_fields_set):
        return None
    if s.chunks:
        return (f"steps in chunks (backends.chunk: {k}): {s.chunk_steps} of {s.steps} in {s.chunks} "
                f"call{'s' if s.chunks > 1 else ''}")
    why = ("chunks run under backends.sync: step" if cfg.backends.sync != "step" else
           f"the run has a sensor (sensor.kind: {cfg.sensor.kind}), whose observations of a step need its prediction"
           if cfg.sensor.kind != "none" else
           "its blocks do not all run on one device backend that takes a step in one call" if not one_call else
           "the backend declined each chunk and ran its steps one at a time (OpenCL does with more particles than "
           "fb5_one_group, residual resampling or fuse: false)" if s.chunks_declined else
           "a sink read the particle set at every step (run.mcap does unless output.sinks.mcap.association_ids is "
           "false, associations_every 0 and particles_every 0 or above 1, or output.sinks.mcap is false)")
    return f"no steps went in chunks (backends.chunk: {k}): {why}"
