"""The run's figures, as matplotlib Figures (the caller saves or logs them).

Re-draws the paper's Fig. 2 (Q-table evolution) and Fig. 3 (trajectories) and adds the
reward and epsilon curves. Uses the Agg backend: runs happen on machines with no screen.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402

from mcq.metrics import episodes_to_solve, robust_solve, window_stats  # noqa: E402
from mcq.mountain_car import GOAL_POSITION, MAX_POSITION, MAX_SPEED, MIN_POSITION, REWARD_THRESHOLD  # noqa: E402
from mcq.projection import project_xv  # noqa: E402
from mcq.result import RunResult  # noqa: E402

__all__ = ["q_table_figure", "trajectory_figure", "reward_figure", "epsilon_figure", "eval_figure", "run_figures"]

ACTION_NAMES = ("0: left", "1: none", "2: right")
_ACTION_CMAP = ListedColormap(["tab:blue", "lightgrey", "tab:orange"])


def q_table_figure(result: RunResult) -> plt.Figure:
    """Fig. 2: each action's value and the greedy action over x-v, one row per snapshot."""
    s = result.settings
    low, high = s.channel_bounds()
    tables = sorted(result.snapshots.items()) + [(result.episodes, result.q_table)]
    # A fixed layout: the constrained layout engine doubled the figure's cost, and every run draws it.
    rows = len(tables)
    fig, axes = plt.subplots(rows, 4, figsize=(16, 3.3 * rows + 0.6), squeeze=False)
    fig.subplots_adjust(
        left=0.05,
        right=0.97,
        bottom=0.5 / (3.3 * rows + 0.6) + 0.04,
        top=1 - 0.55 / (3.3 * rows + 0.6),
        wspace=0.38,
        hspace=0.42,
    )
    method = ""
    for row, (ep, table) in enumerate(tables):
        p = project_xv(table, s.modality.channels, s.discretizer.bins, low, high)
        method = p.method
        vals = p.values
        vmin, vmax = (
            np.nanmin(vals) if np.isfinite(vals).any() else 0,
            np.nanmax(vals) if np.isfinite(vals).any() else 1,
        )
        for a in range(3):
            ax = axes[row, a]
            im = ax.imshow(
                vals[:, :, a].T, origin="lower", aspect="auto", extent=p.extent, vmin=vmin, vmax=vmax, cmap="viridis"
            )
            ax.set_title(f"episode {ep}: Q(action {ACTION_NAMES[a]})", fontsize=9)
            fig.colorbar(im, ax=ax, shrink=0.85)
        greedy = np.where(np.isfinite(vals).all(axis=2), np.argmax(np.nan_to_num(vals, nan=-np.inf), axis=2), np.nan)
        ax = axes[row, 3]
        im = ax.imshow(greedy.T, origin="lower", aspect="auto", extent=p.extent, cmap=_ACTION_CMAP, vmin=-0.5, vmax=2.5)
        ax.set_title(f"episode {ep}: greedy action", fontsize=9)
        cb = fig.colorbar(im, ax=ax, ticks=[0, 1, 2], shrink=0.85)
        cb.ax.set_yticklabels(["left", "none", "right"])
        for a in range(4):
            axes[row, a].set_xlabel(f"{p.axes[0]} (position units)")
            if p.axes[1] == "-":
                axes[row, a].set_ylabel("(no velocity channel)")
                axes[row, a].set_yticks([])
            else:
                axes[row, a].set_ylabel(f"{p.axes[1]} (position units / step)")
    fig.suptitle(
        f"Q-table evolution, {s.modality.label}, bins {_bins(s)}, decay {s.agent.epsilon_decay:g} ({method})",
        fontsize=11,
    )
    return fig


def trajectory_figure(result: RunResult) -> plt.Figure:
    """Fig. 3: x-v phase portraits of the recorded episodes, in thirds of the run."""
    t = result.trajectories
    k = t.episodes.size
    parts = [p for p in np.array_split(np.arange(k), 3) if p.size] or [np.arange(0)]
    fig, axes = plt.subplots(1, len(parts), figsize=(5 * len(parts), 4.2), squeeze=False, layout="constrained")
    for j, idx in enumerate(parts):
        ax = axes[0, j]
        for i in idx:
            x, v, _ = t.episode(i)
            ax.plot(x, v, lw=0.6, alpha=0.6)
            ax.plot(x[0], v[0], "o", color="black", ms=3)
            ax.plot(x[-1], v[-1], "o", color="red", ms=3)
        ax.axvline(GOAL_POSITION, color="red", lw=1.2, ls="--", label=f"goal x = {GOAL_POSITION:g}")
        ax.set_xlim(MIN_POSITION - 0.05, MAX_POSITION + 0.05)
        ax.set_ylim(-MAX_SPEED * 1.07, MAX_SPEED * 1.07)
        ax.set_xlabel("x (position)")
        ax.set_ylabel("v (velocity)")
        if idx.size:
            ax.set_title(f"episodes {t.episodes[idx[0]]}-{t.episodes[idx[-1]]} ({idx.size} recorded)", fontsize=9)
        ax.legend(loc="upper left", fontsize=8)
    s = result.settings
    fig.suptitle(
        f"State trajectories, {s.modality.label}: every {s.run.record_every}th episode and the last "
        "(start black, end red)",
        fontsize=11,
    )
    return fig


