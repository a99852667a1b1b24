"""Greedy evaluation during training: when it happens, from where, and when it stops a run.

Both engines follow this one schedule, so they evaluate after the same episodes and stop at
the same one; only how an evaluation is played differs (the real Gymnasium environment in the
gym engine, the compiled dynamics in the fast one). An evaluation plays the current table
greedily (ties to the lowest action) from the same start states, with no learning and no
draw from the training streams, so training is exactly what it would be without it.

The start states are MountainCar-v0's first ``eval.starts`` resets after seeding it with
``eval.seed``: a Gymnasium environment reset with that seed and then reset again produces
them, and :func:`start_positions` draws the same numbers from the same generator.

Evaluations happen after every ``eval.every``-th training episode (the *scheduled* ones), and
also after the episode that first completes the win streak (so that the policy at the paper's
solve point is known whatever the stop rule) and after the run's last episode.
"""

from __future__ import annotations

import numpy as np

from mcq.core.mountain_car import RESET_HIGH, RESET_LOW
from mcq.core.result import Evaluation
from mcq.core.seeding import env_rng
from mcq.core.settings import EvalSettings

__all__ = ["NEVER", "start_positions", "eval_resets", "EvalSchedule"]

NEVER = np.iinfo(np.int64).max
"""A win streak no run reaches: the streak limit once the streak may no longer stop a run."""


def start_positions(s: EvalSettings) -> np.ndarray:
    """The start positions (velocity 0) of every evaluation: Gymnasium's resets after ``reset(seed=s.seed)``."""
    rng = env_rng(s.seed)
    return np.array([rng.uniform(RESET_LOW, RESET_HIGH) for _ in range(s.starts)], dtype=np.float64)


def eval_resets(s: EvalSettings) -> list[int | None]:
    """The ``seed`` argument of each reset of a Gymnasium environment that yields the start states."""
    return [s.seed] + [None] * (s.starts - 1)


class EvalSchedule:
    """Which episodes get an evaluation, their results, and the greedy rule's stop.

    ``play(episode)`` is called by the engine with a function that plays one evaluation and
    returns ``(won, lengths)`` over the starts.
    """

    def __init__(self, s: EvalSettings, solve_rule: str):
        self.s = s
        self.rule = solve_rule
        self.episodes: list[int] = []
        self.won: list[np.ndarray] = []
        self.lengths: list[np.ndarray] = []
        self.run_length = 0  # successful scheduled evaluations in a row
        self.seconds = 0.0

    @property
    def enabled(self) -> bool:
        return self.s.every > 0

    def scheduled(self, episode: int) -> bool:
        return self.enabled and episode % self.s.every == 0

    def due(self, episode: int, first_solve: bool, last: bool) -> bool:
        """Whether the table after ``episode`` is evaluated."""
        return self.enabled and (self.scheduled(episode) or first_solve or last)

    def could_stop_at(self, episode: int) -> bool:
        """Whether an evaluation after ``episode`` could end the run (its trajectory is then kept)."""
        return self.rule == "greedy" and self.scheduled(episode) and self.run_length == self.s.consecutive - 1

    @property
    def stop(self) -> bool:
        """The greedy rule's stop: ``eval.consecutive`` successful scheduled evaluations in a row."""
        return self.rule == "greedy" and self.run_length >= self.s.consecutive

    def add(self, episode: int, won: np.ndarray, lengths: np.ndarray, seconds: float = 0.0) -> None:
        self.episodes.append(int(episode))
        self.won.append(np.asarray(won, dtype=bool))
        self.lengths.append(np.asarray(lengths, dtype=np.int64))
        self.seconds += seconds
        if self.scheduled(episode):
            ok = self.won[-1].mean() >= self.s.threshold
            self.run_length = self.run_length + 1 if ok else 0

    def result(self) -> Evaluation | None:
        if not self.enabled:
            return None
        if not self.episodes:
            return Evaluation.empty(self.s.starts)
        return Evaluation(np.asarray(self.episodes, dtype=np.int64), np.stack(self.won), np.stack(self.lengths))
