"""The kernel's MountainCar dynamics against Gymnasium's own environment, bit for bit."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from mcq.core.dynamics import reset_position, rollout, step
from mcq.core.mountain_car import MIN_POSITION
from mcq.core.seeding import env_rng


def _random(seed):
    rng = np.random.default_rng(1000 + seed)
    return lambda obs, t: int(rng.integers(0, 3))


def _pump(seed):
    """Push along the velocity: the energy-pumping policy that reaches the goal."""
    return lambda obs, t: 2 if obs[1] >= 0 else 0


def _wall(seed):
    """Pump only in the left half and push left elsewhere: the car slams into the left wall."""
    return lambda obs, t: 2 if obs[1] > 0 and obs[0] < -0.3 else 0


def _gym_episode(policy, seed, max_steps):
    env = gym.make("MountainCar-v0", max_episode_steps=max_steps)
    obs, _ = env.reset(seed=seed)
    start = float(env.unwrapped.state[0])
    observations, actions, terminated, truncated = [obs], [], [], []
    while True:
        action = policy(obs, len(actions))
        obs, _, term, trunc, _ = env.step(action)
        observations.append(obs)
        actions.append(action)
        terminated.append(term)
        truncated.append(trunc)
        if term or trunc:
            break
    env.close()
    return start, np.array(observations), np.array(actions, dtype=np.int64), np.array(terminated), np.array(truncated)


def _assert_replays(policy, seed, max_steps=200):
    start, obs, actions, terminated, truncated = _gym_episode(policy, seed, max_steps)
    k_obs, k_term, k_trunc = rollout(start, 0.0, actions, max_steps)
    assert k_obs.dtype == np.float32 and obs.dtype == np.float32
    assert k_obs.tobytes() == obs.tobytes()
    assert np.array_equal(k_term, terminated) and np.array_equal(k_trunc, truncated)
    return obs, terminated, truncated


@pytest.mark.parametrize("seed", range(6))
def test_random_actions_replay_identically(seed):
    _, terminated, truncated = _assert_replays(_random(seed), seed)
    assert truncated[-1] and not terminated.any()


@pytest.mark.parametrize("seed", range(6))
def test_energy_pumping_reaches_the_goal_identically(seed):
    _, terminated, _ = _assert_replays(_pump(seed), seed)
    assert terminated[-1]


def test_left_wall_hits_replay_identically():
    hits = 0
    for seed in range(6):
        obs, _, _ = _assert_replays(_wall(seed), seed)
        stopped = (obs[:, 0] == np.float32(MIN_POSITION)) & (obs[:, 1] == 0.0)  # the wall stops the car
        hits += int(stopped[1:].sum())
    assert hits >= 12  # twice per episode


def test_goal_on_the_time_limit_is_terminated_and_truncated():
    _, _, actions, _, _ = _gym_episode(_pump(0), 0, 200)
    limit = len(actions)  # the step that reaches the goal is also the last allowed one
    _, terminated, truncated = _assert_replays(_pump(0), 0, max_steps=limit)
    assert terminated[-1] and truncated[-1]


@pytest.mark.parametrize("seed", [0, 1, 7, 123456])
def test_reset_draws_gymnasiums_start(seed):
    env = gym.make("MountainCar-v0")
    env.reset(seed=seed)
    rng = env_rng(seed)
    for _ in range(5):  # the seeded reset, then unseeded ones continuing the stream
        assert reset_position(rng) == float(env.unwrapped.state[0])
        env.reset()
    env.close()


def test_step_is_the_documented_update():
    position, velocity, terminated = step(-0.5, 0.0, 2)
    v = 0.0 + 0.001 + np.cos(3 * -0.5) * -0.0025
    assert velocity == v and position == -0.5 + v and not terminated


def test_mountain_car_constants_are_gymnasiums():
    """mcq.core.mountain_car is the one home of these numbers; they must be Gymnasium's own."""
    from mcq.core import mountain_car as mc

    env = gym.make(mc.ENV_ID)
    car = env.unwrapped
    assert (car.min_position, car.max_position, car.max_speed) == (mc.MIN_POSITION, mc.MAX_POSITION, mc.MAX_SPEED)
    assert (car.force, car.gravity) == (mc.FORCE, mc.GRAVITY)
    assert (car.goal_position, car.goal_velocity) == (mc.GOAL_POSITION, mc.GOAL_VELOCITY)
    assert env.spec.max_episode_steps == mc.MAX_EPISODE_STEPS
    assert env.spec.reward_threshold == mc.REWARD_THRESHOLD
    env.reset(seed=0)
    _, reward, *_ = env.step(1)
    assert reward == mc.STEP_REWARD
    env.close()
