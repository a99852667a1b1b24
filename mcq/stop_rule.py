"""When a run stops: after ``wins_to_solve`` consecutive wins, or at ``max_episodes``.

A win is an episode that reached the goal (terminated) rather than hitting the time limit.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["next_streak", "win_streaks"]


@njit(cache=True, nogil=True)
def next_streak(streak, won):
    """Length of the current run of wins after one more episode."""
    return streak + 1 if won else 0


def win_streaks(won) -> np.ndarray:
    """Streak length after each episode (for metrics and tests)."""
    out = np.zeros(len(won), dtype=np.int64)
    s = 0
    for i, w in enumerate(won):
        s = next_streak(s, bool(w))
        out[i] = s
    return out
