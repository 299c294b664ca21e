"""The benchmark's table and JSON records (their layout and arithmetic, not the times themselves)."""

import json

import pytest

from slamcore.bench import cpu_clock_hz
from slamcore.state import set_bytes


def test_bench_prints_table1_and_writes_records(cli, tmp_path):
    out = tmp_path / "b.json"
    r = cli("bench", "--backends", "numpy", "--particles", "16,32", "--steps", "5", "--repeats", "2",
            "--json", str(out))
    assert r.returncode == 0, r.stderr
    rows = {}
    for line in r.stdout.splitlines():
        if line.strip():
            rows.setdefault(line.split()[0], line.split()[1:])
    for row in ("FB1", "assoc", "FB2", "FB3", "FB4", "FB5", "Total", "CPP"):
        assert row in rows, row
    records = json.loads(out.read_text())
    assert {tuple(sorted(rec)) for rec in records} == {
        ("backend", "block", "bytes_per_step", "chunk", "chunks", "clock_hz", "launches_per_step", "median_ms",
         "particles", "resample_bytes_per_step", "resample_device_ms_per_step", "steps", "sync")}
    assert {(rec["chunk"], rec["chunks"]) for rec in records} == {(1, 0)}  # under sync: block no chunk forms
    for m in (16, 32):
        # FB5's bytes: every persistent field but the weights, read and written (numpy: float64, 64 landmarks)
        lw = m * 8
        assert {rec["resample_bytes_per_step"] for rec in records if rec["particles"] == m} == {
            2 * (set_bytes(m, 64) - lw)}
        assert {rec["resample_device_ms_per_step"] for rec in records} == {None}  # numpy reports no device time
        cell = {rec["block"]: rec["median_ms"] for rec in records if rec["particles"] == m}
        assert set(cell) >= {"FB1", "association", "FB2", "FB3", "FB4", "FB5", "total"}
        assert all(rec["steps"] == 5 and rec["backend"] == "numpy" for rec in records)
        hz, _ = cpu_clock_hz()
        cpp = hz * cell["total"] * 1e-3 / 5 / m
        column = 0 if m == 16 else 1
        assert abs(float(rows["CPP"][column]) - cpp) <= 1 + 1e-6 * cpp


def test_bench_rejects_an_unknown_backend(cli):
    r = cli("bench", "--backends", "cuda", "--particles", "16", "--steps", "2")
    assert r.returncode == 2 and "unknown backend 'cuda'" in r.stderr


def test_bench_draws_the_papers_figures_from_saved_records(cli, tmp_path):
    out = tmp_path / "b.json"
    assert cli("bench", "--backends", "numpy", "--particles", "16,32", "--steps", "3", "--repeats", "1",
               "--json", str(out)).returncode == 0
    png = tmp_path / "fig.png"
    r = cli("bench", "--from-json", str(out), "--plot", str(png))
    assert r.returncode == 0, r.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    r = cli("bench", "--from-json", str(out), "--plot", str(png), "--baseline", "nosuch")
    assert r.returncode == 2 and "--baseline nosuch: no records of that backend" in r.stderr


def test_bench_prints_each_columns_speedup_over_cpu_mp(cli, tmp_path):
    out = tmp_path / "b.json"
    r = cli("bench", "--backends", "numpy,cpu_mp", "--particles", "16", "--steps", "3", "--repeats", "1",
            "--json", str(out))
    assert r.returncode == 0, r.stderr
    rows: dict[str, list[str]] = {}
    for line in r.stdout.splitlines():
        if line.strip():
            rows.setdefault(line.split()[0], line.split()[1:])
    total = {rec["backend"]: rec["median_ms"] for rec in json.loads(out.read_text()) if rec["block"] == "total"}
    speedup = rows["x"][1:]  # "x cpu_mp" then one value a column, printed to 0.01
    assert abs(float(speedup[0]) - total["cpu_mp"] / total["numpy"]) <= 0.005 + 1e-9 and float(speedup[1]) == 1.0


def test_the_wall_time_holds_every_timed_part(cli, tmp_path):
    """The blocks' and transfers' times (the estimate's download included) are each timed inside a step or its
    estimate, so one run's wall time is at least their sum. At 4096 particles OpenGL reduces the estimate on the
    GPU after each step, a tenth of the step's time on llvmpipe: a wall time without it reads below the sum."""
    out = tmp_path / "b.json"
    r = cli("bench", "--backends", "opengl-compute", "--particles", "4096", "--steps", "20", "--repeats", "1",
            "--json", str(out))
    assert r.returncode == 0, r.stderr
    ms = {rec["block"]: rec["median_ms"] for rec in json.loads(out.read_text())}
    assert ms["transfer"] > 0 and ms["wall"] >= ms["total"]


def test_bench_names_a_backend_mode(cli):
    r = cli("bench", "--backends", "opengl-vertex", "--particles", "16", "--steps", "3", "--repeats", "1")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "backends.options.opengl.mode: Input should be 'compute' or 'fragment'" in r.stderr
    r = cli("bench", "--backends", "opengl-fragment", "--particles", "16", "--steps", "3", "--repeats", "1")
    assert r.returncode == 0 and "opengl-fragment 16" in r.stdout, r.stderr


def test_step_sync_reports_the_device_time_and_the_hosts_share(cli, tmp_path):
    """With backends.sync: step, OpenCL's profiling events give each block's kernel time: never more than the
    step's wall time, and their difference is the host's share a step."""
    pytest.importorskip("pyopencl")
    out = tmp_path / "bench.json"
    r = cli("bench", "--backends", "opencl", "--particles", "64", "--steps", "5", "--repeats", "1", "--sync", "step",
            "--json", str(out))
    assert r.returncode == 0, r.stderr
    ms = {rec["block"]: rec["median_ms"] for rec in json.loads(out.read_text())}
    assert 0 < ms["device"] < ms["wall"]
    rows = {line.split()[0]: line.split() for line in r.stdout.splitlines() if line.strip()}
    host_us = 1e3 * (ms["wall"] - ms["device"]) / 5
    assert abs(float(rows["host/step"][2]) - host_us) <= 0.05 + 1e-9  # the table prints it to 0.1 us


def test_fb5_bandwidth_is_its_gathers_bytes_over_its_time_only_when_pipelined():
    """Pipelined, FB5's gathers copy every particle each step, so bytes over its median step's device time is a
    bandwidth; synchronised, the median step holds no gather (FB5 gathers only when it resamples): no figure."""
    from slamcore.bench import BenchCell

    def cell(sync: str) -> BenchCell:
        return BenchCell("opencl", 4096, 100, {}, 0.0, 0.0, 0.0, sync=sync, resample_bytes=19_398_656,
                         resample_device_ms=0.151)

    assert cell("step").resample_gbps == pytest.approx(19_398_656 / 0.151e-3 / 1e9)  # 128.5 GB/s
    assert cell("block").resample_gbps is None
