"""`slamcore sweep`: configs x `--grid` values x seeds as one command (docs/architecture.md, "Sweeps").

Each job is one `slamcore run` into its own folder, run by a local process pool or on Ray through the same
function (`run_job`), which turns every failure into a row; the rows become sweep.csv, sweep.json, a table per
group and a box plot. A job already finished with the same config content and overrides is skipped.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import itertools
import json
import os
import re
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from slamcore.errors import ConfigError

JOB_FILE = "job.json"
#: a sweep's runs skip the plot, the log and a laser run's occupancy grid (as long as the filter again) unless
#: --keep-logs
LIGHT = ("output.sinks.plot.enabled=false", "output.sinks.mcap.enabled=false", "output.sinks.grid.enabled=false")
DEFAULT_METRICS = ("ate_se2_aligned_rmse_m", "ate_rmse_m", "map_se2_aligned_rmse_m", "max_jump_m", "wall_s")


#: The most jobs one sweep plans (issue 27, rule 7): configs x grid points x seeds beyond it are refused in one
#: line before anything is planned, so `--seeds 1-100000000` or a huge grid costs nothing (split such a sweep).
MAX_JOBS = 10_000


def _too_many(count: int, what: str) -> ConfigError:
    return ConfigError(f"{what} make {count} jobs, more than a sweep plans ({MAX_JOBS}); split it into sweeps of "
                       "fewer seeds or grid values")


def parse_seeds(text: str) -> list[int]:
    """`1-10`, `1,3,5` or `1-3,7`: the seeds, in order, without repeats; more than MAX_JOBS seeds is one line
    (counted from the ranges, before any is expanded)."""
    ranges: list[tuple[int, int]] = []
    for part in (p.strip() for p in text.split(",")):
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", part)
        if not m:
            raise ConfigError(f"--seeds: {part!r} is not a seed or a range like 1-10")
        lo, hi = int(m[1]), int(m[2] or m[1])
        if hi < lo:
            raise ConfigError(f"--seeds: the range {part!r} is empty; write it low-high")
        ranges.append((lo, hi))
    count = sum(hi - lo + 1 for lo, hi in ranges)
    if count > MAX_JOBS:
        raise _too_many(count, f"--seeds {text}")
    seen: set[int] = set()
    seeds = []
    for lo, hi in ranges:
        for s in range(lo, hi + 1):
            if s not in seen:
                seen.add(s)
                seeds.append(s)
    return seeds


def split_values(text: str) -> list[str]:
    """Comma-separated values, commas inside brackets kept: `a=[1,2],[3,4]` -> `[1,2]`, `[3,4]`."""
    out, depth, cur = [], 0, ""
    for ch in text:
        depth += ch in "[{"
        depth -= ch in "]}"
        if ch == "," and depth == 0:
            out.append(cur)
            cur = ""
        else:
            cur += ch
    return [v.strip() for v in [*out, cur] if v.strip()]


def parse_grid(items: Iterable[str]) -> list[tuple[str, list[str]]]:
    """`key=v1,v2` items into (key, values), in the order given."""
    grid = []
    for item in items:
        key, sep, values = item.partition("=")
        if not sep or not key.strip() or not split_values(values):
            raise ConfigError(f"--grid {item!r}: expected key.path=value1,value2,...")
        grid.append((key.strip(), split_values(values)))
    return grid


@dataclass(frozen=True)
class Job:
    """One run of a sweep: a config, its group's overrides (fixed and grid), a seed and its folder."""

    config: str
    overrides: tuple[str, ...]
    grid: tuple[tuple[str, str], ...]
    seed: int
    out: str
    cwd: str = field(default_factory=os.getcwd)

    @property
    def group(self) -> str:
        return group_name(self.config, self.grid)

    def fingerprint(self) -> str:
        """What decides whether a finished job can be kept: the config file's content and every override."""
        text = Path(self.config).read_bytes() if Path(self.config).is_file() else b""
        h = hashlib.sha256(text)
        h.update(json.dumps([list(self.overrides), self.seed]).encode())
        return h.hexdigest()

    def all_overrides(self) -> list[str]:
        return [*self.overrides, *(f"{k}={v}" for k, v in self.grid), f"seed={self.seed}"]


