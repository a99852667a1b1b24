"""Epsilon-greedy exploration with a per-episode multiplicative decay (the paper's Eq. 3)."""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["next_epsilon", "epsilon_schedule"]


@njit(cache=True, nogil=True)
def next_epsilon(epsilon, decay, minimum):
    """Epsilon for the next episode: ``max(epsilon * decay, minimum)``."""
    e = epsilon * decay
    return e if e > minimum else minimum


def epsilon_schedule(start: float, decay: float, minimum: float, episodes: int) -> np.ndarray:
    """Epsilon used in each of the first ``episodes`` episodes (for plots and tests)."""
    out = np.empty(episodes, dtype=np.float64)
    e = float(start)
    for i in range(episodes):
        out[i] = e
        e = next_epsilon(e, decay, minimum)
    return out
