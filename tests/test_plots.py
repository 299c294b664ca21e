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