def group_name(config: str, grid: Iterable[tuple[str, str]]) -> str:
    return " ".join([Path(config).stem, *(f"{k}={v}" for k, v in grid)])


def folder_name(config: str, grid: Iterable[tuple[str, str]]) -> str:
    """A group's folder: its name with characters that are awkward in paths replaced."""
    return re.sub(r"[^A-Za-z0-9._=+-]+", "_", "__".join([Path(config).stem, *(f"{k}={v}" for k, v in grid)]))


def plan(configs: list[str], seeds: list[int], grid: list[tuple[str, list[str]]], fixed: list[str], out: Path,
         keep_logs: bool = False) -> list[Job]:
    """Every job of the sweep, each validated (a bad key stops the sweep before anything runs); more than
    MAX_JOBS is one line before any is planned."""
    from slamcore.config import load_config
    from slamcore.plugins import get_registry
    from slamcore.session import check_sink_options
    from slamcore.sinks.mcap import LiveSink

    count = len(configs) * len(seeds) * int(np.prod([len(v) for _, v in grid], dtype=object))
    if count > MAX_JOBS:
        raise _too_many(count, f"{len(configs)} configs x {' x '.join(str(len(v)) for _, v in grid) or 1} grid "
                        f"points x {len(seeds)} seeds")
    base = [*(() if keep_logs else LIGHT), *fixed]
    keys = [k for k, _ in grid]
    jobs = []
    for config in configs:
        for values in itertools.product(*(v for _, v in grid)):
            point = tuple(zip(keys, values, strict=True))
            for seed in seeds:
                job = Job(config, tuple(base), point, seed, str(out / folder_name(config, point) / f"seed-{seed}"))
                cfg = load_config(config, job.all_overrides())
                check_sink_options(cfg, get_registry())
                if LiveSink.options_in(cfg).enabled:
                    raise ConfigError(f"{config}: output.sinks.live is on, but a sweep's runs cannot share one "
                                      "live view; leave it out (--set output.sinks.live.enabled=false) and watch "
                                      "one run with `slamcore run --live`")
                jobs.append(job)
    return jobs


def done(job: Job) -> dict[str, Any] | None:
    """The row of a job that finished before with the same fingerprint, in a folder slamcore marked, else None."""
    from slamcore.outdir import RUN_MARK, is_marked

    if not is_marked(job.out, RUN_MARK):
        return None
    try:
        rec = json.loads((Path(job.out) / JOB_FILE).read_text())
    except (OSError, ValueError):
        return None
    if rec.get("fingerprint") == job.fingerprint() and rec.get("row", {}).get("status") == "ok":
        return rec["row"]
    return None


