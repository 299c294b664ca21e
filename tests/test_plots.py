"""The figures a run writes and `slamcore plot` redraws (issue 18, item 9), checked by their artists."""

import json

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.collections import EllipseCollection, PathCollection

from slamcore.plot import RunPlotData, diagnostics_figure, from_run_dir, map_figure


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory):
    from conftest import run_cli

    out = tmp_path_factory.mktemp("plots") / "sim"
    r = run_cli("run", "configs/sim.yaml", "-o", str(out), "--set", "steps=300")
    assert r.returncode == 0, r.stderr
    return out


def test_a_run_writes_both_figures_and_plot_redraws_them(cli, sim_run, tmp_path):
    for name in ("trajectory.png", "diagnostics.png"):
        assert (sim_run / name).stat().st_size > 20_000
    r = cli("plot", str(sim_run), "-o", str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert {p.name for p in tmp_path.iterdir()} == {"trajectory.png", "diagnostics.png"}


def test_the_map_draws_small_ellipses_magnified_and_says_so(sim_run):
    d = from_run_dir(sim_run)
    fig = map_figure(d)
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    # the simulator's ellipses are centimetres in a 45 m map: drawn x10 and labelled so
    assert "map (2-sigma x 10, best particle)" in labels and "ground truth" in labels
    ellipses = [c for c in ax.collections if isinstance(c, EllipseCollection)]
    assert len(ellipses) == 1 and len(ellipses[0].get_offsets()) == len(d.landmarks) > 20
    plt.close(fig)


def test_diagnostics_show_error_neff_resampling_and_block_times(sim_run):
    d = from_run_dir(sim_run)
    s = json.loads((sim_run / "summary.json").read_text())
    fig = diagnostics_figure(d)
    err, neff, blocks = fig.axes
    # the error panel's curve is the per-step error whose RMS summary.json reports
    line = err.get_lines()[0]
    assert np.sqrt(np.mean(line.get_ydata() ** 2)) == pytest.approx(s["ate_rmse_m"], abs=1e-6)
    ticks = next(ln for ln in neff.get_lines() if ln.get_label().startswith("resampled"))
    assert len(ticks.get_xdata()) == s["resamples"] and ticks.get_label() == f"resampled ({s['resamples']} steps)"
    assert {ln.get_label() for ln in blocks.get_lines()} >= {"FB1", "FB2", "FB3", "FB5"}
    plt.close(fig)


def test_camera_points_far_from_the_path_are_left_out_and_counted():
    t = np.arange(10.0)
    est = np.column_stack([t, np.zeros(10), np.zeros(10)])  # a 9 m path along x
    pts = np.array([[5.0, 2.0, 1.0], [8.0, -3.0, 0.5], [2000.0, 5.0, 1.0]])  # the last: a far inverse-depth point
    fig = map_figure(RunPlotData(t, est, landmarks=pts))
    ax = fig.axes[0]
    scatter = next(c for c in ax.collections if isinstance(c, PathCollection))
    assert len(scatter.get_offsets()) == 2 and not any(isinstance(c, EllipseCollection) for c in ax.collections)
    assert ax.get_legend().get_title().get_text() == "1 of 3 points beyond 18 m of the path not drawn"
    assert ax.get_xlim()[1] < 100
    plt.close(fig)


def test_a_few_absurd_ellipses_neither_blow_up_the_magnification_nor_cover_the_map():
    """Centimetre ellipses in a 100 m map are magnified by the power of ten that makes the median visible (0.4 m:
    x100 for 0.01 m), whatever a few large ones are; an ellipse that would then span more than a quarter of the map
    (a 3230 km one, or a 0.6 m one drawn x100) is left out of the drawing and counted."""
    from slamcore.plot import ellipse_scale

    assert ellipse_scale(np.full(100, 0.01), 100.0) == 100.0
    assert ellipse_scale(np.full(100, 1.0), 100.0) == 1.0  # visible already
    assert ellipse_scale(np.concatenate([np.full(90, 0.01), np.full(10, 3.23e6)]), 100.0) == 100.0
    t = np.linspace(0, 100, 50)
    est = np.column_stack([t, np.zeros(50), np.zeros(50)])
    lm = np.column_stack([np.linspace(0, 100, 20), np.full(20, 5.0)])
    ell = np.column_stack([np.full(20, 1.0), np.full(20, 0.5), np.zeros(20)])
    ell[3] = [3.23e6, 1.0e6, 0.0]
    fig = map_figure(RunPlotData(times=t, estimate=est, landmarks=lm, ellipses=ell))
    ax = fig.axes[0]
    drawn = next(c for c in ax.collections if isinstance(c, EllipseCollection))
    assert len(drawn.get_offsets()) == 19
    assert ax.get_legend().get_title().get_text() == "1 ellipses wider than 0.25 of the map not drawn"
    assert ax.get_xlim()[1] < 200  # the map's view is the path's, not the absurd ellipse's
    plt.close(fig)


def test_error_lines_break_at_gps_gaps_and_block_times_are_rolling_medians():
    from slamcore.plot import ROLLING, break_gaps, rolling_median

    t = np.array([0.0, 1.0, 2.0, 3.0, 30.0, 31.0, 32.0])  # a 27 s outage
    bt, be = break_gaps(t, np.arange(7.0))
    assert np.isnan(bt[4]) and np.isnan(be[4]) and len(bt) == 8 and np.array_equal(bt[5:], t[4:])
    assert len(break_gaps(np.arange(10.0), np.arange(10.0))[0]) == 10  # no gap, nothing inserted
    spikes = np.ones(200)
    spikes[::10] = 50.0  # one slow step in ten: the rolling median is the typical step
    assert np.all(rolling_median(spikes) == 1.0)
    n = 200
    d = RunPlotData(times=np.arange(n) * 0.1, estimate=np.zeros((n, 3)), block_ms={"FB1": spikes, "FB3": 2 * spikes})
    fig = diagnostics_figure(d)
    blocks = fig.axes[2]
    assert {ln.get_label(): float(np.max(ln.get_ydata())) for ln in blocks.get_lines()} == {"FB1": 1.0, "FB3": 2.0}
    legend = blocks.get_legend()
    assert legend.get_bbox_to_anchor().x0 > blocks.get_window_extent().x1 - 1  # right of the panel, off the data
    assert f"{ROLLING}-step median" in blocks.get_ylabel()
    plt.close(fig)


def test_a_title_says_aligned_where_the_ate_was_taken_after_alignment():
    from slamcore.plot import title

    gps = {"steps": 7179, "particles": 100, "seed": 1, "ate_rmse_m": 4.17, "ate_aligned": True,
           "ate_se2_aligned_rmse_m": 4.17}
    assert title(gps) == "7179 steps, 100 particles, seed 1, ATE 4.170 m (aligned)"
    truth = {**gps, "ate_aligned": False, "ate_rmse_m": 0.222, "ate_se2_aligned_rmse_m": 0.128}
    assert title(truth) == "7179 steps, 100 particles, seed 1, ATE 0.222 m (aligned 0.128 m)"
