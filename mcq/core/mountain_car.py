"""MountainCar-v0's constants, the one home for them in mcq.

These are the values of ``gymnasium/envs/classic_control/mountain_car.py`` and of the
environment's registration (``max_episode_steps=200``, ``reward_threshold=-110``).
``tests/test_dynamics.py`` holds them against a real ``gymnasium.make("MountainCar-v0")``,
so a Gymnasium release that changed one would fail a test rather than silently drift.
The compiled dynamics, the channel bounds, the kernel's reward and the figures' goal line
all read them from here.
"""

from __future__ import annotations

__all__ = [
    "ENV_ID",
    "MIN_POSITION",
    "MAX_POSITION",
    "MAX_SPEED",
    "FORCE",
    "GRAVITY",
    "GOAL_POSITION",
    "GOAL_VELOCITY",
    "RESET_LOW",
    "RESET_HIGH",
    "STEP_REWARD",
    "MAX_EPISODE_STEPS",
    "REWARD_THRESHOLD",
]

ENV_ID = "MountainCar-v0"
MIN_POSITION = -1.2
MAX_POSITION = 0.6
MAX_SPEED = 0.07
FORCE = 0.001
GRAVITY = 0.0025
GOAL_POSITION = 0.5
GOAL_VELOCITY = 0.0
RESET_LOW = -0.6
"""Lower end of the uniform start position (velocity starts at 0)."""
RESET_HIGH = -0.4
STEP_REWARD = -1.0
"""Reward of every step, the goal step included."""
MAX_EPISODE_STEPS = 200
"""The registered time limit."""
REWARD_THRESHOLD = -110.0
"""The registered ``reward_threshold``: mean return over 100 episodes that counts as solved."""
