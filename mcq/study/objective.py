"""A trial's score: episodes to solve over its seeds, with unsolved seeds penalised.

The question a study answers is "how many episodes does this modality need", so the score is
``episodes_to_solve`` itself; a seed that never solves counts ``run.max_episodes`` plus a
stated penalty, so that it ranks below every seed that solved. Each seed is one step for the
pruner: after it the trial reports the running statistic (step = seeds done), or, for the
Wilcoxon pruner, which pairs trials seed by seed, that seed's own value (step = the seed).
The seeds' outcomes are stored on the trial (user attribute ``seeds``) as they finish, so a
pruned or failed trial keeps what it measured.

Training goes through :func:`mcq.training.train` (whichever engine it picks); no MLflow here.
"""

from __future__ import annotations

import os
import socket
from dataclasses import asdict, dataclass

import numpy as np

from mcq.metrics import summary_metrics
from mcq.settings import settings_from_dict
from mcq.study.definition import StudyDefinition

__all__ = ["SeedResult", "aggregate", "evaluate", "TrialObjective", "SEEDS_ATTR", "ERROR_ATTR"]

SEEDS_ATTR = "seeds"
"""Trial user attribute: the finished seeds' results, a list of :class:`SeedResult` dicts."""
ERROR_ATTR = "error"
"""Trial user attribute: why the trial failed, set by its own worker (a stale trial has none)."""


@dataclass(frozen=True)
class SeedResult:
    seed: int
    value: float
    """episodes_to_solve, or the unsolved value."""
    solved: bool
    episodes: int
    max_win_streak: int
    train_seconds: float
    engine: str

    def to_attr(self) -> dict:
        return asdict(self)


def aggregate(values, statistic: str) -> float:
    return float(np.median(values) if statistic == "median" else np.mean(values))


def run_seed(cfg: dict, seed: int, defn: StudyDefinition) -> SeedResult:
    """Train once on ``seed``; recording switched off since nothing here looks at it."""
    from mcq.training import train

    run = dict(cfg["run"])
    run.update(seed=seed, record_every=max(1, int(run.get("max_episodes", 1))), snapshot_episodes=[])
    settings = settings_from_dict({**cfg, "run": run})
    result = train(settings)
    summary = summary_metrics(result.rewards, result.lengths, result.won, settings.run.wins_to_solve)
    solved = "episodes_to_solve" in summary
    value = summary["episodes_to_solve"] if solved else defn.unsolved_value(settings)
    return SeedResult(
        seed, float(value), solved, result.episodes, int(summary["max_win_streak"]), result.train_seconds, result.engine
    )


def evaluate(cfg: dict, defn: StudyDefinition, after_seed=None) -> tuple[float, list[SeedResult]]:
    """Train ``cfg`` on every seed of the study; ``after_seed(results)`` may raise to stop."""
    results: list[SeedResult] = []
    for seed in defn.seeds:
        results.append(run_seed(cfg, seed, defn))
        if after_seed is not None:
            after_seed(results)
    return aggregate([r.value for r in results], defn.objective.statistic), results


class TrialObjective:
    """The Optuna objective of a study; remembers the trial it runs (see :mod:`mcq.study.worker`)."""

    def __init__(self, defn: StudyDefinition, run_cfg: dict, storage, per_seed_steps: bool):
        self.defn, self.run_cfg, self.storage, self.per_seed_steps = defn, run_cfg, storage, per_seed_steps
        self.trial_id: int | None = None
        self.worker = f"{socket.gethostname()}:{os.getpid()}"

    def __call__(self, trial) -> float:
        import optuna

        self.trial_id = trial._trial_id  # Optuna's own handle; the worker asks the storage about it
        defn = self.defn
        if defn.is_grid and "fixed_params" not in self.storage.get_trial_system_attrs(trial._trial_id):
            # Every grid point was queued when the study was created; a worker that asked after
            # another took the last one gets a trial of its own, and runs nothing in it.
            trial.study.stop()
            raise optuna.TrialPruned("the grid is exhausted: every point was queued and taken")
        try:
            trial.set_user_attr("worker", self.worker)
            for inherited in (SEEDS_ATTR, ERROR_ATTR):  # a re-run trial starts with its original's attributes
                if trial.user_attrs.get(inherited) is not None:
                    trial.set_user_attr(inherited, None)
            cfg = defn.space.apply(self.run_cfg, defn.space.suggest(trial))

            def after_seed(results: list[SeedResult]) -> None:
                trial.set_user_attr(SEEDS_ATTR, [r.to_attr() for r in results])
                last = results[-1]
                if self.per_seed_steps:
                    trial.report(last.value, step=last.seed)
                else:
                    trial.report(aggregate([r.value for r in results], defn.objective.statistic), step=len(results))
                if len(results) < len(defn.seeds) and trial.should_prune():
                    raise optuna.TrialPruned(f"pruned after {len(results)} of {len(defn.seeds)} seeds")

            value, _ = evaluate(cfg, defn, after_seed)
            return value
        except optuna.TrialPruned:
            raise
        except optuna.exceptions.UpdateFinishedTrialError:
            raise  # the trial went stale while this worker was stopped: nothing to record
        except KeyboardInterrupt as exc:
            trial.set_user_attr(ERROR_ATTR, f"interrupted ({exc or 'SIGINT'})")
            raise
        except Exception as exc:
            trial.set_user_attr(ERROR_ATTR, f"{type(exc).__name__}: {exc}"[:2000])
            raise
