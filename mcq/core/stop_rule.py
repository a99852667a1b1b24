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
    """Streak length after each episode (for metrics and tests): :func:`next_streak` applied
    episode after episode, computed as the distance to the last loss.

    Calling the compiled rule once per episode from Python cost about 25 ms for a
    10,000-episode run, three times in each run's record; the tests check both agree.
    """
    won = np.asarray(won, dtype=bool)
    episode = np.arange(1, won.size + 1, dtype=np.int64)
    last_loss = np.maximum.accumulate(np.where(won, 0, episode))
    return episode - last_loss
