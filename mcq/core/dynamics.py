"""MountainCar-v0's dynamics as compiled functions, computed exactly as Gymnasium computes them.

``gymnasium/envs/classic_control/mountain_car.py`` keeps its state in float64 and hands out a
float32 copy as the observation; :func:`step` is that ``step()`` line for line (the same
operations in the same order, no fused multiply-add, no fast-math), :func:`reset_position`
is its ``reset()`` draw, and the ``TimeLimit`` wrapper's truncation is ``steps >= limit``.
The fast kernel calls these; :func:`rollout` replays an action sequence from Python so that
a test can hold the result against Gymnasium's, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mcq.core.mountain_car import (
    FORCE,
    GOAL_POSITION,
    GOAL_VELOCITY,
    GRAVITY,
    MAX_POSITION,
    MAX_SPEED,
    MIN_POSITION,
    RESET_HIGH,
    RESET_LOW,
)

__all__ = ["step", "reset_position", "rollout"]


@njit(cache=True, nogil=True)
def step(position, velocity, action):
    """One step of the float64 state: returns ``(position, velocity, terminated)``."""
    velocity += (action - 1) * FORCE + math.cos(3 * position) * (-GRAVITY)
    velocity = min(max(velocity, -MAX_SPEED), MAX_SPEED)  # np.clip of a scalar
    position += velocity
    position = min(max(position, MIN_POSITION), MAX_POSITION)
    if position == MIN_POSITION and velocity < 0:
        velocity = 0.0
    terminated = position >= GOAL_POSITION and velocity >= GOAL_VELOCITY
    return position, velocity, terminated


@njit(cache=True, nogil=True)
def reset_position(rng):
    """Start position of an episode, drawn from the environment's generator (velocity is 0)."""
    return rng.uniform(RESET_LOW, RESET_HIGH)


@njit(cache=True, nogil=True)
def rollout(position, velocity, actions, max_steps):
    """Replay ``actions`` from a float64 state until termination, truncation or the last action.

    Returns the float32 observations (start included, shape (T + 1, 2)) and, per step, the
    terminated and truncated flags as Gymnasium's ``TimeLimit(MountainCarEnv)`` reports them.
    """
    n = actions.shape[0]
    obs = np.empty((n + 1, 2), dtype=np.float32)
    terminated = np.zeros(n, dtype=np.bool_)
    truncated = np.zeros(n, dtype=np.bool_)
    obs[0, 0] = np.float32(position)
    obs[0, 1] = np.float32(velocity)
    t = 0
    while t < n:
        position, velocity, done = step(position, velocity, actions[t])
        obs[t + 1, 0] = np.float32(position)
        obs[t + 1, 1] = np.float32(velocity)
        terminated[t] = done
        truncated[t] = t + 1 >= max_steps
        t += 1
        if done or t >= max_steps:
            break
    return obs[: t + 1], terminated[:t], truncated[:t]
