"""Greedy replays of logged Q-tables: the policy replayed is exactly the agent's."""

import numpy as np

from mcq.config.schema import settings_from_dict
from mcq.core.q_table import QTableData
from mcq.engines.greedy_rollout import GreedyPolicy, greedy_trajectories
from mcq.engines.training import train


def test_visited_rows_and_hashed_initial_values_rebuild_the_whole_table(compose):
    s = settings_from_dict(compose("run.max_episodes=40", "agent.table=dense", "tracking.enabled=false"))
    t = train(s).q_table
    assert t.full is not None and 0 < t.states.size < t.n_states
    rows_only = QTableData(t.states, t.values, t.n_states)  # what a sparse table or a big dense one logs
    policy = GreedyPolicy(s, rows_only)
    for state in range(t.n_states):
        assert np.array_equal(policy.values(state), t.full[state]), state
        assert policy(state) == int(np.argmax(t.full[state]))


def test_greedy_episodes_are_the_same_from_a_dense_or_a_sparse_table(compose):
    runs = [
        settings_from_dict(compose("run.max_episodes=60", f"agent.table={kind}", "tracking.enabled=false"))
        for kind in ("dense", "sparse")
    ]
    tables = [train(s).q_table for s in runs]
    (a, won_a), (b, won_b) = (greedy_trajectories(s, t, starts=(7, 8, 9)) for s, t in zip(runs, tables))
    assert a.equals(b) and np.array_equal(won_a, won_b)
    assert a.episodes.tolist() == [1, 2, 3] and a.offsets.size == 4
    x0 = [a.episode(i)[0][0] for i in range(3)]
    assert all(-0.6 <= x <= -0.4 for x in x0) and len(set(x0)) == 3  # one start per seed, the env's own
    assert (a.action[a.offsets[1:] - 1] == -1).all()  # each episode ends with its final state
