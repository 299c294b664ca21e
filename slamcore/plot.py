"""A run's figures and the benchmark's: trajectory.png (estimate, ground truth, dead reckoning, the map with its
2-sigma ellipses drawn at a visible scale, true landmarks; camera points with far ones left out), diagnostics.png
(error, N_eff and resampling, time per block over the steps), and the paper's Figures 2-5 for `slamcore bench`."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import EllipseCollection  # noqa: E402

from slamcore.blocks import BLOCK_NAMES  # noqa: E402
from slamcore.metrics import align_se2, apply_se2, invert_se2  # noqa: E402


@dataclass
class RunPlotData:
    """What a run's figures show, from a finished run (`PlotSink`) or a run's folder (`from_run_dir`)."""

    times: np.ndarray
    estimate: np.ndarray  # (N, 3)
    truth: np.ndarray | None = None  # (N or M, 2+): the truth's path for the map panel
    dead_reckoning: np.ndarray | None = None
    error_t: np.ndarray | None = None  # the times of the position errors
    error: np.ndarray | None = None  # (K,) the estimate's position error at those times [m]
    error_aligned: np.ndarray | None = None  # the same after the ATE's SE(2) alignment
    landmarks: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # (L, 2 or 3) the best map's points
    ellipses: np.ndarray | None = None  # (L, 3) full major and minor axes [m], yaw [rad] of the 2-sigma ellipses
    true_landmarks: np.ndarray | None = None
    neff: np.ndarray | None = None  # (N,) N_eff / particles a step
    resampled: np.ndarray | None = None  # (N,) bool
    block_ms: dict[str, np.ndarray] = field(default_factory=dict)  # block -> (N,) ms a step
    title: str = ""


VISIBLE = 0.004  # an ellipse narrower than this share of the map's extent is drawn magnified
DRAWN = 0.25  # an ellipse wider than this share of the map's extent, as drawn, is left out (a landmark barely seen)
DEPTH_CLIP = 2.0  # camera points farther than this many path extents from the path are left out
GAP = 5.0  # a time step more than this many times the median one is a gap (GPS outages): lines break there
ROLLING = 25  # steps of the time-per-block panel's rolling median


def ellipse_scale(widths: np.ndarray, extent: float) -> float:
    """The magnification of a map's 2-sigma ellipses: 1 when the median is visible (at least `VISIBLE` of the
    map's extent), else the power of ten that makes it so. The median decides, so a few barely seen landmarks'
    covariances change nothing; those that would then cover the map are left out of the drawing (`DRAWN`)."""
    w = np.asarray(widths, float)
    w = w[np.isfinite(w) & (w > 0)]
    if not len(w) or np.median(w) >= VISIBLE * extent:
        return 1.0
    return float(10 ** np.ceil(np.log10(VISIBLE * extent / np.median(w))))


def break_gaps(t: np.ndarray, *ys: np.ndarray) -> tuple[np.ndarray, ...]:
    """`t` and `ys` with a NaN row inserted in every gap (a step longer than `GAP` times the median step), so
    a plotted line stops there instead of bridging it."""
    t = np.asarray(t, float)
    if len(t) < 3:
        return (t, *(np.asarray(y, float) for y in ys))
    dt = np.diff(t)
    cut = np.flatnonzero(dt > GAP * np.median(dt)) + 1
    return tuple(np.insert(np.asarray(a, float), cut, np.nan) for a in (t, *ys))


def step_series(rows: list[dict[str, float]]) -> dict[str, np.ndarray]:
    """Each step's timing rows (block -> ms) as one array a row over all the steps, NaN where a step had none of
    that row (the blocks' own rows after the first step of a run whose steps went in one call: one_call)."""
    names = list(dict.fromkeys(name for row in rows for name in row))
    return {name: np.array([row.get(name, np.nan) for row in rows], float) for name in names}


def rolling_median(x: np.ndarray, window: int = ROLLING) -> np.ndarray:
    """The median of each step's window of `window` steps, centred (shorter at the ends)."""
    x = np.asarray(x, float)
    half = window // 2
    return np.array([np.median(x[max(0, i - half):i + half + 1]) for i in range(len(x))])


def step_errors(est: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position errors a step against truth at every step: as estimated, and after the SE(2) alignment."""
    moved = apply_se2(align_se2(est, truth), est)
    return np.linalg.norm(est[:, :2] - truth[:, :2], axis=1), np.linalg.norm(moved[:, :2] - truth[:, :2], axis=1)


def reference_view(at: np.ndarray, truth_xy: np.ndarray, aligned: bool) -> tuple[np.ndarray | None, np.ndarray,
                                                                                 np.ndarray]:
    """Against a reference of its own times (the estimate at its point `at`, the fixes `truth_xy`): the errors as
    estimated (None where the reference has a frame of its own), after alignment, and the fixes in the
    estimate's frame for the map."""
    xyz = np.column_stack([truth_xy[:, :2], np.zeros(len(truth_xy))])
    T = align_se2(at, xyz)
    after = np.linalg.norm(apply_se2(T, at)[:, :2] - xyz[:, :2], axis=1)
    if aligned:
        return None, after, apply_se2(invert_se2(T), xyz)
    return np.linalg.norm(at[:, :2] - xyz[:, :2], axis=1), after, xyz


def save_png(fig: plt.Figure, path: str | Path, inputs: Iterable[str | Path | None] = (), **kw) -> None:
    """Save a figure as a PNG through `slamcore.outdir.write_output`, marked as slamcore's (its Software text):
    never through a link, over one of `inputs` or over a file slamcore did not draw."""
    from slamcore.outdir import PNG, PNG_SOFTWARE, write_output

    write_output(path, PNG, lambda f: fig.savefig(f, format="png", metadata=PNG_SOFTWARE, **kw), inputs)


MAX_DRAWN_M = 1e9  # a position farther than this from the origin (beyond the Moon) is not drawn: one line instead

PLOT_FILES = ("trajectory.png", "diagnostics.png")


#: why a path may reach beyond MAX_DRAWN_M: read from files (`slamcore plot`), or a run's own (the plot sink)
FROM_FILES = "its TUM file is damaged or not in metres"
FROM_RUN = "the run diverged, or an input value is absurd (a reading of 1e30): drop the outlier from the input"


def check_drawable(name: str, xy: np.ndarray | None, why: str = FROM_FILES) -> None:
    """A path (N, 2 or more) that a figure can draw: within MAX_DRAWN_M of the origin, else one line naming it
    (ConfigError from files, RunError for a run's own paths, `why` FROM_RUN)."""
    from slamcore.errors import ConfigError, RunError

    reach = float(np.max(np.abs(xy[:, :2]))) if xy is not None and len(xy) else 0.0
    if not reach <= MAX_DRAWN_M:  # a figure of one point at 1e308 m (and the warnings drawing it) is no answer
        raise (RunError if why == FROM_RUN else ConfigError)(
            f"the {name} reaches {reach:.3g} m, beyond the {MAX_DRAWN_M:.0e} m a figure draws; {why}")


def plot_run(out: str | Path, data: RunPlotData, inputs: Iterable[str | Path | None] = (),
             why: str = FROM_FILES) -> list[Path]:
    """trajectory.png (the map) and diagnostics.png (error, N_eff and resampling, time per block over the steps)
    in the folder `out` (`save_png`; `inputs`: the files they were drawn from); returns the files written. A path
    too far to draw is one line (`check_drawable`, `why`)."""
    from slamcore.errors import ConfigError
    from slamcore.outdir import PNG, check_output_file

    for name, xy in (("estimate", data.estimate), ("ground truth", data.truth), ("dead reckoning",
                                                                              data.dead_reckoning)):
        check_drawable(name, xy, why)
    out = Path(out)
    if out.is_symlink():
        raise ConfigError(f"{out}: is a symbolic link; slamcore never writes through one: choose a real folder")
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: is a file; -o names the folder the figures are written to")
    inputs = list(inputs)
    for name in PLOT_FILES if out.is_dir() else ():  # all refused before either is drawn
        check_output_file(out / name, PNG, inputs)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, make in zip(PLOT_FILES, (map_figure, diagnostics_figure), strict=True):
        fig = make(data)
        try:
            save_png(fig, out / name, inputs)
        finally:
            plt.close(fig)
        written.append(out / name)
    return written


def map_figure(d: RunPlotData) -> plt.Figure:
    """The map: estimate, truth, dead reckoning, the best particle's landmarks, true landmarks."""
    fig, ax = plt.subplots(figsize=(8, 7), dpi=110)
    est = d.estimate
    lo, hi = est[:, :2].min(0), est[:, :2].max(0)
    if d.truth is not None and len(d.truth):
        lo, hi = np.minimum(lo, d.truth[:, :2].min(0)), np.maximum(hi, d.truth[:, :2].max(0))
    extent = max(float(np.max(hi - lo)), 1.0)
    notes = []
    if d.true_landmarks is not None and len(d.true_landmarks):
        ax.plot(d.true_landmarks[:, 0], d.true_landmarks[:, 1], "k+", ms=8, label="true landmarks")
    lm = d.landmarks
    if len(lm) and lm.shape[1] == 3:  # camera points: no ellipses (inverse depth makes them rays); far ones out
        centre, reach = 0.5 * (lo + hi), DEPTH_CLIP * extent
        near = np.all(np.abs(lm[:, :2] - centre) <= 0.5 * extent + reach, axis=1)
        if (~near).any():
            notes.append(f"{int((~near).sum())} of {len(lm)} points beyond {reach:.0f} m of the path not drawn")
        ax.scatter(lm[near, 0], lm[near, 1], s=3, c="tab:orange", label="map points (best particle)")
    elif len(lm):
        label = "map (2-sigma, best particle)"
        if d.ellipses is not None:
            w, h, yaw = d.ellipses.T
            scale = ellipse_scale(w, extent)  # too small to see: magnified, and the legend says how much
            if scale != 1:
                label = f"map (2-sigma x {scale:g}, best particle)"
            shown = np.isfinite(w) & (scale * w <= DRAWN * extent)
            if (~shown).any():
                notes.append(f"{int((~shown).sum())} ellipses wider than {DRAWN:g} of the map not drawn")
            ax.add_collection(EllipseCollection(scale * w[shown], scale * h[shown], np.degrees(yaw[shown]),
                                                units="xy", offsets=lm[shown, :2], offset_transform=ax.transData,
                                                facecolors="none", edgecolors="tab:orange", linewidths=0.8))
        ax.plot(lm[:, 0], lm[:, 1], ".", color="tab:orange", ms=4, label=label)
    if d.dead_reckoning is not None:
        ax.plot(d.dead_reckoning[:, 0], d.dead_reckoning[:, 1], color="tab:red", lw=0.8, alpha=0.7,
                label="dead reckoning")
    if d.truth is not None:
        ax.plot(d.truth[:, 0], d.truth[:, 1], "k--", lw=1.0, label="ground truth")
    ax.plot(est[:, 0], est[:, 1], color="tab:blue", lw=1.2, label="FastSLAM 2.0 estimate")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8, title="; ".join(notes) or None, title_fontsize=7)
    if d.title:
        ax.set_title(d.title, fontsize=10)
    fig.tight_layout()
    return fig


def diagnostics_figure(d: RunPlotData) -> plt.Figure:
    """Over the steps: the position error (as estimated and aligned), N_eff with the resampling steps, the time
    per block."""
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), dpi=100, sharex=True)
    t = d.times - d.times[0] if len(d.times) else d.times
    t0 = d.times[0] if len(d.times) else 0.0
    ax = axes[0]
    if d.error_t is not None and len(d.error_t):
        if d.error is not None:
            ax.plot(*break_gaps(d.error_t - t0, d.error), color="tab:blue", lw=1, label="position error")
        if d.error_aligned is not None:
            ax.plot(*break_gaps(d.error_t - t0, d.error_aligned), color="tab:green", lw=1,
                    label="after SE(2) alignment")
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no ground truth", ha="center", va="center", transform=ax.transAxes)
    ax.set_ylabel("ATE [m]")
    ax = axes[1]
    if d.neff is not None and len(d.neff):
        ax.plot(t, d.neff, color="tab:purple", lw=0.8, label="N_eff / particles")
        if d.resampled is not None and d.resampled.any():
            ax.plot(t[d.resampled], np.zeros(int(d.resampled.sum())), "|", color="k", ms=8,
                    label=f"resampled ({int(d.resampled.sum())} steps)")
        ax.set_ylim(-0.05, 1.05)
        ax.legend(fontsize=8, loc="upper right")
    else:
        ax.text(0.5, 0.5, "N_eff not recorded", ha="center", va="center", transform=ax.transAxes)
    ax.set_ylabel("N_eff / M")
    ax = axes[2]
    for block, ms in d.block_ms.items():
        ran = np.isfinite(ms) if len(ms) == len(t) else np.zeros(len(t), bool)
        if ran.sum() > 1 and np.any(ms[ran] > 0):  # a row of one step (the first's blocks) is not a line
            ax.plot(t[ran], rolling_median(ms[ran]), lw=0.9, label=block)
    if ax.lines:
        from matplotlib.ticker import FormatStrFormatter

        ax.set_yscale("log")
        ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))  # 0.5, not 5x10^-1
        ax.yaxis.set_minor_formatter(FormatStrFormatter("%g"))
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)  # off the data
    ax.set_ylabel(f"ms a step ({ROLLING}-step median)")
    ax.set_xlabel("time since the first step [s]")
    for a in axes:
        a.grid(alpha=0.3)
    if d.title:
        fig.suptitle(d.title, fontsize=10)
    fig.tight_layout()
    return fig


