"""The `slamcore` command.

Exit codes: 0 success; 1 a runtime failure (bad data, a failed check); 2 a usage or configuration error;
130 interrupted (Ctrl-C, SIGTERM or SIGHUP: the steps so far are written). Anticipated errors print one line;
`--debug` shows the traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
import traceback
from pathlib import Path

from slamcore.errors import (
    EXIT_OK,
    EXIT_RUNTIME,
    EXIT_USAGE,
    ConfigError,
    RunError,
    SlamcoreError,
    describe_os_error,
    one_line,
)
from slamcore.units import size

EXIT_INTERRUPTED = 130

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

    def error(self, message: str):
        print(f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(EXIT_USAGE)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (value > 0 and value < float("inf")):  # NaN fails both
        raise argparse.ArgumentTypeError(f"expected a positive, finite number, got {text!r}")
    return value


def _csv_ints(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values or min(values) <= 0:
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return values


def _point(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y in metres, got {text!r}") from None
    if not (abs(x) < 1e9 and abs(y) < 1e9):  # NaN fails too: a NaN point would make every figure NaN
        raise argparse.ArgumentTypeError(f"expected finite X,Y in metres, got {text!r}")
    return x, y


def _json_out(data) -> None:
    print(json.dumps(data, indent=2))


def _csv(text: str) -> list[str]:
    return [v.strip() for v in text.split(",") if v.strip()]


def _check_out(out: str | None) -> None:
    if out is not None and not out.strip():
        raise ConfigError("--out: an empty name; name the folder the run writes to (or leave --out out)")


def cmd_run(args) -> int:
    from slamcore.config import load_config
    from slamcore.run import run

    _check_out(args.out)
    if args.out:  # the config file is an input too (the source's path is checked with the folder)
        from slamcore.outdir import check_not_input

        check_not_input(args.out, [args.config], "--out", folder=True)
    cfg = load_config(args.config, args.set)
    result = run(cfg, args.out, progress=args.progress)
    _print_summary(result, cfg, args.out, args.json)
    return EXIT_INTERRUPTED if result.interrupted else EXIT_OK


def cmd_sweep(args) -> int:
    from slamcore import sweep

    if args.jobs < 1:
        raise ConfigError(f"sweep: --jobs must be at least 1, got {args.jobs}")
    out = Path(args.out)
    jobs = sweep.plan(args.configs, sweep.parse_seeds(args.seeds), sweep.parse_grid(args.grid), args.set, out,
                      args.keep_logs)
    execute = sweep.ray_executor(args.ray) if args.ray else sweep.local_executor(args.jobs)
    metrics = args.metric or list(sweep.DEFAULT_METRICS)
    rows, table = sweep.sweep(jobs, out, execute, metrics, args.over)
    print(table)
    failed = [r for r in rows if r["status"] != "ok"]
    print(f"{len(rows) - len(failed)} of {len(rows)} runs ok; sweep.csv, sweep.json, sweep.md, sweep.png in {out}/")
    for r in failed:
        print(f"failed: {r['group']} seed {r['seed']}: {r['error']}")
    return EXIT_RUNTIME if failed else EXIT_OK


def _print_summary(result, cfg, out, as_json: bool = False) -> None:
    s = result.summary
    if as_json:  # summary.json's content on stdout
        _json_out(s.dump())
        return
    print(f"FastSLAM 2.0: {s.steps} steps, {s.particles} particles, seed {s.seed}, "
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
    blocks = "  ".join(f"{b} {ms:.3f}" for b, ms in s.block_ms.items())
    print(f"median ms per step: {blocks}")
    if s.map_drops:
        print(f"map full: {s.map_drops} new landmarks replaced the least-seen ones "
              f"(filter.map_capacity={cfg.filter.map_capacity}; raise it to keep them)")
    backends = sorted(set(s.backends.values()))
    print(f"backends: {', '.join(backends)}; transfers {size(s.transfer_bytes)}")
    if out:
        print(f"outputs in {out}/")


SLOW_IMPORT_S = 0.5  # `slamcore plugins` names a plugin whose import takes longer


def cmd_plugins(args) -> int:
    from slamcore.blocks import BLOCK_NAMES
    from slamcore.boundary import availability
    from slamcore.plugins import get_registry

    reg = get_registry()
    if args.json:
        out = []
        for p in reg.plugins:
            avail = {b: availability(reg.backends[b]) for b in p.backends}
            out.append({"plugin": p.name, "module": p.value, "distribution": p.distribution, "loaded": p.loaded,
                        "reason": p.reason, "builtin": p.builtin, "import_s": round(p.import_s, 4), "backends": [
                            {"name": b, "blocks": sorted(reg.backends[b].blocks), "available": avail[b].ok,
                             "reason": avail[b].reason, "options": list(reg.backends[b].Options.model_fields)}
                            for b in p.backends],
                        "sources": p.sources, "sensors": p.sensors, "extractors": p.extractors, "sinks": p.sinks})
        print(json.dumps(out, indent=2))
        return EXIT_OK
    for p in reg.plugins:
        origin = "built-in" if p.builtin else (p.distribution or "third-party")
        state = "loaded" if p.loaded else f"not loaded: {p.reason}"
        slow = (f"; slow: its import takes {p.import_s:.2f} s, which every slamcore command pays"
                if p.import_s >= SLOW_IMPORT_S else "")
        print(f"{p.name} ({p.value}, {origin}): {state}{slow}")
        for b in p.backends:
            cls = reg.backends[b]
            avail = availability(cls)
            order = [blk for blk in BLOCK_NAMES if blk in cls.blocks]
            where = "available" if avail.ok else "unavailable"
            options = f"; options: {', '.join(cls.Options.model_fields)}" if cls.Options.model_fields else ""
            print(f"  backend {b}: blocks {', '.join(order)}; {where}: {avail.reason}{options}")
        for s in p.sources:
            print(f"  source {s}")
        for s in p.sensors:
            print(f"  sensor {s}")
        for s in p.extractors:
            print(f"  extractor {s}")
        for s in p.sinks:
            print(f"  sink {s}")
    if not reg.plugins:
        print("no plugins found: is slamcore installed (pip install -e .)?")
    return EXIT_OK


def cmd_eval(args) -> int:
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
            _json_out({"relations": len(trans), "trans_mean_m": float(trans.mean()), "trans_std_m": float(trans.std()),
                       "rot_mean_deg": float(deg.mean()), "rot_std_deg": float(deg.std())})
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
        _json_out({"pairs": ev.pairs, "ate_rmse_m": ev.ate_rmse_m, "aligned": ev.alignment is not None,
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


def cmd_conformance(args) -> int:
    from slamcore.boundary import availability
    from slamcore.config import apply_override
    from slamcore.conformance import make_cases, run_suite
    from slamcore.plugins import get_registry

    reg = get_registry()
    cls = reg.backend(args.backend)
    avail = availability(cls)
    if not avail.ok:
        raise ConfigError(f"backend '{args.backend}' cannot run here: {avail.reason}")
    options: dict = {}
    for assignment in args.option + ([f"mode={args.mode}"] if args.mode else []):
        apply_override(options, assignment)
    cases = make_cases(args.seed, particles=args.particles)
    probe = cls(options)  # bad options stop here, with the backend's own one line
    probe.bind(cases[0].spec, cases[0].before.copy())
    probe.close()
    results = run_suite(cls, reg, rtol=args.rtol, options=options, cases=cases)
    if args.json:
        from dataclasses import asdict

        _json_out({"backend": args.backend, "options": options, "rtol": args.rtol,
                   "passed": all(r.passed for r in results), "blocks": [asdict(r) for r in results]})
        return EXIT_OK if all(r.passed for r in results) else EXIT_RUNTIME
    shown = "".join(f", {k}={v!r}" for k, v in options.items())
    print(f"conformance of '{args.backend}'{shown} against the reference (numpy), relative tolerance {args.rtol:g}")
    print(f"{'block':<12}{'result':<8}{'max rel err':>14}  cases  refused")
    for r in results:
        verdict = "pass" if r.passed else ("refused" if r.refused and not r.cases else "FAIL")
        print(f"{r.block:<12}{verdict:<8}{r.max_rel_err:>14.3g}  {r.cases:>5}  {len(r.refused):>7}")
        for f in r.failures[:5]:
            print(f"    {f}")
        if r.refused:
            print(f"    refused {r.refused[0]}" + (f" (and {len(r.refused) - 1} more)" if len(r.refused) > 1 else ""))
    failed = [r.block for r in results if not r.passed]
    if failed:  # the table says where; the one error line says that it failed (exit 1)
        print(f"slamcore: error: backend '{args.backend}' differs from the reference in {', '.join(failed)} (the "
              "table above); fix those blocks, or run them on another backend", file=sys.stderr)
    return EXIT_RUNTIME if failed else EXIT_OK


def cmd_bench(args) -> int:
    from slamcore.bench import bench, cpu_clock_hz, default_baseline, format_table, records
    from slamcore.config import apply_override, load_raw
    from slamcore.outdir import BENCH_JSON, PNG, check_output_file, write_output

    inputs = [*args.from_json, args.config]
    if args.json:  # refused before the benchmark runs, not after
        check_output_file(args.json, BENCH_JSON, inputs, "--json")
    if args.plot:
        check_output_file(args.plot, PNG, [*inputs, args.json], "--plot")
    if args.from_json:  # plot saved records, run nothing; damaged records are one line (slamcore.readback)
        from slamcore.readback import bench_records

        recs = bench_records(args.from_json)
    else:
        base = load_raw(args.config)
        for assignment in args.set:
            apply_override(base, assignment)
        cells = bench(args.backends, args.particles, args.steps, args.repeats, base, sync=args.sync)
        baseline = args.baseline or default_baseline(args.backends)
        print(format_table(cells, args.repeats, baseline if len(args.backends) > 1 else None))
        recs = records(cells)
        if args.json:
            write_output(args.json, BENCH_JSON, json.dumps(recs, indent=1) + "\n", inputs, "--json")
            print(f"records written to {args.json}")
    if args.plot:
        from slamcore.plot import plot_bench

        names = {r["backend"] for r in recs}
        baseline = args.baseline or default_baseline(list(dict.fromkeys(r["backend"] for r in recs)))
        if baseline not in names:
            raise ConfigError(f"--baseline {baseline}: no records of that backend")
        plot_bench(args.plot, recs, baseline, cpu_clock_hz()[0], [*inputs, args.json])
        print(f"plot written to {args.plot}")
    return EXIT_OK


def cmd_replay(args) -> int:
    from slamcore.config import apply_override, load_raw, parse_config
    from slamcore.record.reader import read_log
    from slamcore.run import run

    _check_out(args.out)
    log = read_log(args.log)
    if args.config:
        data = load_raw(args.config)
    elif log.config_yaml:
        data = log.replay_config()  # the recording machine's forced worker count is not carried over
    else:
        raise ConfigError(f"{args.log}: records no config (an import?); pass --config CONFIG.yaml")
    data["source"] = {"kind": "mcap", "path": str(args.log)}
    for assignment in args.set:
        apply_override(data, assignment)
    cfg = parse_config(data, args.config or f"{args.log} (recorded config)")
    result = run(cfg, args.out, progress=args.progress)
    _print_summary(result, cfg, args.out, args.json)
    return EXIT_INTERRUPTED if result.interrupted else EXIT_OK


def cmd_info(args) -> int:
    from slamcore.record.integrity import verify
    from slamcore.record.reader import info

    d = info(args.file)
    checked = verify(args.file)  # always: a damaged chunk is one line and exit 2, never a listing with exit 0
    if args.verify:
        d["verify"] = checked
    s = None
    if d["summary"]:  # the run's summary.json as the log recorded it: a damaged one is one line
        from slamcore.readback import parse_json, summary_dict

        where = f"{args.file}: the recorded summary"
        s = summary_dict(parse_json(d["summary"], where, "the log is damaged"), where)
    if args.json:
        _json_out(d)
        return EXIT_OK
    span = "" if d["start_s"] is None else f", {d['start_s']:.3f} s to {d['end_s']:.3f} s " \
        f"({d['end_s'] - d['start_s']:.3f} s)"
    print(f"{d['path']}: {d['messages']} messages{span}")
    width = max((len(t["topic"]) for t in d["topics"]), default=5) + 2
    for t in d["topics"]:
        print(f"  {t['topic']:<{width}}{t['messages']:>8}  {t['schema']} ({t['encoding']})")
    print(f"metadata: {', '.join(d['metadata']) or 'none'}")
    if s is not None:
        ate = f", ATE {s['ate_rmse_m']:.3f} m" if s.get("ate_rmse_m") is not None else ""
        print(f"summary: {s.get('steps')} steps, {s.get('particles')} particles, seed {s.get('seed')}{ate}")
    if args.verify:
        v = d["verify"]
        crc = "the chunk and data-section CRCs" if v["data_crc"] else "the chunk CRCs (no data-section CRC)"
        dig = "the digest of the recorded config matches" if v["digest"] else "no digest (an older log)"
        print(f"verified: {v['messages']} messages in {v['chunks']} chunks; {crc} match; {dig}")
    if d["config"] and not args.no_config:
        print("recorded config:")
        for line in d["config"].rstrip().splitlines():
            print(f"  {line}")
    return EXIT_OK


def cmd_plot(args) -> int:
    from slamcore.plot import PLOT_FILES, from_run_dir, plot_run

    data = from_run_dir(args.run)
    inputs = [p for p in Path(args.run).iterdir() if p.name not in PLOT_FILES]  # what it was drawn from
    for path in plot_run(args.output or args.run, data, inputs):
        print(path)
    if data.neff is None:
        print("no run.mcap in the folder: N_eff, resampling and block times are not drawn")
    return EXIT_OK


def cmd_export(args) -> int:
    from slamcore.record.export import export_tum

    n = export_tum(args.log, args.output, args.topic)
    print(f"{args.output}: {n} poses of {args.topic} (TUM: t x y z qx qy qz qw; evo_ape tum GT {args.output})")
    return EXIT_OK


def cmd_recover(args) -> int:
    from slamcore.record.integrity import recover

    r = recover(args.log, args.output)
    print(f"{r['output']}: {r['messages']} messages, {r['metadata']} metadata and {r['attachments']} attachments "
          f"recovered from {r['path']} (copied up to {r['stopped']})")
    return EXIT_OK


def cmd_import(args) -> int:
    from slamcore.config import load_config
    from slamcore.record.importer import import_source

    overrides = [f"source.kind={args.kind.replace('-', '_')}", f"source.path={args.path}", *args.set]
    if args.robot is not None:
        overrides.append(f"source.robot={args.robot}")
    cfg = load_config(args.config, overrides)
    n = import_source(cfg, args.output)
    print(f"{args.output}: {n} steps from {args.kind} {args.path}")
    if args.config is None:
        print("imported with the default config's step grouping; to replay the run of a config, import with "
              "--config CONFIG (then `slamcore replay` uses it)")
    return EXIT_OK


def _run_options(r) -> None:
    """What `run` and `replay` share."""
    r.add_argument("-o", "--out", help="output folder: trajectory.tum, groundtruth.tum, summary.json, "
                   "config.yaml, trajectory.png, run.mcap (default: write nothing)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key (value read as YAML; repeatable)")
    r.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar (default: a bar on a terminal, else a plain line every 10 s)")
    r.add_argument("--json", action="store_true", help="print summary.json's content instead of the text")


def _add_run(sub) -> None:
    r = sub.add_parser("run", help="run FastSLAM 2.0 from a YAML config", parents=[COMMON])
    r.add_argument("config", help="YAML config (see configs/sim.yaml)")
    _run_options(r)
    r.set_defaults(func=cmd_run)


def _add_sweep(sub) -> None:
    sw = sub.add_parser("sweep", help="many runs as one command: configs x --grid values x seeds, with tables",
                        parents=[COMMON])
    sw.add_argument("configs", nargs="+", help="YAML configs")
    sw.add_argument("--seeds", default="1-10", help="seeds: 1-10, 1,3,5 or 1-3,7 (default 1-10)")
    sw.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2",
                    help="a key and its values; several --grid give their cartesian product")
    sw.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a key in every run")
    sw.add_argument("-o", "--out", required=True, help="folder of the sweep: one folder a run, sweep.csv, sweep.json")
    sw.add_argument("--jobs", type=int, default=2, help="local processes (default 2)")
    sw.add_argument("--ray", metavar="ADDRESS", help="run on Ray: auto (a local instance) or a cluster's address")
    sw.add_argument("--metric", action="append", metavar="KEY",
                    help="summary keys to tabulate (default: aligned and unaligned ATE, aligned map RMSE, "
                    "largest jump, wall time); the first is box-plotted")
    sw.add_argument("--over", type=float, help="count the runs whose first metric exceeds this")
    sw.add_argument("--keep-logs", action="store_true", help="keep each run's run.mcap and trajectory.png")
    sw.set_defaults(func=cmd_sweep)


def _add_replay(sub) -> None:
    rp = sub.add_parser("replay", help="re-run SLAM from the inputs recorded in a slamcore MCAP", parents=[COMMON])
    rp.add_argument("log", help="run.mcap of a run, or an imported dataset")
    rp.add_argument("--config", help="run with this config instead of the recorded one")
    _run_options(rp)
    rp.set_defaults(func=cmd_replay)


def _add_info(sub) -> None:
    inf = sub.add_parser("info", help="topics, message counts, time span and the recorded config of an MCAP",
                         parents=[COMMON])
    inf.add_argument("file", help="an MCAP file")
    inf.add_argument("--no-config", action="store_true", help="do not print the recorded config")
    inf.add_argument("--json", action="store_true", help="print it all as JSON")
    inf.add_argument("--verify", action="store_true", help="also say what was checked: info always reads the whole "
                     "file (every chunk's CRC, the data section's CRC and the digest of the recorded config; exit 2 "
                     "at the first damage)")
    inf.set_defaults(func=cmd_info)


def _add_recover(sub) -> None:
    rc = sub.add_parser("recover", help="rewrite what is readable of a truncated or damaged MCAP as a whole one",
                        parents=[COMMON])
    rc.add_argument("log", help="the damaged MCAP (a killed run's run.mcap)")
    rc.add_argument("-o", "--out", "--output", dest="output", required=True, help="MCAP file to write")
    rc.set_defaults(func=cmd_recover)


def _add_import(sub) -> None:
    im = sub.add_parser("import", help="convert a dataset folder into a slamcore MCAP", parents=[COMMON])
    im.add_argument("kind", help="source kind: utias, victoria-park, kitti, sim-camera, ...")
    im.add_argument("path", help="the dataset folder")
    im.add_argument("-o", "--out", "--output", dest="output", required=True, help="MCAP file to write")
    im.add_argument("--robot", type=int, help="robot number (UTIAS)")
    im.add_argument("--config", help="config whose source and model sections describe the data")
    im.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a config key (value read as YAML; repeatable)")
    im.set_defaults(func=cmd_import)


def _add_plot(sub) -> None:
    pl = sub.add_parser("plot", help="draw a run's figures again from its folder (trajectory.png, diagnostics.png)",
                        parents=[COMMON])
    pl.add_argument("run", help="a run's --out folder")
    pl.add_argument("-o", "--out", dest="output", help="folder to write the figures to (default: the run's)")
    pl.set_defaults(func=cmd_plot)


def _add_export(sub) -> None:
    ex = sub.add_parser("export", help="a pose topic of a slamcore MCAP as a TUM trajectory (evo reads it)",
                        parents=[COMMON])
    ex.add_argument("log", help="a slamcore MCAP (a run's run.mcap)")
    ex.add_argument("-o", "--out", "--output", dest="output", required=True, help="TUM file to write")
    ex.add_argument("--topic", default="/slam/pose",
                    help="the poses to write: /slam/pose (the estimate, default), /ground_truth/pose, or any "
                    "PoseInFrame, PosesInFrame (the last pose of each message: /slam/path) or FrameTransform "
                    "topic (/tf: map -> base_link); other topics are refused, naming those the log can export")
    ex.set_defaults(func=cmd_export)


def _add_plugins(sub) -> None:
    pl = sub.add_parser("plugins", help="list plugins, their backends and whether they can run here",
                        parents=[COMMON])
    pl.add_argument("--json", action="store_true", help="print it all as JSON")
    pl.set_defaults(func=cmd_plugins)


def _add_eval(sub) -> None:
    e = sub.add_parser("eval", help="ATE and RPE of a TUM trajectory against another", parents=[COMMON])
    e.add_argument("estimate", help="TUM trajectory to score (a run's trajectory.tum)")
    e.add_argument("groundtruth", nargs="?", help="TUM ground truth (optional with --relations)")
    e.add_argument("--relations", help="a .relations file (Kuemmerle et al. 2009): its translational and rotational "
                   "errors")
    e.add_argument("--align", action="store_true", help="SE(2)-align the estimate to the ground truth first")
    e.add_argument("--max-dt", type=_positive_float, default=0.02, help="largest time difference of matched poses [s]")
    e.add_argument("--delta", type=_positive_int, default=1, help="RPE step in poses (all pairs i, i+delta: evo_rpe's "
                   "--all_pairs --delta_unit f)")
    e.add_argument("--point", type=_point, metavar="X,Y", help="move the estimate to this vehicle-fixed point "
                   "[m] first (x forward, y left): where the ground truth measures the vehicle, such as a GPS "
                   "antenna; groundtruth.tum's header names it")
    e.add_argument("--interpolate", action="store_true", help="interpolate the estimate at the ground truth's "
                   "times (inside its span) instead of pairing poses nearest in time: how summary.json scores a "
                   "ground truth of its own times (GPS)")
    e.add_argument("--json", action="store_true", help="print the figures as JSON")
    e.set_defaults(func=cmd_eval)


def _add_conformance(sub) -> None:
    c = sub.add_parser("conformance", help="check a backend block by block against the reference",
                       parents=[COMMON])
    c.add_argument("backend", help="backend name (`slamcore plugins` lists them)")
    c.add_argument("--seed", type=int, default=0, help="seed of the random cases (0)")
    c.add_argument("--rtol", type=_positive_float, default=1e-4, help="largest relative error that passes")
    c.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="a backend option, as backends.options.NAME.KEY in a config (repeatable; value read as YAML)")
    c.add_argument("--mode", help="the backend's mode, as --option mode=MODE (opengl: compute, fragment)")
    c.add_argument("--particles", type=_positive_int, default=64, help="particles of the random cases (64)")
    c.add_argument("--json", action="store_true", help="print the results as JSON")
    c.set_defaults(func=cmd_conformance)


def _add_bench(sub) -> None:
    b = sub.add_parser("bench", help="per-block times in the layout of the paper's Table 1", parents=[COMMON])
    b.add_argument("--backends", type=_csv, default=["numpy"], help="comma-separated backends to time (numpy)")
    b.add_argument("--particles", type=_csv_ints, default=[16, 256, 1024, 4096],
                   help="comma-separated particle counts (16,256,1024,4096)")
    b.add_argument("--steps", type=_positive_int, default=100, help="steps a repeat (100)")
    b.add_argument("--repeats", type=_positive_int, default=3, help="repeats of each cell; the table gives medians (3)")
    b.add_argument("--sync", choices=["block", "step"], default="block",
                   help="backends.sync: block (each block finished and timed whole, Table 1) or step (finished once "
                        "a step; device backends add their own kernel time and the host's share)")
    b.add_argument("--config", help="base YAML config (default: the built-in simulator)")
    b.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a key of the base config (repeatable)")
    b.add_argument("--json", help="write the records to this file")
    b.add_argument("--plot", help="write the paper's Figures 2-5 (time, speedup, CPP against particles) to this PNG")
    b.add_argument("--baseline",
                   help="the backend speedups are measured against (default: the first that is a CPU baseline, "
                        "such as cpu_mp, else the first)")
    b.add_argument("--from-json", action="append", default=[], metavar="FILE",
                   help="plot these saved records instead of running (repeatable)")
    b.set_defaults(func=cmd_bench)


USES_PLUGINS = {"run", "replay", "sweep", "import", "plugins", "conformance", "bench"}


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="slamcore", description="FastSLAM 2.0 with pluggable compute backends")
    p.add_argument("--version", action=VersionAction, help="print the version")
    p.add_argument("--debug", action="store_true", help="show tracebacks (also after the command)")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_run(sub)
    _add_replay(sub)
    _add_sweep(sub)
    _add_info(sub)
    _add_import(sub)
    _add_export(sub)
    _add_recover(sub)
    _add_plot(sub)
    _add_plugins(sub)
    _add_eval(sub)
    _add_conformance(sub)
    _add_bench(sub)
    return p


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
        parser = build_parser()
        args = parser.parse_args(argv)
    except KeyboardInterrupt:
        return _interrupted()
    try:
        if args.command in USES_PLUGINS:
            from slamcore.plugins import get_registry

            for line in get_registry().clashes:  # a name a plugin could not take: one line each, every command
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

__all__ = ["EXIT_INTERRUPTED", "EXIT_OK", "EXIT_RUNTIME", "EXIT_USAGE", "main"]
