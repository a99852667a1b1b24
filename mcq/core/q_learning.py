"""The tabular Q-learning update and greedy choice, shared by both engines.

The update is the paper's Eq. (2) in its own arithmetic form,
``q <- (1 - alpha) * q + alpha * target``. The step that reaches the goal is terminal: its
target is ``goal_reward`` with no bootstrap. A time-limit truncation is not terminal (the
episode was cut, the state still has a future), so it bootstraps from ``max_a Q(s', a)``.
"""

from __future__ import annotations

from numba import njit

from mcq.core.q_table import N_ACTIONS, initial_value, table_find

__all__ = ["greedy_action", "greedy_lookup", "td_target", "td_update"]


@njit(cache=True, nogil=True)
def greedy_action(values, slot):
    """Action of highest value in a row; ties go to the lowest action."""
    best = 0
    for a in range(1, values.shape[1]):
        if values[slot, a] > values[slot, best]:
            best = a
    return best


@njit(cache=True, nogil=True)
def greedy_lookup(dense, keys, values, state, key, q_low, q_high):
    """Greedy action in ``state`` without touching the table (ties to the lowest action).

    A state the table has not seen yet has its hashed initial values, computed here rather
    than inserted, which is what :func:`greedy_action` would see after an insertion.
    """
    s = table_find(dense, keys, state)
    if s >= 0:
        return greedy_action(values, s)
    best = 0
    best_value = initial_value(key, state, 0, q_low, q_high)
    for a in range(1, N_ACTIONS):
        v = initial_value(key, state, a, q_low, q_high)
        if v > best_value:
            best = a
            best_value = v
    return best


@njit(cache=True, nogil=True)
def td_target(values, next_slot, reward, terminated, gamma, goal_reward):
    """One-step target: ``goal_reward`` on reaching the goal, else ``r + gamma * max Q(s')``."""
    if terminated:
        return goal_reward
    best = values[next_slot, 0]
    for a in range(1, values.shape[1]):
        if values[next_slot, a] > best:
            best = values[next_slot, a]
    return reward + gamma * best


@njit(cache=True, nogil=True)
def td_update(values, slot, action, target, alpha):
    """Move Q(s, a) toward ``target`` by the learning rate."""
    values[slot, action] = (1.0 - alpha) * values[slot, action] + alpha * target
