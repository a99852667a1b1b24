import numpy as np

from mcq.core.exploration import next_epsilon
from mcq.core.metrics import episodes_to_solve, summary_metrics, window_stats
from mcq.core.q_learning import greedy_action, td_target, td_update
from mcq.core.stop_rule import next_streak, win_streaks


def test_terminal_step_targets_goal_reward_without_bootstrap():
    q = np.array([[0.0, 0.0, 0.0], [5.0, 9.0, 1.0]])
    assert td_target(q, 1, -1.0, True, 0.95, 0.0) == 0.0
    assert td_target(q, 1, -1.0, True, 0.95, 3.5) == 3.5


def test_truncated_or_ordinary_step_bootstraps_from_the_best_next_value():
    q = np.array([[0.0, 0.0, 0.0], [5.0, 9.0, 1.0]])
    assert td_target(q, 1, -1.0, False, 0.95, 0.0) == -1.0 + 0.95 * 9.0


def test_update_is_the_papers_convex_combination():
    q = np.array([[2.0, 1.0, 0.5]])
    td_update(q, 0, 1, -3.0, 0.1)
    assert q[0, 1] == (1 - 0.1) * 1.0 + 0.1 * -3.0
    assert q[0, 0] == 2.0 and q[0, 2] == 0.5


def test_greedy_ties_go_to_the_lowest_action():
    assert greedy_action(np.array([[1.0, 1.0, 1.0]]), 0) == 0
    assert greedy_action(np.array([[0.0, 2.0, 2.0]]), 0) == 1
    assert greedy_action(np.array([[0.0, 1.0, 2.0]]), 0) == 2


def test_epsilon_decays_per_episode_to_its_floor():
    assert next_epsilon(0.95, 0.35, 0.0) == 0.95 * 0.35
    assert next_epsilon(0.01, 0.5, 0.02) == 0.02
    sched = [0.95]
    for _ in range(5):
        sched.append(next_epsilon(sched[-1], 0.5, 0.1))
    assert sched == [0.95, 0.475, 0.2375, 0.11875, 0.1, 0.1]


def test_stop_rule_counts_consecutive_wins():
    won = np.array([1, 1, 0, 1, 1, 1, 0, 1], dtype=bool)
    assert win_streaks(won).tolist() == [1, 2, 0, 1, 2, 3, 0, 1]
    rng = np.random.default_rng(0)  # the same as the compiled rule applied episode after episode
    for wins in [rng.random(n) < p for n in (0, 1, 7, 2000) for p in (0.0, 0.3, 0.9, 1.0)]:
        streak, expected = 0, []
        for w in wins:
            streak = next_streak(streak, bool(w))
            expected.append(streak)
        got = win_streaks(wins)
        assert got.dtype == np.int64 and got.tolist() == expected
    assert next_streak(4, False) == 0 and next_streak(4, True) == 5
    assert episodes_to_solve(won, 3) == 6
    assert episodes_to_solve(won, 4) is None


def test_summary_and_window_metrics():
    rewards = np.array([-200.0, -200.0, -150.0, -120.0, -110.0, -100.0, -200.0])
    lengths = -rewards.astype(np.int64)
    won = rewards > -200
    m = summary_metrics(rewards, lengths, won, wins_to_solve=3)
    assert m["solved"] == 1.0 and m["episodes_to_solve"] == 5.0
    assert m["max_win_streak"] == 4.0
    assert m["mean_reward_before_solve"] == rewards[:5].mean()
    assert (m["reward_min"], m["reward_max"]) == (-200.0, -100.0)
    assert m["steps_total"] == lengths.sum()
    steps, lo, mean, hi = window_stats(rewards, 3)
    assert steps.tolist() == [3, 6]
    assert lo.tolist() == [-200.0, -120.0] and hi.tolist() == [-150.0, -100.0]
    assert mean.tolist() == [rewards[:3].mean(), rewards[3:6].mean()]
    steps, lo, mean, hi = window_stats(rewards, 3, partial=True)  # the last, shorter window kept
    assert steps.tolist() == [3, 6, 7] and lo.tolist() == [-200.0, -120.0, -200.0] and hi[-1] == -200.0
    assert mean.tolist() == [rewards[:3].mean(), rewards[3:6].mean(), -200.0]
    unsolved = summary_metrics(rewards, lengths, won, wins_to_solve=5)
    assert unsolved["solved"] == 0.0 and "episodes_to_solve" not in unsolved
    assert unsolved["mean_reward_before_solve"] == rewards.mean()
