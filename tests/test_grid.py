"""The occupancy grid sink (`output.sinks.grid`, slamcore/sinks/grid.py): a wall of known place ray-cast into
cells that are exactly the wall's and free before it, map.yaml/map.pgm as map_server reads them, a real laser
run's map."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

from slamcore.sinks.grid import (
    FREE,
    FREE_THRESH,
    OCCUPIED,
    OCCUPIED_THRESH,
    UNKNOWN,
    Grid,
    GridOptions,
    endpoint_fraction,
    map_yaml,
    occupancy_grid,
    pgm_bytes,
    shown_pixels,
)
from slamcore.sources.base import Scan

WALL_X = 2.025  # a wall at x = 2.025 m: mid-cell for a 0.05 m grid, so no return falls on a cell's edge
RES = 0.05


def wall_scans(n: int = 3) -> tuple[list[Scan], np.ndarray]:
    """`n` scans from the origin facing +x, 91 beams over +-40 deg, each ending on the wall x = WALL_X."""
    a = np.linspace(-math.radians(40), math.radians(40), 91)
    scan = Scan(0.0, WALL_X / np.cos(a), float(a[0]), float(a[-1]))
    return [scan] * n, np.zeros((n, 3))


def read_pgm(data: bytes) -> np.ndarray:
    """A P5 PGM's image, comments skipped (an independent reader of the format)."""
    tokens, at = [], 0
    while len(tokens) < 4:
        line_end = data.index(b"\n", at)
        line, at = data[at:line_end], line_end + 1
        if not line.startswith(b"#"):
            tokens += line.split()
    assert tokens[0] == b"P5" and tokens[3] == b"255"
    w, h = int(tokens[1]), int(tokens[2])
    return np.frombuffer(data[at:at + w * h], np.uint8).reshape(h, w)


def test_wall_cells_are_exactly_occupied_and_free_before_it():
    scans, poses = wall_scans()
    opts = GridOptions(resolution_m=RES)
    grid = occupancy_grid(scans, poses, opts)
    a = np.linspace(scans[0].angle_min, scans[0].angle_max, 91)
    ends = np.column_stack([np.full(91, WALL_X), WALL_X * np.tan(a)])
    expected = {tuple(c) for c in np.floor((ends - grid.origin) / RES).astype(int)}
    wall_col = int(math.floor((WALL_X - grid.origin[0]) / RES))
    assert {c for c, _ in expected} == {wall_col}
    p = grid.probability()
    occupied = {(int(i), int(j)) for j, i in zip(*np.nonzero(p > 0.65), strict=True)}
    assert occupied == expected  # occupied exactly where the returns are, three hits each
    assert np.allclose(grid.log_odds[[j for _, j in expected], wall_col], 3 * opts.log_odds_occupied)
    # the sensor's row: every cell from the sensor's up to the wall is free, three beams' worth; beyond, unknown
    i0, j0 = np.floor((np.zeros(2) - grid.origin) / RES).astype(int)
    assert np.allclose(grid.log_odds[j0, i0:wall_col], 3 * opts.log_odds_free)
    assert not grid.log_odds[:, wall_col + 1:].any()
    assert not (p[:, :wall_col] > 0.5).any()  # nothing before the wall is occupied
    assert endpoint_fraction(grid, scans, poses, opts.max_range_m) == 1.0


def test_the_endpoint_fraction_counts_returns_on_occupied_cells():
    # beams at -45, 0 and 45 deg: on the grid's diagonals and axis, a farther beam's line crosses a nearer one's cell
    def scan(x: float) -> Scan:
        return Scan(0.0, x * np.array([math.sqrt(2), 1, math.sqrt(2)]), -math.pi / 4, math.pi / 4)

    near, far = scan(WALL_X), scan(WALL_X + 1)
    scans, poses = [near, far, far, far, far], np.zeros((5, 3))
    grid = occupancy_grid(scans, poses, GridOptions(resolution_m=RES))
    # the near wall's cells: one hit (+0.85), crossed by the far scans four times (-1.6): free; the far wall's
    # occupied; so 4 of the 5 scans' returns lie on occupied cells
    assert endpoint_fraction(grid, scans, poses, 15.0) == pytest.approx(0.8)
    assert endpoint_fraction(grid, [near], np.zeros((1, 3)), 15.0) == 0.0