def flatten(summary: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in summary.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = v
    return out


def run_job(job: Job) -> dict[str, Any]:
    """Run one job into its folder and return its row; never raises (a failure is a row with its error line)."""
    from slamcore.config import load_config
    from slamcore.errors import SlamcoreError
    from slamcore.outdir import RUN_MARK, claim_folder, in_marked, write_output
    from slamcore.run import run

    os.chdir(job.cwd)  # relative config and data paths mean what they meant where the sweep started
    row: dict[str, Any] = {"group": job.group, "config": job.config, **dict(job.grid), "seed": job.seed,
                           "out": job.out, "status": "ok", "error": None}
    try:
        cfg = load_config(job.config, job.all_overrides())
        result = run(cfg, job.out, progress=False, owned=True)
        row.update(flatten(result.summary.dump()))
        row["status"] = "ok" if not result.interrupted else "failed"
    except (SlamcoreError, OSError) as exc:
        row.update(status="failed", error=str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
    except Exception as exc:  # a bug or a plugin's failure: still one row, never the sweep's end
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}".splitlines()[0])
    try:  # into the run's folder, or a new one marked as a run's: never into a folder of the user's
        claim_folder(job.out, RUN_MARK, "a sweep's job folder")
        write_output(Path(job.out) / JOB_FILE, in_marked(RUN_MARK), json.dumps(
            {"job": asdict(job), "fingerprint": job.fingerprint(), "row": row}, indent=1, default=str))
    except (SlamcoreError, OSError):
        pass  # (the row says why the run did not run; nothing to keep in the folder)
    return row


def local_executor(jobs: int) -> Callable[[list[Job], Callable[[dict], None]], list[dict]]:
    """Run jobs on a pool of `jobs` processes (spawned: no backend state is inherited), in order of completion.

    Signals (`slamcore.signals`): the workers ignore Ctrl-C, SIGTERM and SIGHUP except while a run steps, when
    the run's own `StopRequests` stops it after its step with its outputs written. When the sweep is interrupted
    (Ctrl-C to the terminal's whole group, or a signal to this process alone), no further job is started (no
    more than `jobs` are handed to the pool at a time, so none waits in its queue), the running ones are sent
    SIGINT and given STOP_WAIT_S to finish, and the command prints one line (exit 130): no traceback from the
    workers."""
    def execute(todo: list[Job], report: Callable[[dict], None]) -> list[dict]:
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

        from slamcore.signals import ignore_stop_signals, worker_context

        rows = []
        pool = ProcessPoolExecutor(jobs, mp_context=worker_context(), initializer=ignore_stop_signals)
        try:
            waiting = iter(todo)
            running = {pool.submit(run_job, j) for j in itertools.islice(waiting, jobs)}
            while running:
                done, running = wait(running, return_when=FIRST_COMPLETED)
                for fut in done:
                    rows.append(fut.result())
                    report(rows[-1])
                    following = next(waiting, None)
                    if following is not None:
                        running.add(pool.submit(run_job, following))
        except BaseException:
            _stop_pool(pool)
            raise
        pool.shutdown()
        return rows
    return execute


STOP_WAIT_S = 30.0  # an interrupted sweep's running jobs get this long to finish their step and write their folder


def _stop_pool(pool) -> None:
    """Cancel the jobs not started, ask the running ones to stop (SIGINT: each run ends after its step, writing
    its outputs) and wait for them, STOP_WAIT_S at most, then kill what is left."""
    import signal
    import time

    procs = list(getattr(pool, "_processes", {}).values())  # (the executor's own record of its workers)
    pool.shutdown(wait=False, cancel_futures=True)
    deadline = time.monotonic() + STOP_WAIT_S
    while time.monotonic() < deadline and any(p.is_alive() for p in procs):
        for p in procs:  # again every second: a job handed over just before the signal has started since
            with contextlib.suppress(OSError, ValueError, AttributeError):
                if p.is_alive():
                    os.kill(p.pid, signal.SIGINT)
        for p in procs:
            p.join(max(0.0, min(1.0, deadline - time.monotonic())))
    for p in procs:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            if p.is_alive():
                p.kill()


def ray_executor(address: str) -> Callable[[list[Job], Callable[[dict], None]], list[dict]]:
    """Run jobs as Ray tasks (one CPU each): `auto` starts or joins a local instance, else the cluster at
    `address`."""
    try:
        import ray
    except ImportError:
        raise ConfigError("--ray needs Ray: pip install -e \".[ray]\" (or pip install ray)") from None

    def execute(todo: list[Job], report: Callable[[dict], None]) -> list[dict]:
        started = not ray.is_initialized()
        if started:
            ray.init(address=None if address == "auto" else address, ignore_reinit_error=True,
                     log_to_driver=False, include_dashboard=False)
        task = ray.remote(num_cpus=1)(run_job)
        pending, rows = [task.remote(j) for j in todo], []
        try:
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                rows.append(ray.get(ready[0]))
                report(rows[-1])
        finally:
            if started:
                ray.shutdown()
        return rows
    return execute


def quantiles(values: list[float]) -> dict[str, float]:
    a = np.asarray(values, float)
    return {"median": float(np.median(a)), "q1": float(np.percentile(a, 25)), "q3": float(np.percentile(a, 75)),
            "worst": float(a.max()), "best": float(a.min())}


def group_table(rows: list[dict], metrics: list[str], over: float | None) -> list[dict[str, Any]]:
    """Per group and metric: runs, failures, median, quartiles, worst, and runs above `over` (first metric)."""
    table = []
    for group in dict.fromkeys(r["group"] for r in rows):
        mine = [r for r in rows if r["group"] == group]
        ok = [r for r in mine if r["status"] == "ok"]
        entry: dict[str, Any] = {"group": group, "runs": len(mine), "failed": len(mine) - len(ok)}
        for i, m in enumerate(metrics):
            vals = [r[m] for r in ok if isinstance(r.get(m), (int, float)) and r[m] is not None]
            entry[m] = quantiles(vals) if vals else None
            if i == 0 and over is not None:
                entry["over"] = sum(v > over for v in vals)
        table.append(entry)
    return table


def markdown(table: list[dict[str, Any]], metrics: list[str], over: float | None) -> str:
    """The group table as markdown: median [q1, q3] and worst of each metric."""
    head = ["group", "runs", "failed", *(f"{m} median [q1, q3] / worst" for m in metrics)]
    if over is not None:
        head.append(f"{metrics[0]} > {over:g}")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for e in table:
        cells = [e["group"], str(e["runs"]), str(e["failed"])]
        for m in metrics:
            q = e[m]
            cells.append("-" if q is None else f"{q['median']:.3f} [{q['q1']:.3f}, {q['q3']:.3f}] / {q['worst']:.3f}")
        if over is not None:
            cells.append(str(e.get("over", 0)))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_outputs(out: Path, rows: list[dict], table: list[dict], text: str, metric: str) -> None:
    """sweep.csv, sweep.json, sweep.md and sweep.png (box plots of `metric` per group), in the sweep's marked
    folder (`slamcore.outdir.write_output`: each whole or absent, never through a link)."""
    import io

    from slamcore.outdir import SWEEP_MARK, in_marked, write_output

    ours = in_marked(SWEEP_MARK)
    keys = list(dict.fromkeys(k for r in rows for k in r))
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, keys)
    w.writeheader()
    w.writerows(rows)
    write_output(out / "sweep.csv", ours, buf.getvalue())
    write_output(out / "sweep.json", ours, json.dumps({"rows": rows, "groups": table}, indent=1, default=str))
    write_output(out / "sweep.md", ours, text + "\n")
    groups = [e["group"] for e in table]
    data = [[r[metric] for r in rows if r["group"] == g and r["status"] == "ok" and r.get(metric) is not None]
            for g in groups]
    if not any(data):
        return
    try:
        import matplotlib
    except ImportError:  # a machine with slamcore installed without its dependencies (a GPU host): tables only
        return

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(max(4.0, 1.2 * len(groups) + 2), 4.5))
    ax.boxplot([d or [np.nan] for d in data], whis=(0, 100))
    ax.set_xticks(range(1, len(groups) + 1), [g.replace(" ", "\n") for g in groups], fontsize=7)
    ax.set_ylabel(metric)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    try:
        write_output(out / "sweep.png", ours, lambda f: fig.savefig(f, format="png", dpi=120))
    finally:
        plt.close(fig)


