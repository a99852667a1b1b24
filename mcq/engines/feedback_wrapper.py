"""The feedback channels as one Gymnasium observation wrapper.

Wrapping the real environment keeps the reference engine honest: everything the agent sees
passes through Gymnasium's own wrapper machinery, and the wrapper can be reused by anyone
who wants mcq's observations in another Gymnasium loop.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from mcq.core.channels import channel_bounds, channel_ids, channel_values

__all__ = ["FeedbackChannels"]


class FeedbackChannels(gym.ObservationWrapper):
    """Replace MountainCar's (x, v) observation by a chosen list of feedback channels.

    The previous step's observation is the wrapper's only state; ``reset`` clears it, so the
    first observation of an episode has ``x_prev == x`` and zero deltas.

    Example:
        >>> env = FeedbackChannels(gym.make("MountainCar-v0"), ["x", "v", "dx"])
        >>> obs, _ = env.reset(seed=0)
        >>> obs.shape, float(obs[2])
        ((3,), 0.0)
    """

    def __init__(self, env: gym.Env, channels, bounds: str = "physical", overrides=None):
        if not isinstance(env.observation_space, gym.spaces.Box) or env.observation_space.shape != (2,):
            raise TypeError(
                f"FeedbackChannels needs a Box observation of shape (2,) (x, v), got {env.observation_space}"
            )
        if len(channels) == 0:
            raise ValueError("channels must name at least one channel")
        super().__init__(env)
        self.channels = tuple(channels)
        self._ids = channel_ids(self.channels)
        low, high = channel_bounds(self.channels, bounds, overrides)
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float64)
        self._prev: np.ndarray | None = None

    @property
    def last_observation(self) -> np.ndarray:
        """The environment's own float32 (x, v) observation of the current step."""
        return self._prev

    def reset(self, **kwargs):
        self._prev = None
        return super().reset(**kwargs)

    def observation(self, observation):
        prev = observation if self._prev is None else self._prev
        self._prev = observation
        out = np.empty(self._ids.shape[0], dtype=np.float64)
        channel_values(observation[0], observation[1], prev[0], prev[1], self._ids, out)
        return out