def test_no_return_clears_to_max_range_and_marks_nothing():
    scan = Scan(0.0, np.array([np.inf, 20.0]), 0.0, math.pi / 2)  # +x no return, +y past max range
    grid = occupancy_grid([scan], np.zeros((1, 3)), GridOptions(resolution_m=0.1, max_range_m=1.03))
    assert not (grid.log_odds > 0).any()
    i0, j0 = np.floor(-np.array(grid.origin) / 0.1 + 1e-9).astype(int)  # the sensor's cell; the ends 10 cells on
    assert (grid.log_odds[j0, i0:i0 + 10] < 0).all() and (grid.log_odds[j0 + 1:j0 + 10, i0] < 0).all()
    assert grid.log_odds[j0, i0 + 10] == 0  # the cell at max range itself is the beam's end: not cleared


def test_map_yaml_and_pgm_read_back_as_map_server_reads_them():
    scans, poses = wall_scans(4)  # four passes: free cells reach p < free_thresh
    grid = occupancy_grid(scans, poses, GridOptions(resolution_m=RES))
    meta = yaml.safe_load(map_yaml(grid, "map.pgm"))
    assert meta["image"] == "map.pgm" and meta["resolution"] == RES and meta["negate"] == 0
    assert meta["origin"] == [grid.origin[0], grid.origin[1], 0.0]
    assert 0 < meta["free_thresh"] < meta["occupied_thresh"] < 1
    img = read_pgm(pgm_bytes(grid))
    assert img.shape == grid.log_odds.shape and set(np.unique(img)) == {OCCUPIED, FREE, UNKNOWN}
    # map_server: pixel (row r, column c) is the cell at origin + resolution * (c, height - 1 - r)
    rows, cols = np.nonzero(img == OCCUPIED)
    centres_x = meta["origin"][0] + (cols + 0.5) * RES
    centres_y = meta["origin"][1] + (img.shape[0] - 1 - rows + 0.5) * RES
    assert np.all(np.abs(centres_x - WALL_X) < RES / 2)
    a = np.linspace(scans[0].angle_min, scans[0].angle_max, 91)
    assert np.all(np.abs(centres_y[:, None] - WALL_X * np.tan(a)[None, :]).min(axis=1) < RES / 2)


CONFIGS = Path(__file__).parents[1] / "configs"
QUICK = ["--set", "output.sinks.mcap=false", "--set", "output.sinks.plot=false", "--no-progress"]


def run(config: str, out: Path, *sets: str) -> None:
    from slamcore.cli import main

    args = [a for s in sets for a in ("--set", s)]
    assert main(["run", str(CONFIGS / config), *args, *QUICK, "--out", str(out)]) in (0, None)


def test_a_run_without_scans_writes_no_map(tmp_path: Path):
    run("sim.yaml", tmp_path / "run", "steps=5")
    assert (tmp_path / "run" / "summary.json").exists() and not list((tmp_path / "run").glob("map.*"))


@pytest.mark.skipif(not os.environ.get("SLAMCORE_DATA"), reason="needs $SLAMCORE_DATA")
def test_without_best_path_the_map_is_drawn_from_the_estimate(tmp_path: Path):
    run("intel.yaml", tmp_path / "run", "steps=50", "output.best_path=false")
    assert "drawn from the estimate" in (tmp_path / "run" / "map.yaml").read_text()


