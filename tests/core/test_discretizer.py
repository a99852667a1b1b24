import gymnasium as gym
import numpy as np
import pytest
from gymnasium.wrappers import DiscretizeObservation

from mcq.core.channels import CHANNELS, channel_bounds
from mcq.core.discretizer import UniformGrid


class _BoxEnv(gym.Env):
    """An environment whose only job is to hold an observation space for the wrapper."""

    def __init__(self, low, high):
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float64)
        self.action_space = gym.spaces.Discrete(1)


@pytest.mark.parametrize("mode", ["physical", "paper"])
@pytest.mark.parametrize("bins", [1, 3, 10, 25, (7, 3, 10, 25, 4, 2)])
def test_agrees_with_gymnasium_discretize_observation(mode, bins):
    low, high = channel_bounds(CHANNELS, mode)
    grid = UniformGrid.build(low, high, bins)
    ref = DiscretizeObservation(_BoxEnv(low, high), bins=bins if isinstance(bins, int) else tuple(bins))
    rng = np.random.default_rng(0)
    span = high - low
    samples = [low + span * rng.uniform(-0.2, 1.2, size=low.size) for _ in range(3000)]
    # the edges themselves, both bounds and values just beside them are where rounding bites
    for d in range(low.size):
        for e in np.linspace(low[d], high[d], grid.bins[d] + 1):
            for v in (e, np.nextafter(e, -np.inf), np.nextafter(e, np.inf)):
                s = (low + high) / 2
                s[d] = v
                samples.append(s)
    for s in samples:
        assert grid.index(s) == ref.observation(s), s


def test_values_outside_the_bounds_clip_into_the_end_bins():
    grid = UniformGrid.build([-1.0, 0.0], [1.0, 1.0], [4, 5])
    assert grid.index([-5.0, -5.0]) == 0
    assert grid.index([5.0, 5.0]) == 4 * 5 - 1
    assert grid.index([1.0, 1.0]) == 4 * 5 - 1  # the high bound itself is in the last bin
    assert grid.index([-1.0, 0.0]) == 0
    assert np.unravel_index(grid.index([0.9, -3.0]), (4, 5)) == (3, 0)


def test_rejects_bad_bins_and_bounds():
    with pytest.raises(ValueError, match="bins must be >= 1"):
        UniformGrid.build([0.0], [1.0], 0)
    with pytest.raises(ValueError, match="high bound"):
        UniformGrid.build([1.0], [1.0], 3)


def test_fm3_at_25_bins_has_the_full_state_count():
    low, high = channel_bounds(CHANNELS)
    assert UniformGrid.build(low, high, 25).n_states == 25**6
