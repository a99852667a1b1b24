"""Summary metrics and windowed series of a run, computed from its per-episode arrays.

Kept apart from the engines so that the same numbers come out whichever engine ran, and so
that a report can recompute them from the logged ``episodes.npz`` alone.
"""

from __future__ import annotations

import numpy as np

from mcq.stop_rule import win_streaks

__all__ = ["episodes_to_solve", "window_stats", "summary_metrics"]


def episodes_to_solve(won: np.ndarray, wins_to_solve: int) -> int | None:
    """Episode number (1-based) at which the streak first reached ``wins_to_solve``."""
    streaks = win_streaks(won)
    hit = np.flatnonzero(streaks >= wins_to_solve)
    return int(hit[0]) + 1 if hit.size else None


def window_stats(
    rewards: np.ndarray, every: int, partial: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Min, mean and max reward of each complete window of ``every`` episodes.

    Returns the episode that closes each window (the series' step) and the three statistics.
    ``partial=True`` keeps the last, shorter window too (closed by the run's last episode): a
    run stops when it solves, so its solving episodes are often in that window.
    """
    n = rewards.size // every
    blocks = rewards[: n * every].reshape(n, every)
    steps = (np.arange(n, dtype=np.int64) + 1) * every
    lo, mean, hi = blocks.min(axis=1), blocks.mean(axis=1), blocks.max(axis=1)
    rest = rewards[n * every :]
    if partial and rest.size:
        steps = np.append(steps, rewards.size)
        lo, mean, hi = np.append(lo, rest.min()), np.append(mean, rest.mean()), np.append(hi, rest.max())
    return steps, lo, mean, hi


def summary_metrics(rewards, lengths, won, wins_to_solve: int) -> dict[str, float]:
    """The run's scalar metrics (training-loop timing and table size are added by the caller)."""
    solve = episodes_to_solve(won, wins_to_solve)
    upto = solve if solve is not None else rewards.size
    out: dict[str, float] = {
        "solved": 1.0 if solve is not None else 0.0,
        "max_win_streak": float(win_streaks(won).max(initial=0)),
        "mean_reward_before_solve": float(rewards[:upto].mean()),
        "reward_min": float(rewards.min()),
        "reward_mean": float(rewards.mean()),
        "reward_max": float(rewards.max()),
        "steps_total": float(lengths.sum()),
        "episodes": float(rewards.size),
    }
    if solve is not None:
        out["episodes_to_solve"] = float(solve)
    return out
