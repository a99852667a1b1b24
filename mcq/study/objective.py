"""A trial's score: a metric of each seed's run (``study.objective.metric``), combined over its seeds.

The question a study answers is "how many episodes does this modality need", so the default
score is ``episodes_to_solve`` itself (``episodes_to_robust_solve`` asks the same of greedy
evaluations; ``final_eval_success`` how good the policy is after the whole budget); a seed
that never solves counts ``run.max_episodes`` plus a stated penalty, so that it ranks below
every seed that solved. Each seed is one step for the pruner: after it the trial reports
the running statistic (step = seeds done), or, for the Wilcoxon pruner, which pairs trials
seed by seed, that seed's own value (step = the seed).
The seeds' outcomes are stored on the trial (user attribute ``seeds``) as they finish, so a
pruned or failed trial keeps what it measured.

The paper compared modalities under one shared parameter set: its fixed parameters
(:class:`Baseline`) are scored the same way on the same seeds, and the table at the end of a
study sets the best parameters next to them, so the gain from tuning is read off directly.
The result is stored in the Optuna study (keyed by the configuration it measured), so
resuming or re-printing a study does not train it again.

Training goes through :func:`mcq.training.train` (whichever engine it picks); no MLflow here.
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
from dataclasses import asdict, dataclass, replace

import numpy as np

from mcq.metrics import result_eval_metrics, summary_metrics
from mcq.settings import Settings, settings_from_dict
from mcq.study.definition import StudyDefinition, baseline_config

__all__ = [
    "SeedResult",
    "aggregate",
    "evaluate",
    "TrialObjective",
    "SEEDS_ATTR",
    "ERROR_ATTR",
    "Baseline",
    "latest_baseline",
    "evaluate_baseline",
]

SEEDS_ATTR = "seeds"
"""Trial user attribute: the finished seeds' results, a list of :class:`SeedResult` dicts."""
ERROR_ATTR = "error"
"""Trial user attribute: why the trial failed, set by its own worker (a stale trial has none)."""


@dataclass(frozen=True)
class SeedResult:
    seed: int
    value: float
    """The metric's value (episodes to a solve: the unsolved value if none)."""
    solved: bool
    episodes: int
    max_win_streak: int
    train_seconds: float
    engine: str

    def to_attr(self) -> dict:
        return asdict(self)


def aggregate(values, statistic: str) -> float:
    return float(np.median(values) if statistic == "median" else np.mean(values))


def trial_settings(cfg: dict, defn: StudyDefinition) -> Settings:
    """A config as trials train it, checked once (a check through OmegaConf costs ~40 ms, as
    much as a seed's training: trials change it by :meth:`SearchSpace.settings`, seeds by
    ``dataclasses.replace``); recording is switched off since nothing here looks at it,
    and the greedy evaluations too unless the metric scores them (they leave training
    bit-identical, and cost about half as much as the training itself)."""
    run = dict(cfg["run"], record_every=max(1, int(cfg["run"].get("max_episodes", 1))), snapshot_episodes=[])
    evaluation = dict(cfg.get("eval") or {}, **({} if defn.objective.evaluates else {"every": 0}))
    return settings_from_dict({**cfg, "run": run, "eval": evaluation})


def run_seed(settings: Settings, seed: int, defn: StudyDefinition) -> SeedResult:
    """Train once on ``seed``: its score by the study's metric."""
    from mcq.training import train

    metric = defn.objective.metric
    settings = replace(settings, run=replace(settings.run, seed=seed))
    result = train(settings)
    summary = summary_metrics(result.rewards, result.lengths, result.won, settings.run.wins_to_solve)
    if defn.objective.evaluates:
        summary.update(result_eval_metrics(result)[0])
    value = summary.get(metric, defn.unsolved_value(settings))
    solved = bool(summary["robust_solved"]) if metric == "final_eval_success" else metric in summary
    return SeedResult(
        seed, float(value), solved, result.episodes, int(summary["max_win_streak"]), result.train_seconds, result.engine
    )


def evaluate(settings: Settings, defn: StudyDefinition, after_seed=None) -> tuple[float, list[SeedResult]]:
    """Train ``settings`` on every seed of the study; ``after_seed(results)`` may raise to stop."""
    results: list[SeedResult] = []
    for seed in defn.seeds:
        results.append(run_seed(settings, seed, defn))
        if after_seed is not None:
            after_seed(results)
    return aggregate([r.value for r in results], defn.objective.statistic), results


class TrialObjective:
    """The Optuna objective of a study; remembers the trial it runs (see :mod:`mcq.study.worker`)."""

    def __init__(self, defn: StudyDefinition, run_cfg: dict, storage, per_seed_steps: bool):
        self.defn, self.storage, self.per_seed_steps = defn, storage, per_seed_steps
        self.base = trial_settings(run_cfg, defn)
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
            values = defn.space.suggest(trial)

            def after_seed(results: list[SeedResult]) -> None:
                trial.set_user_attr(SEEDS_ATTR, [r.to_attr() for r in results])
                last = results[-1]
                if self.per_seed_steps:
                    trial.report(last.value, step=last.seed)
                else:
                    trial.report(aggregate([r.value for r in results], defn.objective.statistic), step=len(results))
                if len(results) < len(defn.seeds) and trial.should_prune():
                    raise optuna.TrialPruned(f"pruned after {len(results)} of {len(defn.seeds)} seeds")

            value, _ = evaluate(defn.space.settings(self.base, values), defn, after_seed)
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


LATEST_ATTR = "mcq.baseline"
"""Study user attribute naming the attribute of the baseline its last invocation used."""


@dataclass(frozen=True)
class Baseline:
    value: float
    seeds: list
    """Per-seed results (``SeedResult`` as dicts)."""
    values: dict
    """The tuned keys' values in the paper configuration."""

    def to_attr(self) -> dict:
        return {"value": self.value, "seeds": self.seeds, "values": self.values}


def _attr(defn: StudyDefinition, run_cfg: dict) -> str:
    cfg = baseline_config(run_cfg, defn.baseline)
    payload = {
        "cfg": {k: v for k, v in cfg.items() if k != "tracking"},
        "seeds": list(defn.seeds),
        "objective": [defn.objective.statistic, defn.objective.unsolved_penalty],
        **({"metric": defn.objective.metric} if defn.objective.evaluates else {}),  # keys of old studies kept
    }
    return "baseline." + hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:12]


def latest_baseline(study) -> Baseline | None:
    """The baseline the study's last invocation evaluated (what a comparison shows)."""
    d = study.user_attrs.get(study.user_attrs.get(LATEST_ATTR) or "")
    return Baseline(**d) if d else None


def evaluate_baseline(study, defn: StudyDefinition, run_cfg: dict) -> Baseline:
    """The stored baseline, or train it now and store it."""
    key = _attr(defn, run_cfg)
    found = study.user_attrs.get(key)
    if found is None:
        cfg = baseline_config(run_cfg, defn.baseline)
        value, results = evaluate(trial_settings(cfg, defn), defn)
        found = Baseline(value, [r.to_attr() for r in results], defn.space.current(cfg)).to_attr()
        study.set_user_attr(key, found)
    if study.user_attrs.get(LATEST_ATTR) != key:
        study.set_user_attr(LATEST_ATTR, key)
    return Baseline(**found)
