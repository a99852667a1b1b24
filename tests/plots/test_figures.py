"""The run's figures drawn from real short runs: what each panel shows, read back from matplotlib."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pytest

from mcq.config.schema import settings_from_dict
from mcq.core.projection import project_xv
from mcq.engines.training import train
from mcq.plots.run_figures import MAX_LINES, epsilon_figure, q_table_figure, reward_figure, trajectory_figure


@pytest.fixture(scope="module")
def runs():
    from mcq.commands.run import CONF_DIR
    from mcq.config.check import compose_config

    def run(*overrides):
        cfg = compose_config(CONF_DIR, "config", ["tracking.enabled=false", "run.snapshot_episodes=[50]", *overrides])
        return train(settings_from_dict(cfg))

    return {
        "fm0": run("run.max_episodes=230", "run.record_every=5"),
        "fm3": run("modality=fm3", "run.max_episodes=120"),
        "xdv": run("modality.channels=[x,dv]", "run.max_episodes=120"),
    }


def _visited_cells(result):
    """(x bin, second-channel bin) of every visited state, computed here from the table's states."""
    bins = result.settings.discretizer.bins
    cells = np.unravel_index(result.q_table.states, tuple(bins))
    return {(int(a), int(b)) for a, b in zip(cells[0], cells[1])}


@pytest.mark.parametrize("name", ["fm0", "fm3", "xdv"])
def test_projection_knows_the_visited_cells(runs, name):
    r = runs[name]
    s = r.settings
    low, high = s.channel_bounds()
    p = project_xv(r.q_table, s.modality.channels, s.discretizer.bins, low, high)
    assert {tuple(map(int, c)) for c in np.argwhere(p.visited)} == _visited_cells(r)
    assert 0 < p.visited.sum() < p.visited.size  # a short run leaves cells unvisited


@pytest.mark.parametrize("name, unit", [("fm0", "v (position units / step)"), ("xdv", "dv (position units / step²)")])
def test_q_table_figure_masks_unvisited_cells_and_labels_units(runs, name, unit):
    r = runs[name]
    fig = q_table_figure(r)
    greedy_axes = [ax for ax in fig.axes if ax.get_title() == "greedy action"]
    assert len(greedy_axes) == 1  # column titles on the top row only
    last_row = [ax for ax in fig.axes if ax.get_ylabel().startswith(f"episode {r.episodes}\n")]
    assert last_row and last_row[0].get_ylabel().endswith(unit)
    # the final table's greedy map: category 3 ("not visited") exactly where no visited state falls
    maps = [ax.images[0].get_array() for ax in fig.axes if ax.images and ax.images[0].get_cmap().N == 4]
    final = np.asarray(maps[-1]).T
    visited = {tuple(map(int, c)) for c in np.argwhere(final != 3)}
    assert visited == _visited_cells(r)
    assert fig.texts[0].get_window_extent().y0 > max(ax.title.get_window_extent().y1 for ax in fig.axes)
    plt.close(fig)


def test_trajectory_panels_draw_at_most_twelve_episodes_and_say_so(runs):
    r = runs["fm0"]  # 47 recorded episodes: 16 per third
    fig = trajectory_figure(r)
    assert len(fig.axes) == 3  # one panel a third: the loop below checks each
    for ax in fig.axes:
        paths = [line for line in ax.lines if line.get_linestyle() != "None" and len(line.get_xdata()) > 2]
        assert len(paths) == MAX_LINES
        assert f"{MAX_LINES} of " in ax.get_title()
    plt.close(fig)


def test_reward_band_reaches_the_last_episode_and_the_legend_is_outside(runs):
    r = runs["fm0"]  # 230 episodes: windows of 100 leave a last partial one of 30
    fig = reward_figure(r)
    (ax,) = fig.axes
    mean = next(line for line in ax.lines if line.get_drawstyle() == "steps-post")
    assert mean.get_xdata()[-1] == r.episodes
    assert mean.get_ydata()[-1] == pytest.approx(r.rewards[200:].mean())
    assert ax.get_legend() is None and fig.legends
    plt.close(fig)


def test_epsilon_is_drawn_on_a_log_axis(runs):
    fig = epsilon_figure(runs["fm0"])
    assert fig.axes[0].get_yscale() == "log"
    assert np.all(fig.axes[0].lines[0].get_ydata() > 0)
    plt.close(fig)