def sweep(jobs: list[Job], out: Path, execute: Callable, metrics: list[str], over: float | None = None,
          report: Callable[[str], None] = print) -> tuple[list[dict], str]:
    """Run the jobs not done yet, then write and return the rows of all of them and the printed table. `out` must
    be new, empty or an earlier sweep's (`slamcore.outdir.claim_folder`: marked `.slamcore-sweep`)."""
    from slamcore.outdir import SWEEP_MARK, claim_folder

    claim_folder(out, SWEEP_MARK, "--out")
    rows: dict[str, dict] = {}
    todo = []
    for job in jobs:
        row = done(job)
        if row is None:
            todo.append(job)
        else:
            rows[job.out] = row
    report(f"sweep: {len(jobs)} runs, {len(jobs) - len(todo)} already done, {len(todo)} to run")

    def progress(row: dict) -> None:
        rows[row["out"]] = row
        figure = row.get(metrics[0])
        what = f"{metrics[0]} {figure:.3f}" if isinstance(figure, float) else (row["error"] or "")
        report(f"[{len(rows)}/{len(jobs)}] {row['group']} seed {row['seed']}: {row['status']} {what}")

    if todo:
        execute(todo, progress)
    ordered = [rows[j.out] for j in jobs]
    table = group_table(ordered, metrics, over)
    text = markdown(table, metrics, over)
    write_outputs(out, ordered, table, text, metrics[0])
    return ordered, text


__all__ = ["MAX_JOBS", "Job", "group_table", "local_executor", "markdown", "parse_grid", "parse_seeds", "plan",
           "ray_executor", "run_job", "sweep"]