@pytest.mark.skipif(not os.environ.get("SLAMCORE_DATA"), reason="needs $SLAMCORE_DATA")
def test_a_short_intel_run_writes_its_map(tmp_path: Path):
    out = tmp_path / "run"
    run("intel.yaml", out, "steps=300")
    meta = yaml.safe_load((out / "map.yaml").read_text())
    img = read_pgm((out / "map.pgm").read_bytes())
    assert img.shape[0] * img.shape[1] > 100 and meta["resolution"] == 0.05
    assert (out / "map.png").read_bytes().startswith(b"\x89PNG")
    text = (out / "map.yaml").read_text()
    assert "best particle's path" in text
    frac = float(text.split("returns on occupied cells: ")[1].split()[0])
    assert 0.5 < frac <= 1.0  # most returns land on walls the other scans agree on


@pytest.fixture(scope="module")
def aces_run(tmp_path_factory) -> Path:
    """ACES for 20 s (numpy) with its log: run.mcap, map.pgm, map.yaml."""
    from tests.conftest import dataset, need, run_cli

    clf = need(dataset("radish-raw", "aces.clf.bz2"))
    out = tmp_path_factory.mktemp("grid") / "run"
    r = run_cli("run", "configs/aces.yaml", "--set", f"source.path={clf}", "--set", "source.duration_s=20",
                "--set", "backends.default=numpy", "--set", "output.sinks.plot=false", "-o", str(out))
    assert r.returncode == 0, r.stderr
    return out


def _map_server(out: Path) -> tuple[np.ndarray, dict]:
    """map.pgm as map_server loads it in trinary mode (100 occupied, 0 free, -1 unknown), row 0 at the origin
    (the PGM's bottom row), and map.yaml."""
    img = read_pgm((out / "map.pgm").read_bytes())[::-1]
    occ = np.where(img == OCCUPIED, 100, np.where(img == FREE, 0, -1)).astype(np.int8)
    return occ, yaml.safe_load((out / "map.yaml").read_text())


def test_the_log_holds_map_pgm_as_a_foxglove_grid_on_map(aces_run: Path):
    from foxglove_schemas_protobuf.Grid_pb2 import Grid
    from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField

    from slamcore.record.reader import log_messages, open_log

    f, reader, summary = open_log(aces_run / "run.mcap")  # the summary section indexes /map: it came before it
    try:
        (channel, message), = log_messages(reader, aces_run / "run.mcap", ["/map"])
        assert summary.schemas[channel.schema_id].name == "foxglove.Grid"
        tf_times = [m.log_time for _, m in log_messages(reader, aces_run / "run.mcap", ["/tf"])]
    finally:
        f.close()
    grid = Grid.FromString(message.data)
    assert message.log_time == max(tf_times)  # at the last step
    (field,) = grid.fields
    assert (field.name, field.offset, field.type) == ("pixel", 0, PackedElementField.UINT8)
    assert grid.frame_id == "map" and grid.cell_stride == 1 and grid.row_stride == grid.column_count
    cells = np.frombuffer(grid.data, np.uint8).reshape(-1, grid.column_count)
    img = read_pgm((aces_run / "map.pgm").read_bytes())
    np.testing.assert_array_equal(cells, img[::-1])  # the Grid's row 0 is at the origin: the PGM's bottom row
    assert len(np.unique(cells)) == 3
    meta = yaml.safe_load((aces_run / "map.yaml").read_text())
    p, q = grid.pose.position, grid.pose.orientation
    assert [p.x, p.y, p.z] == meta["origin"] and (q.x, q.y, q.z, q.w) == (0, 0, 0, 1)
    assert grid.cell_size.x == grid.cell_size.y == meta["resolution"]