def from_run_dir(folder: str | Path) -> RunPlotData:
    """A run folder's figures' data: its TUM files and, where the run logged it, run.mcap (N_eff, resampling,
    block times, the final map, the true landmarks)."""
    from slamcore.errors import ConfigError
    from slamcore.metrics import is_position_only, read_tum

    folder = Path(folder)
    if not (folder / "trajectory.tum").exists():
        raise ConfigError(f"{folder}: no trajectory.tum; is it a run's --out folder?")
    t, est = read_tum(folder / "trajectory.tum")
    data = RunPlotData(t, est)
    if (folder / "dead_reckoning.tum").exists():
        data.dead_reckoning = read_tum(folder / "dead_reckoning.tum")[1]
    gt_file = folder / "groundtruth.tum"
    if gt_file.exists():
        t_gt, gt = read_tum(gt_file)
        if is_position_only(gt_file) and (folder / "trajectory_at_reference.tum").exists():
            _, at = read_tum(folder / "trajectory_at_reference.tum")
            _paired(folder, "trajectory_at_reference.tum", at, "groundtruth.tum", gt)
            data.error, data.error_aligned, data.truth = reference_view(at, gt, aligned=True)
        else:
            _paired(folder, "trajectory.tum", est, "groundtruth.tum", gt)
            data.truth = gt
            with np.errstate(all="ignore"):
                data.error, data.error_aligned = step_errors(est, gt)
        errors = [e for e in (data.error, data.error_aligned) if e is not None]
        if not all(np.all(np.isfinite(e)) for e in errors):  # never a figure of NaN errors with exit 0
            raise ConfigError(f"{folder}: the position errors against groundtruth.tum are not finite (poses up to "
                              f"{float(np.max(np.abs(est[:, :2]))):.3g} m); the folder's TUM files are damaged")
        data.error_t = t_gt
    if (folder / "summary.json").exists():  # a damaged one is one line (slamcore.readback), not a traceback
        from slamcore.readback import load_json, summary_dict

        where = folder / "summary.json"
        data.title = title(summary_dict(load_json(where, "a run's summary.json", "run the run again"), str(where)))
    if (folder / "run.mcap").exists():
        _from_log(folder / "run.mcap", data)
    return data


