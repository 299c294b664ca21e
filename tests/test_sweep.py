"""`slamcore sweep` end to end on the local pool and on a real local Ray instance."""

import csv
import json
import os

import numpy as np
import pytest

from slamcore import sweep
from slamcore.config import load_config
from slamcore.errors import ConfigError
from slamcore.run import run

SHORT = ["steps=40", "filter.particles=20"]


def test_seeds_and_grid_parse_as_written():
    assert sweep.parse_seeds("1-3,7,2") == [1, 2, 3, 7]
    assert sweep.parse_seeds("5") == [5]
    for bad in ("3-1", "a", "1-"):
        with pytest.raises(ConfigError, match="--seeds"):
            sweep.parse_seeds(bad)
    assert sweep.parse_grid(["filter.particles=100,1000", "motion.scale=[0.9,0.89],[1,1]"]) == [
        ("filter.particles", ["100", "1000"]), ("motion.scale", ["[0.9,0.89]", "[1,1]"])]
    with pytest.raises(ConfigError, match="--grid"):
        sweep.parse_grid(["filter.particles"])


def test_group_table_statistics_are_the_quantiles_of_the_rows():
    vals = [0.1, 0.4, 0.2, 0.9, 0.3]
    rows = [{"group": "g", "status": "ok", "m": v} for v in vals] + [{"group": "g", "status": "failed", "m": None}]
    (entry,) = sweep.group_table(rows, ["m"], over=0.35)
    assert entry["runs"] == 6 and entry["failed"] == 1 and entry["over"] == 2
    assert entry["m"]["median"] == 0.3 and entry["m"]["worst"] == 0.9
    assert entry["m"]["q1"] == pytest.approx(0.2) and entry["m"]["q3"] == pytest.approx(0.4)


def test_a_bad_key_stops_the_sweep_before_anything_runs(cli, tmp_path):
    r = cli("sweep", "configs/sim.yaml", "--seeds", "1-2", "--grid", "filter.particlez=10,20",
            "--out", str(tmp_path / "s"))
    assert r.returncode == 2, r.stderr
    assert "filter.particlez" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "s").exists()


def test_a_bad_sink_option_stops_the_sweep_before_anything_runs(cli, tmp_path):
    """A sink's options are checked when the sweep is planned, as the core's keys are: a key its Options lacks, a
    sink no plugin registered, a value that is no mapping."""
    for setting, says in [("output.sinks.mcap.particles_evry=2", "unknown key 'output.sinks.mcap.particles_evry'"),
                          ("output.sinks.nope.every=2", "unknown sink 'nope'"),
                          ("output.sinks.mcap=5", "output.sinks.mcap: give the sink's options as a mapping"),
                          ("output.sinks.live.enabled=true", "a sweep's runs cannot share one live view")]:
        r = cli("sweep", "configs/sim.yaml", "--seeds", "1-2", "--set", setting, "--out", str(tmp_path / "s"))
        assert r.returncode == 2 and says in r.stderr and "Traceback" not in r.stderr, (setting, r.stderr)
        assert not (tmp_path / "s").exists()


def test_local_sweep_writes_every_run_resumes_and_records_failures(cli, tmp_path):
    out = tmp_path / "s"
    # map_capacity=1 with map_full=error fails at run time (validates, then the map overflows): a failed row
    args = ("sweep", "configs/sim.yaml", "--seeds", "1-2", "--grid", "filter.map_capacity=1,64",
            "--set", "filter.map_full=error", *sum((["--set", s] for s in SHORT), []), "--out", str(out),
            "--over", "0.01")
    r = cli(*args)
    assert r.returncode == 1, r.stderr  # a failed run makes the sweep's exit 1; the others still ran
    assert "4 runs, 0 already done, 4 to run" in r.stdout
    with open(out / "sweep.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4
    failed = [row for row in rows if row["status"] == "failed"]
    assert {row["filter.map_capacity"] for row in failed} == {"1"} and len(failed) == 2
    assert all("map" in row["error"] for row in failed)
    assert (out / "sweep.png").stat().st_size > 0 and "| sim filter.map_capacity=64 | 2 | 0 |" in r.stdout
    # every ok row is the run's own summary.json, and the run is what `slamcore run` gives for that seed
    for row in rows:
        if row["status"] != "ok":
            continue
        summary = json.loads((out / "sim__filter.map_capacity=64" / f"seed-{row['seed']}" / "summary.json")
                             .read_text())
        assert float(row["ate_rmse_m"]) == pytest.approx(summary["ate_rmse_m"], rel=1e-12)
        cfg = load_config("configs/sim.yaml", [*SHORT, "filter.map_capacity=64", f"seed={row['seed']}",
                                               "output.sinks.plot=false", "output.sinks.mcap=false"])
        assert run(cfg).summary.ate_rmse_m == pytest.approx(summary["ate_rmse_m"], rel=1e-12)
    # a second sweep keeps the finished runs and tries the failed ones again
    again = cli(*args)
    assert "4 runs, 2 already done, 2 to run" in again.stdout
    # a changed override is a different run
    changed = cli(*[a if a != "steps=40" else "steps=41" for a in args])
    assert "0 already done, 4 to run" in changed.stdout


def test_ray_sweep_gives_the_local_rows(tmp_path):
    if os.environ.get("CI"):
        import ray
    else:
        ray = pytest.importorskip("ray")
    cfgs = ["configs/sim.yaml"]
    local_jobs = sweep.plan(cfgs, [1, 2], [], SHORT, tmp_path / "local")
    ray_jobs = sweep.plan(cfgs, [1, 2], [], SHORT, tmp_path / "ray")
    local, _ = sweep.sweep(local_jobs, tmp_path / "local", sweep.local_executor(1), ["ate_rmse_m"], report=str)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        on_ray, _ = sweep.sweep(ray_jobs, tmp_path / "ray", sweep.ray_executor("auto"), ["ate_rmse_m"],
                                report=str)
    finally:
        ray.shutdown()
    assert [r["status"] for r in on_ray] == ["ok", "ok"]
    np.testing.assert_allclose([r["ate_rmse_m"] for r in on_ray], [r["ate_rmse_m"] for r in local], rtol=1e-12)
    assert (tmp_path / "ray" / "sweep.json").exists()