def reward_figure(result: RunResult) -> plt.Figure:
    s = result.settings
    eps = np.arange(1, result.episodes + 1)
    fig, ax = plt.subplots(figsize=(9, 4.5), layout="constrained")
    ax.plot(eps, result.rewards, lw=0.5, color="grey", alpha=0.6, label="episode reward")
    steps, lo, mean, hi = window_stats(result.rewards, s.run.stats_every)
    if steps.size:
        # each window spans (end - every, end]: draw it as a flat step over that span
        xs = np.append(steps - s.run.stats_every, steps[-1])
        w = s.run.stats_every
        ax.fill_between(
            xs,
            np.append(lo, lo[-1]),
            np.append(hi, hi[-1]),
            step="post",
            alpha=0.2,
            color="tab:blue",
            label=f"min-max per {w} episodes",
        )
        ax.plot(xs, np.append(mean, mean[-1]), drawstyle="steps-post", color="tab:blue", label=f"mean per {w} episodes")
    solve = episodes_to_solve(result.won, s.run.wins_to_solve)
    if solve is not None:
        ax.axvline(solve, color="tab:green", ls="--", label=f"solved at episode {solve}")
    ax.set_xlabel("episode")
    ax.set_ylabel("reward (sum over the episode)")
    ax.set_title(f"Reward per episode, {s.modality.label}")
    ax.legend(loc="lower right", fontsize=8)
    return fig


def epsilon_figure(result: RunResult) -> plt.Figure:
    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    ax.plot(np.arange(1, result.episodes + 1), result.epsilons, color="tab:purple")
    ax.set_xlabel("episode")
    ax.set_ylabel("epsilon (probability of a random action)")
    ax.set_title(
        f"Epsilon per episode (start {result.settings.agent.epsilon:g}, decay {result.settings.agent.epsilon_decay:g})"
    )
    return fig


def eval_figure(result: RunResult) -> plt.Figure:
    """Greedy success and mean return over the training episodes, with the streak and robust solves."""
    s, e = result.settings, result.evaluation
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 6), sharex=True, layout="constrained")
    top.plot(e.episodes, e.success, "o-", ms=3, color="tab:blue", label="greedy success")
    top.axhline(s.eval.threshold, color="grey", ls=":", label=f"threshold {s.eval.threshold:g}")
    bottom.plot(e.episodes, e.return_mean, "o-", ms=3, color="tab:blue", label="greedy mean return")
    bottom.axhline(REWARD_THRESHOLD, color="grey", ls=":", label=f"Gymnasium reward_threshold {REWARD_THRESHOLD:g}")
    solve = episodes_to_solve(result.won, s.run.wins_to_solve)
    robust = robust_solve(e.episodes, e.success, s.eval.every, s.eval.threshold, s.eval.consecutive)
    for ax in (top, bottom):
        if solve is not None:
            ax.axvline(solve, color="tab:green", ls="--", label=f"streak solve, episode {solve}")
        if robust is not None:
            ax.axvline(robust, color="tab:purple", ls="-.", label=f"robust solve, episode {robust}")
        ax.legend(loc="lower right", fontsize=8)
    top.set_ylim(-0.03, 1.03)
    top.set_ylabel(f"share of {s.eval.starts} starts reaching the goal")
    bottom.set_ylabel("mean return over the starts")
    bottom.set_xlabel("training episode")
    top.set_title(
        f"Greedy evaluation, {s.modality.label}: every {s.eval.every} episodes from {s.eval.starts} fixed starts "
        f"(robust: {s.eval.consecutive} in a row >= {s.eval.threshold:g})",
        fontsize=10,
    )
    return fig


def run_figures(result: RunResult) -> dict[str, plt.Figure]:
    """All figures of a run, by file name."""
    figures = {
        "q_table_evolution.png": q_table_figure(result),
        "trajectories.png": trajectory_figure(result),
        "reward.png": reward_figure(result),
        "epsilon.png": epsilon_figure(result),
    }
    if result.evaluation is not None and result.evaluation.episodes.size:
        figures["eval.png"] = eval_figure(result)
    return figures


def _bins(s) -> str:
    b = s.discretizer.bins
    return str(b[0]) if len(set(b)) == 1 else "x".join(map(str, b))