def _paired(folder: Path, name_a: str, a: np.ndarray, name_b: str, b: np.ndarray) -> None:
    """One line when two of a run's TUM files that pair pose for pose differ in length (a file cut or edited)."""
    from slamcore.errors import ConfigError

    if len(a) != len(b):
        raise ConfigError(f"{folder}: {name_a} holds {len(a)} poses and {name_b} {len(b)}; a run writes them pose "
                          "for pose, so one of them was cut or edited: run the run again")


def title(s: dict) -> str:
    """A figure's title from summary.json's figures."""
    text = f"{s['steps']} steps, {s['particles']} particles, seed {s['seed']}"
    if s.get("ate_rmse_m") is not None:
        if s.get("ate_aligned"):  # a reference in a frame of its own (GPS): the ATE is taken after alignment
            text += f", ATE {s['ate_rmse_m']:.3f} m (aligned)"
        else:
            text += f", ATE {s['ate_rmse_m']:.3f} m"
            if s.get("ate_se2_aligned_rmse_m") is not None:
                text += f" (aligned {s['ate_se2_aligned_rmse_m']:.3f} m)"
    return text


def _from_log(path: Path, data: RunPlotData) -> None:
    """What run.mcap adds to the figures; a log whose chunks or messages are damaged is one line (exit 2)."""
    from google.protobuf.message import DecodeError

    from slamcore.errors import ConfigError, SlamcoreError

    try:
        _read_log(path, data)
    except SlamcoreError:
        raise
    except (ValueError, TypeError, KeyError, IndexError, AttributeError, DecodeError) as exc:
        detail = " ".join(f"{type(exc).__name__}: {exc}".split())[:160]
        raise ConfigError(f"{path}: holds a record the figures cannot be drawn from ({detail}); the log is damaged: "
                          f"`slamcore info --verify {path}` says where (move it aside to draw the TUM files "
                          "alone)") from None


