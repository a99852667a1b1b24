"""A trial's score: episodes to solve over its seeds, with unsolved seeds penalised.

The question a study answers is "how many episodes does this modality need", so the score is
``episodes_to_solve`` itself; a seed that never solves counts ``run.max_episodes`` plus a
stated penalty, so that it ranks below every seed that solved. After each seed the running
statistic is reported (step = seeds done) and the pruner may stop the trial there: most of a
study's poor trials cost one seed instead of all of them. Each seed's outcome is stored on the
trial as it finishes, so a pruned or failed trial keeps what it measured.

Training goes through :func:`mcq.training.train` (whichever engine it picks); no MLflow here.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from mcq.metrics import summary_metrics
from mcq.settings import settings_from_dict
from mcq.study.definition import StudyDefinition

__all__ = ["SeedResult", "aggregate", "evaluate", "trial_objective", "seed_attr"]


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


def seed_attr(seed: int) -> str:
    """The trial user attribute that holds one seed's result."""
    return f"seed.{seed}"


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
        seed=seed,
        value=float(value),
        solved=solved,
        episodes=result.episodes,
        max_win_streak=int(summary["max_win_streak"]),
        train_seconds=float(result.train_seconds),
        engine=result.engine,
    )


def evaluate(
    cfg: dict, defn: StudyDefinition, after_seed: Callable[[int, SeedResult, float], None] | None = None
) -> tuple[float, list[SeedResult]]:
    """Train ``cfg`` on every seed of the study; ``after_seed(done, result, running)`` may raise to stop."""
    results: list[SeedResult] = []
    for seed in defn.seeds:
        r = run_seed(cfg, seed, defn)
        results.append(r)
        running = aggregate([x.value for x in results], defn.objective.statistic)
        if after_seed is not None:
            after_seed(len(results), r, running)
    return aggregate([x.value for x in results], defn.objective.statistic), results


def trial_objective(defn: StudyDefinition, run_cfg: dict):
    """The Optuna objective of a study: ``objective(trial) -> float`` (raises TrialPruned)."""
    import optuna

    def objective(trial) -> float:
        values = defn.space.suggest(trial)
        cfg = defn.space.apply(run_cfg, values)

        def after_seed(done: int, r: SeedResult, running: float) -> None:
            trial.set_user_attr(seed_attr(r.seed), r.to_attr())
            trial.report(running, step=done)
            if done < len(defn.seeds) and trial.should_prune():
                raise optuna.TrialPruned(f"pruned after {done} of {len(defn.seeds)} seeds at {running:g}")

        started = time.perf_counter()
        value, _ = evaluate(cfg, defn, after_seed)
        trial.set_user_attr("objective_seconds", time.perf_counter() - started)
        return value

    return objective
