"""Epsilon-greedy exploration with a per-episode multiplicative decay (the paper's Eq. 3)."""

from __future__ import annotations

from numba import njit

__all__ = ["next_epsilon"]


@njit(cache=True, nogil=True)
def next_epsilon(epsilon, decay, minimum):
    """Epsilon for the next episode: ``max(epsilon * decay, minimum)``."""
    e = epsilon * decay
    return e if e > minimum else minimum
