"""Greedy episodes of a trained agent, replayed from its logged Q-table.

A run stops the moment it is solved, so the only episodes it records after learning are the
last few, played with whatever epsilon was left. To compare what different agents *learned*,
the report replays each final table greedily (no exploration, no learning) from the same
start positions for every agent, through the real Gymnasium environment and the same
:class:`FeedbackChannels` wrapper the reference engine uses: differences between agents then
come from their policies alone, not from different starts (common random numbers).

The table file holds the visited states; every other state still has its hashed initial
value, which :func:`mcq.q_table.initial_value` recomputes from the run's seed, so the policy
replayed here is exactly the agent's.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np

from mcq.feedback_wrapper import FeedbackChannels
from mcq.q_table import N_ACTIONS, QTableData, initial_value
from mcq.result import Trajectories
from mcq.seeding import q_init_key
from mcq.settings import Settings

__all__ = ["EVAL_STARTS", "GreedyPolicy", "greedy_trajectories"]

#: Environment seeds of the evaluation episodes: one start position each, shared by every
#: agent, and far from the training seeds (0, 1, ...) so no start repeats a training one.
EVAL_STARTS = tuple(range(1_000_000, 1_000_010))


class GreedyPolicy:
    """The greedy action of a logged table in any state (ties to the lowest action)."""

    def __init__(self, settings: Settings, table: QTableData):
        self.table = table
        self.key = q_init_key(settings.run.seed)
        self.q_low, self.q_high = settings.agent.q_init

    def values(self, state: int) -> np.ndarray:
        t = self.table
        if t.full is not None:
            return t.full[state]
        i = np.searchsorted(t.states, state)
        if i < t.states.size and t.states[i] == state:
            return t.values[i]
        return np.array([initial_value(self.key, state, a, self.q_low, self.q_high) for a in range(N_ACTIONS)])

    def __call__(self, state: int) -> int:
        return int(np.argmax(self.values(state)))  # argmax takes the first maximum


def greedy_trajectories(
    settings: Settings, table: QTableData, starts: Sequence[int] = EVAL_STARTS
) -> tuple[Trajectories, np.ndarray]:
    """Play one greedy episode per start seed; returns the (x, v) paths and whether each won."""
    env = FeedbackChannels(
        gym.make(settings.env.id, max_episode_steps=settings.env.max_episode_steps),
        settings.modality.channels,
        settings.discretizer.bounds,
        settings.modality.bounds,
    )
    grid = settings.grid()
    policy = GreedyPolicy(settings, table)
    xs, vs, acts, offsets, won = [], [], [], [0], []
    try:
        for seed in starts:
            ch, _ = env.reset(seed=int(seed))
            terminated = False
            while True:
                obs = env.last_observation
                xs.append(float(obs[0]))
                vs.append(float(obs[1]))
                action = policy(grid.index(ch))
                acts.append(action)
                ch, _, terminated, truncated, _ = env.step(action)
                if terminated or truncated:
                    break
            obs = env.last_observation
            xs.append(float(obs[0]))
            vs.append(float(obs[1]))
            acts.append(-1)
            offsets.append(len(xs))
            won.append(bool(terminated))
    finally:
        env.close()
    traj = Trajectories(
        np.arange(1, len(starts) + 1, dtype=np.int64),
        np.asarray(offsets, dtype=np.int64),
        np.asarray(xs, dtype=np.float32),
        np.asarray(vs, dtype=np.float32),
        np.asarray(acts, dtype=np.int8),
    )
    return traj, np.asarray(won, dtype=bool)
