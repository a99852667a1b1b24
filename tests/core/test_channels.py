import gymnasium as gym
import numpy as np
import pytest

from mcq.core.channels import CHANNELS, MODALITIES, channel_bounds, channel_ids, modality_label
from mcq.engines.feedback_wrapper import FeedbackChannels


def test_table_ii_presets():
    assert MODALITIES["fm0"] == ("x", "v")
    assert MODALITIES["fm3"] == CHANNELS
    assert MODALITIES["fm4"] == ("x",)  # position only, unlike the paper's code


@pytest.mark.parametrize("name", sorted(MODALITIES))
def test_wrapper_first_step_has_zero_deltas_and_previous_equals_current(name):
    env = FeedbackChannels(gym.make("MountainCar-v0"), CHANNELS)
    obs, _ = env.reset(seed=3)
    raw = env.last_observation
    x, v, xp, vp, dx, dv = obs
    assert (x, v) == (np.float64(raw[0]), np.float64(raw[1]))
    assert (xp, vp, dx, dv) == (x, v, 0.0, 0.0)
    sub = FeedbackChannels(gym.make("MountainCar-v0"), MODALITIES[name])
    sub_obs, _ = sub.reset(seed=3)
    assert sub_obs.shape == (len(MODALITIES[name]),)
    assert np.array_equal(sub_obs, obs[channel_ids(MODALITIES[name])])


def test_wrapper_tracks_previous_step_and_resets_it():
    env = FeedbackChannels(gym.make("MountainCar-v0"), CHANNELS)
    env.reset(seed=0)
    prev = env.last_observation.copy()
    obs, *_ = env.step(2)
    cur = env.last_observation
    assert obs[2] == np.float64(prev[0]) and obs[3] == np.float64(prev[1])
    assert obs[4] == np.float64(cur[0]) - np.float64(prev[0])
    assert obs[5] == np.float64(cur[1]) - np.float64(prev[1])
    obs, _ = env.reset()
    assert obs[4] == 0.0 and obs[5] == 0.0


def test_physical_bounds_contain_every_delta_of_ordinary_steps():
    low, high = channel_bounds(CHANNELS, "physical")
    env = FeedbackChannels(gym.make("MountainCar-v0"), CHANNELS)
    rng = np.random.default_rng(0)
    env.reset(seed=1)
    ordinary = 0
    for _ in range(2000):
        obs, _, term, trunc, _ = env.step(int(rng.integers(3)))
        at_left_bound = env.last_observation[0] <= np.float32(-1.2)
        assert at_left_bound or (np.all(obs[4:] >= low[4:] - 1e-7) and np.all(obs[4:] <= high[4:] + 1e-7)), obs
        ordinary += not at_left_bound
        if term or trunc:
            env.reset()
    assert ordinary >= 1000  # the steps checked: most of them (a step into the wall is no ordinary one)


def test_paper_bounds_double_the_deltas():
    low, high = channel_bounds(["dx", "dv"], "paper")
    assert low.tolist() == [-2.4, -0.14] and high.tolist() == [1.2, 0.14]


def test_unknown_channel_and_mode_raise():
    with pytest.raises(ValueError, match="unknown channel 'z'"):
        channel_ids(["x", "z"])
    with pytest.raises(ValueError, match="unknown bounds mode"):
        channel_bounds(["x"], "tight")


def test_modality_label_names_custom_lists_by_channels():
    assert modality_label("fm2", ["x", "v", "dx", "dv"]) == "fm2"
    assert modality_label("fm0", ["x", "dv"]) == "x+dv"


def test_wrapper_space_includes_the_modality_overrides():
    """fm4_paper squeezes v into x's bounds; the wrapper's declared space must say so."""
    env = FeedbackChannels(gym.make("MountainCar-v0"), ["x", "v"], "physical", {"v": [-1.2, 0.6]})
    assert env.observation_space.low.tolist() == [-1.2, -1.2]
    assert env.observation_space.high.tolist() == [0.6, 0.6]