def _read_log(path: Path, data: RunPlotData) -> None:
    import json

    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    from slamcore.errors import ConfigError
    from slamcore.readback import parse_json
    from slamcore.record import channels as ch
    from slamcore.record.reader import log_messages, metadata, open_log

    f, reader, _ = open_log(path)
    neff, resampled, blocks, last_map = [], [], [], None
    try:
        src = {k: json.loads(v) for k, v in metadata(reader, path).get(ch.METADATA_SOURCE, {}).items()}
        for channel, m in log_messages(reader, path, [ch.TIMING, ch.LANDMARKS]):  # a damaged chunk: one line
            if channel.topic == ch.LANDMARKS:
                last_map = m.data
                continue
            rec = parse_json(m.data, f"{path}: {ch.TIMING} at log time {m.log_time} ns", "the log is damaged")
            if not isinstance(rec, dict):
                raise ConfigError(f"{path}: a {ch.TIMING} message is not a JSON object; the log is damaged")
            neff.append(rec.get("neff", np.nan))
            resampled.append(bool(rec.get("resampled", False)))
            row = rec.get("block_ms", {})
            blocks.append(row if isinstance(row, dict) else {})
    finally:
        f.close()
    particles = None
    if (path.parent / "config.yaml").exists():
        from slamcore.config import load_raw

        raw = load_raw(path.parent / "config.yaml")
        section = raw.get("filter") if isinstance(raw, dict) else None
        particles = section.get("particles") if isinstance(section, dict) else None
        if isinstance(particles, bool) or not isinstance(particles, int) or particles <= 0:
            particles = None  # (a config edited after the run: N_eff is not drawn rather than drawn wrong)
    if neff and particles:
        data.neff = np.asarray(neff, float) / particles
        data.resampled = np.asarray(resampled)
    data.block_ms = step_series(blocks)
    if src.get("landmarks"):
        data.true_landmarks = np.asarray(src["landmarks"], float).reshape(-1, 2)
    if last_map is not None:
        spheres = SceneUpdate.FromString(last_map).entities[0].spheres
        pts = np.array([(s.pose.position.x, s.pose.position.y, s.pose.position.z) for s in spheres]).reshape(-1, 3)
        three_d = np.any(pts[:, 2] != 0)
        data.landmarks = pts if three_d else pts[:, :2]
        if not three_d:
            yaw = [2 * np.arctan2(s.pose.orientation.z, s.pose.orientation.w) for s in spheres]
            data.ellipses = np.column_stack([[s.size.x for s in spheres], [s.size.y for s in spheres], yaw])


