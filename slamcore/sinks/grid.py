"""The occupancy grid of a laser run (`output.sinks.grid`): the run's raw scans (`Step.raw["laser"]`) ray-cast
from the final best particle's path (`output.best_path`; the estimate without it) into a log-odds grid, written as
map.pgm + map.yaml (ROS map_server's format) and map.png. It is a map of the filter's answer drawn with the scans,
not grid-based SLAM: the grid never feeds back into the filter."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import Field

from slamcore.errors import RunError
from slamcore.outdir import Kind, write_output
from slamcore.results import RunResult, StepRecord
from slamcore.sinks.base import Sink, SinkOptions
from slamcore.sources.base import LASER, Scan

HEADER = "# slamcore"  # map.yaml's first line and map.pgm's header comment: how a map slamcore wrote is known


def _map_ours(path: Path) -> bool:
    """map.yaml starting with the header, or a P5 map.pgm whose first comment is it."""
    with open(path, "rb") as f:
        head = f.read(64)
    return head.startswith(HEADER.encode()) or head.startswith(b"P5\n" + HEADER.encode())


MAP = Kind("a map slamcore wrote", _map_ours)
#: map_server's trinary pixels (map_saver's): occupied, free, unknown
OCCUPIED, FREE, UNKNOWN = 0, 254, 205
OCCUPIED_THRESH, FREE_THRESH = 0.65, 0.196  # map.yaml's thresholds (negate 0: p = (255 - pixel) / 255)
#: the thresholds as log-odds (p > t exactly where log(p / (1 - p)) > log(t / (1 - t))): no exp over the grid
LOGIT_OCCUPIED, LOGIT_FREE = (float(np.log(t / (1 - t))) for t in (OCCUPIED_THRESH, FREE_THRESH))
MARGIN_CELLS = 2  # unknown cells kept around everything a beam reached


class GridOptions(SinkOptions):
    """`output.sinks.grid`: the occupancy grid of a laser run (map.pgm, map.yaml, map.png)."""

    enabled: bool = Field(True, description="for a run with laser scans, write map.pgm + map.yaml (map_server) "
                          "and map.png: the scans ray-cast from the best particle's path (output.best_path) or, "
                          "without it, from the estimate")
    resolution_m: float = Field(0.05, gt=0, description="the grid's cell size [m]")
    max_range_m: float = Field(15.0, gt=0, description="a beam with no return or a longer one clears cells this "
                               "far and marks none occupied [m]")
    log_odds_occupied: float = Field(0.85, gt=0, description="log-odds added to a beam's endpoint cell")
    log_odds_free: float = Field(-0.4, lt=0, description="log-odds added to each cell a beam passes through")
    log_odds_clamp: float = Field(5.0, gt=0, description="a cell's log-odds is kept within +-this")


@dataclass
class Grid:
    """A log-odds occupancy grid: `log_odds` (rows, cols), row j column i is the cell whose lower-left corner is
    `origin` + resolution * (i, j) [m]."""

    log_odds: np.ndarray
    origin: tuple[float, float]
    resolution: float

    def cell(self, xy: np.ndarray) -> np.ndarray:
        """The (column, row) indices (N, 2) of the cells holding the points `xy` (N, 2)."""
        return np.floor((np.asarray(xy, float) - np.asarray(self.origin)) / self.resolution).astype(np.int64)

    def probability(self) -> np.ndarray:
        """The occupancy probability of every cell (0.5 where nothing was seen)."""
        return 1.0 / (1.0 + np.exp(-self.log_odds))

    def occupied(self) -> np.ndarray:
        """Which cells are occupied (probability above map.yaml's occupied_thresh), from the log-odds directly."""
        return self.log_odds > LOGIT_OCCUPIED

    def cells(self) -> np.ndarray:
        """map_server's trinary values (rows, cols) uint8 (OCCUPIED, FREE, UNKNOWN), row 0 at the origin."""
        img = np.full(self.log_odds.shape, UNKNOWN, np.uint8)
        img[self.occupied()] = OCCUPIED
        img[self.log_odds < LOGIT_FREE] = FREE
        return img

    def pixels(self) -> np.ndarray:
        """map.pgm's image: `cells()` top row first (the grid's highest y)."""
        return self.cells()[::-1]


def sensor_poses(scans: Sequence[Scan], times: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Each scan's sensor pose (N, 3) in the world: the vehicle's `path` (times (T,), poses (T, 3)) interpolated
    at the scan's time (held at its ends), composed with the scan's mount."""
    t = np.array([s.t for s in scans], float)
    yaw_path = np.unwrap(path[:, 2])
    x, y, yaw = (np.interp(t, times, path[:, 0]), np.interp(t, times, path[:, 1]), np.interp(t, times, yaw_path))
    m = np.array([s.mount for s in scans], float).reshape(-1, 3)
    c, s = np.cos(yaw), np.sin(yaw)
    return np.column_stack([x + c * m[:, 0] - s * m[:, 1], y + s * m[:, 0] + c * m[:, 1], yaw + m[:, 2]])


def _beams(scan: Scan, pose: np.ndarray, max_range: float) -> tuple[np.ndarray, np.ndarray]:
    """A scan's beam ends (B, 2) in the world and whether each is a return (B,) (else cleared to `max_range`)."""
    r = np.asarray(scan.ranges, float)
    a = pose[2] + np.linspace(scan.angle_min, scan.angle_max, r.size)
    hit = np.isfinite(r) & (r > 0) & (r <= max_range)
    length = np.where(hit, r, max_range)
    return np.column_stack([pose[0] + length * np.cos(a), pose[1] + length * np.sin(a)]), hit


def _free_window(start: np.ndarray, stop: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The cells that beams from cell `start` (2,) to cells `stop` (B, 2) pass through, each beam's end excluded:
    Bresenham's lines (OpenCV's, drawn in C) from the start to the cell before each end along the beam's major
    axis, as a mask (rows y, columns x) of the scan's own window and the window's lowest (column, row)."""
    import cv2

    d = stop - start
    n = np.abs(d).max(axis=1)
    d, n = d[n > 0], n[n > 0]
    if not len(n):
        return np.zeros((0, 0), bool), start
    last = start + np.floor(d * ((n - 1) / n)[:, None] + 0.5).astype(np.int64)
    lo = np.minimum(start, last.min(axis=0))
    size = np.maximum(start, last.max(axis=0)) - lo + 1
    window = np.zeros((size[1], size[0]), np.uint8)
    lines = np.stack([np.broadcast_to(start - lo, last.shape), last - lo], axis=1).astype(np.int32)
    cv2.polylines(window, lines, False, 1, lineType=cv2.LINE_8)  # (B, 2, 2): one array, not B
    return window.view(bool), lo


#: the scans a thread of `occupancy_grid` counts (OpenCV draws without Python's lock), and the most threads
GRID_BATCH, GRID_THREADS = 512, 4
GRID_MAX_CELLS = 1 << 28  # the largest grid drawn (about 3 GB while counting): a larger one is one line


def _count_dtype(scans: int) -> type:
    """The counts' integer type for `scans` scans (a cell counts each scan at most once)."""
    return np.uint16 if scans <= np.iinfo(np.uint16).max else np.uint32


def _counts(beams: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray]:
    """For consecutive scans' beams (the sensor's cell (2,), the ends' cells (B, 2), which are returns (B,)): in
    the window of cells they span, how many of the scans pass through each cell (`_free_window`) and how many
    return from it; the window's lowest (column, row)."""
    reach = np.vstack([np.vstack([start, stop]) for start, stop, _ in beams])
    lo, hi = reach.min(axis=0), reach.max(axis=0)
    count = _count_dtype(len(beams))
    passed = np.zeros((hi[1] - lo[1] + 1, hi[0] - lo[0] + 1), count)
    returned = np.zeros(passed.size, count)
    width = passed.shape[1]
    for start, stop, hit in beams:
        mask, (i0, j0) = _free_window(start, stop)
        i0, j0 = i0 - lo[0], j0 - lo[1]
        cells = passed[j0: j0 + mask.shape[0], i0: i0 + mask.shape[1]]
        np.add(cells, mask.view(np.uint8), out=cells, casting="unsafe")
        # a buffered fancy-index add adds once per distinct index: each return's cell once a scan
        returned[(stop[hit, 1] - lo[1]) * width + stop[hit, 0] - lo[0]] += 1
    return (passed, returned.reshape(passed.shape)), lo


def occupancy_grid(scans: Sequence[Scan], poses: np.ndarray, options: GridOptions | None = None) -> Grid:
    """The log-odds grid of `scans` seen from the sensor `poses` (N, 3): per scan, each cell a beam passes through
    (`_free_window`: Bresenham's line from the sensor's cell to the end's, the end excluded) gets `log_odds_free`
    once, and each return's cell `log_odds_occupied` once; a beam with no return (or past `max_range_m`) only
    clears. The clamp applies to the sums, so each cell's scans are counted, in integers (`_counts`, batches of
    consecutive scans on up to GRID_THREADS threads, each in the window its batch spans), and weighed once."""
    from concurrent.futures import ThreadPoolExecutor

    o = options or GridOptions()
    res = o.resolution_m
    ends = [_beams(s, p, o.max_range_m) for s, p in zip(scans, poses, strict=True)]
    pts = np.vstack([poses[:, :2], *(e for e, _ in ends)]) if ends else np.zeros((1, 2))
    lo = np.round((np.floor(pts.min(axis=0) / res) - MARGIN_CELLS) * res, 9)  # round: map.yaml reads -13.6
    cols, rows = (np.floor((pts.max(axis=0) - lo) / res).astype(int) + MARGIN_CELLS + 1)
    if rows * cols > GRID_MAX_CELLS:
        raise RunError(f"the occupancy grid would be {cols} x {rows} cells of {res:g} m, more than "
                       f"{GRID_MAX_CELLS:.3g}; raise output.sinks.grid.resolution_m or set output.sinks.grid: false")
    grid = Grid(np.zeros((rows, cols)), (float(lo[0]), float(lo[1])), res)
    beams = [(grid.cell(pose[None, :2])[0], grid.cell(end), hit) for pose, (end, hit) in zip(poses, ends, strict=True)]
    batches = [beams[i: i + GRID_BATCH] for i in range(0, len(beams), GRID_BATCH)]
    passed, returned = (np.zeros((rows, cols), _count_dtype(len(scans))) for _ in range(2))
    with ThreadPoolExecutor(max(1, min(GRID_THREADS, os.cpu_count() or 1, len(batches)))) as pool:
        for part, (i0, j0) in pool.map(_counts, batches):
            for total, counted in zip((passed, returned), part, strict=True):
                window = total[j0: j0 + counted.shape[0], i0: i0 + counted.shape[1]]
                np.add(window, counted, out=window, casting="unsafe")
    np.multiply(passed, o.log_odds_free, out=grid.log_odds)
    grid.log_odds += returned * o.log_odds_occupied
    np.clip(grid.log_odds, -o.log_odds_clamp, o.log_odds_clamp, out=grid.log_odds)
    return grid


def endpoint_fraction(grid: Grid, scans: Sequence[Scan], poses: np.ndarray, max_range: float) -> float:
    """The fraction of the scans' returns whose cell the grid holds occupied (p > map.yaml's occupied_thresh):
    1 when every scan agrees with the map drawn from all of them; NaN without a return."""
    occupied = grid.occupied()
    cells = [grid.cell(end[hit]) for end, hit in (_beams(s, p, max_range) for s, p in zip(scans, poses,
                                                                                        strict=True))]
    cells = np.vstack(cells) if cells else np.zeros((0, 2), np.int64)
    return float(occupied[cells[:, 1], cells[:, 0]].mean()) if len(cells) else float("nan")


def map_yaml(grid: Grid, image: str, comments: Sequence[str] = ()) -> str:
    """map.yaml (map_server's format) for `grid` drawn as `image`, after a `# slamcore` header and `comments`."""
    lines = [f"{HEADER}: occupancy grid (map_server format)", *(f"# {c}" for c in comments),
             f"image: {image}", f"resolution: {grid.resolution!r}",
             f"origin: [{grid.origin[0]!r}, {grid.origin[1]!r}, 0.0]", "negate: 0",
             f"occupied_thresh: {OCCUPIED_THRESH}", f"free_thresh: {FREE_THRESH}", "mode: trinary"]
    return "\n".join(lines) + "\n"


def pgm_bytes(grid: Grid) -> bytes:
    """map.pgm: a binary (P5) greyscale image of `grid.pixels()` with a `# slamcore` header comment."""
    img = grid.pixels()
    return f"P5\n{HEADER} occupancy grid\n{img.shape[1]} {img.shape[0]}\n255\n".encode() + img.tobytes()


class GridSink(Sink):
    name = "grid"
    Options = GridOptions

    def on_start(self, info) -> None:
        self.scans: list[Scan] = []

    def reads_particles(self, step: int) -> bool:
        return False

    def on_step(self, record: StepRecord) -> None:
        self.scans.extend(record.step.raw.get(LASER) or ())

    def on_finish(self, result: RunResult) -> None:
        if not self.scans or not len(result.times):
            return
        from slamcore.plot import FROM_RUN, check_drawable

        from_best = result.best_path is not None
        path = result.best_path if from_best else result.estimate
        check_drawable("path the grid is drawn from (map.pgm is not written)", path, FROM_RUN)
        poses = sensor_poses(self.scans, result.times, path)
        grid = occupancy_grid(self.scans, poses, self.options)
        frac = endpoint_fraction(grid, self.scans, poses, self.options.max_range_m)
        drawn = ("the final best particle's path (output.best_path)" if from_best else
                 "the estimate (output.best_path is off)")
        notes = [f"drawn from {drawn}: a map of the filter's answer, not grid-based SLAM",
                 f"{len(self.scans)} scans (a step may bring more than one); returns on occupied cells: {frac:.4f}"]
        write_output(self.out / "map.pgm", MAP, pgm_bytes(grid))
        write_output(self.out / "map.yaml", MAP, map_yaml(grid, "map.pgm", notes))
        result.products["grid"] = grid  # for the mcap sink, which finishes after this one (/map)
        draw_map(self.out / "map.png", grid, path, f"{notes[0]}\n{notes[1]}")


PNG_PIXELS = 2400  # map.png's image is drawn from at most this many pixels a side (its figure is 1200 wide)


def shown_pixels(img: np.ndarray, most: int = PNG_PIXELS) -> tuple[np.ndarray, int]:
    """map.pgm's image (trinary) reduced by a whole factor f to at most `most` pixels a side, as map.png shows
    it, and f: a block of f x f cells (those past the right and bottom ends unknown) is occupied where any of its
    cells is, else free where any is, else unknown, so that a thin wall stays."""
    f = -(-max(img.shape) // most)
    if f <= 1:
        return img, 1
    rows, cols = -(-img.shape[0] // f) * f, -(-img.shape[1] // f) * f
    padded = np.full((rows, cols), UNKNOWN, np.uint8)
    padded[: img.shape[0], : img.shape[1]] = img
    blocks = padded.reshape(rows // f, f, cols // f, f)
    out = np.full(blocks.shape[::2], UNKNOWN, np.uint8)
    out[(blocks == FREE).any(axis=(1, 3))] = FREE
    out[(blocks == OCCUPIED).any(axis=(1, 3))] = OCCUPIED
    return out, f


def draw_map(path: Path, grid: Grid, trajectory: np.ndarray, caption: str) -> None:
    """map.png: the grid (occupied black, free white, unknown grey) in metres, with the path it was drawn from."""
    import matplotlib.pyplot as plt

    from slamcore.plot import save_png

    rows, cols = grid.log_odds.shape
    img = grid.pixels()
    shown, f = shown_pixels(img)  # its blocks may reach past the grid's right and bottom ends
    x0, y0 = grid.origin
    top = y0 + rows * grid.resolution  # the image's first row is the grid's highest
    extent = (x0, x0 + shown.shape[1] * f * grid.resolution, top - shown.shape[0] * f * grid.resolution, top)
    fig, ax = plt.subplots(figsize=(8, 8 * rows / max(cols, 1) + 0.6))
    ax.imshow(shown, cmap="gray", vmin=0, vmax=255, extent=extent, interpolation="nearest")
    ax.plot(trajectory[:, 0], trajectory[:, 1], color="tab:blue", lw=0.6)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(caption, fontsize=8)
    fig.tight_layout()
    try:
        save_png(fig, path, dpi=150)
    finally:
        plt.close(fig)
