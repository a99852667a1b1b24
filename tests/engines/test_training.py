"""Short trainings through the real Gymnasium environment."""

import numpy as np
import pytest

from mcq.config.schema import settings_from_dict
from mcq.core.metrics import episodes_to_solve
from mcq.engines.training import train


def _settings(compose, *overrides):
    return settings_from_dict(compose("engine=gym", "tracking.enabled=false", *overrides))


def test_same_seed_gives_identical_episode_arrays(compose):
    a = train(_settings(compose, "run.max_episodes=30", "run.seed=4", "eval.every=0"))  # training's arrays
    b = train(_settings(compose, "run.max_episodes=30", "run.seed=4", "eval.every=0"))
    for name in ("rewards", "lengths", "won", "epsilons"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes()
    assert a.q_table.equals(b.q_table) and a.trajectories.equals(b.trajectories)
    c = train(_settings(compose, "run.max_episodes=30", "run.seed=5", "eval.every=0"))
    assert not a.q_table.equals(c.q_table)


@pytest.mark.parametrize("modality", ["fm1", "fm2"])
def test_dense_and_sparse_tables_learn_identically(compose, modality):
    common = (f"modality={modality}", "run.max_episodes=25", "run.seed=2", "eval.every=0")  # learning, not evaluation
    d = train(_settings(compose, *common, "agent.table=dense"))
    s = train(_settings(compose, *common, "agent.table=sparse"))
    assert d.q_table.dense and not s.q_table.dense
    assert d.rewards.tobytes() == s.rewards.tobytes() and d.lengths.tobytes() == s.lengths.tobytes()
    assert d.q_table.equals(s.q_table)


@pytest.mark.slow
def test_fm0_solves_and_stops_at_ten_consecutive_wins(compose):
    # no greedy evaluation: as many Gymnasium steps again as the training, and not what is checked here
    r = train(_settings(compose, "run.max_episodes=1500", "run.snapshot_episodes=[100,200,5000]", "eval.every=0"))
    solve = episodes_to_solve(r.won, 10)
    assert solve is not None and r.episodes == solve  # stopped right there
    assert r.won[-10:].all() and not r.won[-11]
    assert np.all(r.lengths[r.won] < 200) and np.all(r.lengths[~r.won] == 200)
    assert np.array_equal(r.rewards, -r.lengths.astype(float))
    assert r.epsilons[0] == 0.95 and r.epsilons[1] == 0.95 * 0.35
    assert sorted(r.snapshots) == [100, 200]  # 5000 is past the run
    t = r.trajectories
    assert t.episodes[-1] == r.episodes  # the solving episode is kept
    assert all(e % 25 == 0 for e in t.episodes[:-1])
    x, v, a = t.episode(t.episodes.size - 1)
    assert x.size == r.lengths[-1] + 1 and a[-1] == -1 and x[-1] >= 0.5
    assert x.dtype == np.float32 and -0.6 <= x[0] <= -0.4 and v[0] == 0


def test_fm3_at_25_bins_runs_on_a_sparse_table(compose):
    s = _settings(compose, "modality=fm3", "discretizer.bins=25", "run.max_episodes=5")
    assert s.n_states == 25**6 and not s.dense_table
    r = train(s)
    assert not r.q_table.dense and r.states_visited == r.q_table.states.size > 50
    assert r.q_table_bytes < 50 * 2**20


def test_unsolved_run_ends_at_max_episodes_and_keeps_its_last_trajectory(compose):
    r = train(_settings(compose, "modality=fm4", "run.max_episodes=7", "run.record_every=3"))
    assert r.episodes == 7
    assert r.trajectories.episodes.tolist() == [3, 6, 7]