BENCH_BLOCKS = BLOCK_NAMES


def plot_bench(path: str | Path, records: list[dict], baseline: str, clock_hz: float = float("nan"),
               inputs: Iterable[str | Path | None] = ()) -> None:
    """The paper's Figures 2-5 from `slamcore bench` records: total time a step against particle count per backend
    (Fig. 2), each block's time (Fig. 3), each backend's speedup over `baseline` at the counts both ran (Fig. 4) and
    cycles per particle per step, CPP = f t_step / M with f the CPU clock of the records (Fig. 5), on log axes."""
    backends = list(dict.fromkeys(r["backend"] for r in records))
    # a step's time: the blocks' total when each was finished on its own, the wall time under backends.sync: step
    total = "wall" if any(r.get("sync") == "step" for r in records) else "total"

    def series(backend: str, block: str) -> tuple[np.ndarray, np.ndarray]:
        rows = sorted((r["particles"], r["median_ms"] / r["steps"]) for r in records
                      if r["backend"] == backend and r["block"] == block)
        return np.array([m for m, _ in rows]), np.array([t for _, t in rows])

    fig = plt.figure(figsize=(15, 9), dpi=100)
    grid = fig.add_gridspec(2, 6)
    ax = fig.add_subplot(grid[0, :2])
    for b in backends:
        ax.loglog(*series(b, total), "o-", label=b)
    ax.set(xlabel="particles", ylabel="ms a step", title="Total time a step (Fig. 2)")
    ax.legend()
    ax = fig.add_subplot(grid[0, 2:4])
    base_m, base_t = series(baseline, total)
    for b in backends:
        if b == baseline:
            continue
        m, t = series(b, total)
        common = np.intersect1d(m, base_m)
        ax.semilogx(common, [base_t[base_m == c][0] / t[m == c][0] for c in common], "o-", label=b)
    ax.axhline(1.0, color="grey", lw=0.8)
    ax.set(xlabel="particles", ylabel=f"speedup over {baseline}", title="Speedup (Fig. 4)")
    if ax.get_legend_handles_labels()[0]:  # records of the baseline alone draw no speedup (and no legend warning)
        ax.legend()
    ax = fig.add_subplot(grid[0, 4:])
    for b in backends:
        m, t = series(b, total)
        hz = next((r.get("clock_hz") for r in records if r["backend"] == b and r.get("clock_hz")), None)
        hz = hz or clock_hz
        ax.loglog(m, hz * t * 1e-3 / m, "o-", label=b)
    ax.set(xlabel="particles", ylabel="cycles per particle per step", title="CPP (Fig. 5)")
    ax.legend()
    for i, block in enumerate(BENCH_BLOCKS):
        ax = fig.add_subplot(grid[1, i])
        for b in backends:
            ax.loglog(*series(b, block), "o-", label=b)
        ax.set(xlabel="particles", title=block)
        if i == 0:
            ax.set_ylabel("ms a step (Fig. 3)")
    fig.tight_layout()
    try:
        save_png(fig, path, inputs)
    finally:
        plt.close(fig)