@pytest.mark.parametrize("fmt", ["ros2", "ros1"])
def test_the_ros_export_holds_the_map_as_map_server_publishes_it(aces_run: Path, tmp_path: Path, fmt: str):
    pytest.importorskip("rosbags")
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from tests.conftest import run_cli

    bag = tmp_path / ("bag" if fmt == "ros2" else "run.bag")
    r = run_cli("export", str(aces_run / "run.mcap"), "--format", fmt, "-o", str(bag))
    assert r.returncode == 0, r.stderr
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        (conn,) = [c for c in reader.connections if c.topic == "/map"]
        ((_, _, raw),) = list(reader.messages(connections=[conn]))
        msg = reader.deserialize(raw, conn.msgtype)
    assert conn.msgtype == "nav_msgs/msg/OccupancyGrid"
    occ, meta = _map_server(aces_run)
    info = msg.info
    assert msg.header.frame_id == "map" and (info.height, info.width) == occ.shape
    assert msg.data.dtype == np.int8
    np.testing.assert_array_equal(msg.data.reshape(info.height, info.width), occ)  # row-major from the origin
    assert info.resolution == np.float32(meta["resolution"])
    o = info.origin
    assert [o.position.x, o.position.y, o.position.z] == meta["origin"] and o.orientation.w == 1


def test_trinary_cells_follow_the_probability_thresholds():
    """cells() compares log-odds with the thresholds' logits: the same cells as the probabilities map.yaml states."""
    lo = np.random.default_rng(3).uniform(-5, 5, (60, 70))
    p = 1 / (1 + np.exp(-lo))
    img = Grid(lo, (0.0, 0.0), 0.1).cells()
    np.testing.assert_array_equal(img == OCCUPIED, p > OCCUPIED_THRESH)
    np.testing.assert_array_equal(img == FREE, p < FREE_THRESH)


def test_map_png_reduces_the_image_keeping_walls_then_free_space():
    img = np.full((7, 10), UNKNOWN, np.uint8)
    img[0, 0] = OCCUPIED  # a one-cell wall in a block with free cells
    img[0:2, 1] = FREE
    img[5, 5] = FREE  # one free cell among unknown ones
    shown, f = shown_pixels(img, most=4)  # 10 / 4: blocks of 3 x 3, the last row and column padded unknown
    assert f == 3 and shown.shape == (3, 4)
    expected = np.full((3, 4), UNKNOWN, np.uint8)
    expected[0, 0] = OCCUPIED
    expected[1, 1] = FREE
    np.testing.assert_array_equal(shown, expected)
    same, f = shown_pixels(img, most=10)  # small enough: shown as it is
    assert f == 1 and same is img


def test_a_grid_too_large_to_draw_is_one_line(monkeypatch):
    """A path that reaches absurdly far (an input reading of 1e30 integrated) or a grid of more cells than
    GRID_MAX_CELLS is refused with one RunError line that names it and what to do, not a numpy failure in a
    plugin's name; the threaded counts give the single-threaded ones exactly."""
    from slamcore import RunError
    from slamcore.plot import FROM_RUN, check_drawable
    from slamcore.sinks import grid as g

    with pytest.raises(RunError, match=r"reaches 2.2e\+28 m, beyond the 1e\+09 m .* drop the outlier"):
        check_drawable("path", np.array([[0.0, 0.0], [2.2e28, 1.0]]), FROM_RUN)
    check_drawable("path", np.array([[0.0, 0.0], [1e6, 1.0]]), FROM_RUN)  # far, but drawable
    scans, poses = wall_scans(700)  # two batches of GRID_BATCH scans
    one = occupancy_grid(scans, poses, GridOptions(resolution_m=RES))
    monkeypatch.setattr(g, "GRID_THREADS", 1)
    assert np.array_equal(occupancy_grid(scans, poses, GridOptions(resolution_m=RES)).log_odds, one.log_odds)
    monkeypatch.setattr(g, "GRID_MAX_CELLS", one.log_odds.size - 1)
    with pytest.raises(RunError, match="raise output.sinks.grid.resolution_m or set output.sinks.grid: false"):
        occupancy_grid(scans, poses, GridOptions(resolution_m=RES))
