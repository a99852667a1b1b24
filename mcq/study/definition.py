"""What a study is: one YAML file in ``studies/``, composed by Hydra under the ``study`` key.

A definition is versioned with the code because it *is* the experiment: the search space,
the algorithms, how many trials and seeds, and how a trial is scored. The options of one
invocation (storage, workers, ...) are kept apart (:class:`mcq.study.command.StudyOptions`),
so that resuming a study from another machine cannot silently change what it measures: the
parts that define the measurement are fingerprinted (:meth:`StudyDefinition.fingerprint`)
and a resumed study must match them. Every key of a definition is given in its file (the
shipped ones show them all); only ``objective.metric`` has a default, the score study files
had before it existed.

The sampler and pruner are any Optuna class, built by Hydra from ``_target_`` and keyword
arguments (:class:`Algorithm`): ``sampler: {_target_: tpe, seed: 0, multivariate: true}`` or
``pruner: {_target_: optuna.pruners.WilcoxonPruner, p_threshold: 0.1}``: the short names
below stand for Optuna's common classes, any other ``_target_`` is a dotted class path, and
the other keys go to its constructor (``hydra.utils.instantiate``), so mcq keeps no registry
of what each class accepts. Two things are filled in from the study: the grid sampler's
search space, and the hyperband pruner's ``max_resource`` (the number of seeds). A sampler's
``seed`` is the study's base seed; every worker process derives its own from it
(:func:`mcq.study.worker.process_seed`).
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import json
from dataclasses import dataclass, field
from typing import Any, Literal

from mcq.settings import ConfigError, Settings, settings_from_dict
from mcq.study.search_space import SearchSpace, parse_space
from mcq.study.typed import build, rule, typed_value

__all__ = [
    "SAMPLERS",
    "PRUNERS",
    "Algorithm",
    "parse_algorithm",
    "DEFINITION_KEYS",
    "METRICS",
    "Objective",
    "StudyDefinition",
    "parse_definition",
    "study_name",
    "baseline_config",
]

DEFINITION_KEYS = (
    "definition",
    "description",
    "n_trials",
    "seeds",
    "objective",
    "sampler",
    "pruner",
    "space",
    "baseline",
)


SAMPLERS = {
    "tpe": "optuna.samplers.TPESampler",
    "random": "optuna.samplers.RandomSampler",
    "grid": "optuna.samplers.GridSampler",
    "qmc": "optuna.samplers.QMCSampler",
    "gp": "optuna.samplers.GPSampler",
    "cmaes": "optuna.samplers.CmaEsSampler",
}
PRUNERS = {
    "median": "optuna.pruners.MedianPruner",
    "percentile": "optuna.pruners.PercentilePruner",
    "successive_halving": "optuna.pruners.SuccessiveHalvingPruner",
    "hyperband": "optuna.pruners.HyperbandPruner",
    "wilcoxon": "optuna.pruners.WilcoxonPruner",
    "none": "optuna.pruners.NopPruner",
}


@dataclass(frozen=True)
class Algorithm:
    """A sampler or pruner as configured: picklable, built anew in every worker process."""

    key: str
    """``study.sampler`` or ``study.pruner`` (for messages)."""
    target: str
    """The dotted class path."""
    kwargs: tuple[tuple[str, Any], ...]

    @property
    def seed(self) -> int:
        return int(dict(self.kwargs).get("seed") or 0)

    @functools.cached_property
    def cls(self) -> type:
        """The class (cached: Hydra's instantiate costs milliseconds, and is_grid is asked every trial)."""
        return self._partial().func

    @property
    def name(self) -> str:
        return self.cls.__name__

    def is_a(self, class_name: str) -> bool:
        return any(c.__name__ == class_name for c in self.cls.__mro__)

    def _partial(self):
        from hydra.errors import InstantiationException
        from hydra.utils import instantiate

        try:
            return instantiate({"_target_": self.target, "_partial_": True, **dict(self.kwargs)})
        except InstantiationException:
            short = SAMPLERS if self.key.endswith("sampler") else PRUNERS
            raise ConfigError(
                f"{self.key}._target_", self.target, f"not an importable class; short names: {', '.join(short)}"
            ) from None

    def build(self, **study_given):
        """The Optuna object; ``study_given`` (seed, search_space, ...) overrides the configured keywords."""
        partial = self._partial()
        try:
            return partial(**study_given)
        except (TypeError, ValueError, ImportError) as exc:
            raise ConfigError(self.key, dict(self.kwargs), f"{self.name} refused them: {exc}") from None


def parse_algorithm(key: str, raw: Any, default: str) -> Algorithm:
    """The section ``key`` (``study.sampler``/``study.pruner``) with its short name resolved."""
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ConfigError(key, raw, "allowed: a mapping {_target_: <short name or class path>, <keyword>: ...}")
    raw = dict(raw)
    target = raw.pop("_target_", default)
    short = SAMPLERS if key.endswith("sampler") else PRUNERS
    if not isinstance(target, str) or not target:
        raise ConfigError(f"{key}._target_", target, f"allowed: {', '.join(short)} or a dotted class path")
    return Algorithm(key, short.get(target, target), tuple(sorted(raw.items())))


DEFAULT_METRIC = "episodes_to_solve"
METRICS = {
    "episodes_to_solve": ("minimize", ("streak", "none")),
    "episodes_to_robust_solve": ("minimize", ("greedy",)),
    "final_eval_success": ("maximize", ("none",)),
}
"""Each per-seed metric a study may score: its direction, and the ``run.solve_rule`` values it
is measured under (the episodes to a solve need the rule that stops there; the final greedy
evaluation is of a run that trained its whole budget)."""


@dataclass(frozen=True)
class Objective:
    statistic: Literal["mean", "median"]
    """How a trial's per-seed values combine."""
    unsolved_penalty: float = rule("a number of episodes >= 0", lambda v: v >= 0)
    """Episodes added to ``run.max_episodes`` for a seed that never solved, so that an unsolved
    seed always scores worse than any solved one."""
    metric: Literal["episodes_to_solve", "episodes_to_robust_solve", "final_eval_success"] = DEFAULT_METRIC
    """The seed's score: ``episodes_to_solve`` (the streak, minimised), ``episodes_to_robust_solve``
    (greedy evaluations, minimised; run.solve_rule=greedy) or ``final_eval_success`` (the last
    greedy evaluation's share of starts reaching the goal, maximised; run.solve_rule=none)."""

    @property
    def direction(self) -> str:
        return METRICS[self.metric][0]

    @property
    def evaluates(self) -> bool:
        """Whether the score needs the greedy evaluations (else trials train without them)."""
        return self.metric != DEFAULT_METRIC

    def measured(self, raw: dict) -> dict:
        """The objective as fingerprints hash it: the file's keys, the metric only when not the default
        (so that studies made before the metric existed keep their fingerprint)."""
        out = {k: v for k, v in raw.items() if k != "metric"}
        return out if self.metric == DEFAULT_METRIC else {**out, "metric": self.metric}


@dataclass(frozen=True)
class StudyDefinition:
    definition: str
    """The file's name in ``studies/`` (set when the file is registered)."""
    n_trials: int
    """COMPLETE + PRUNED trials the study needs, however many invocations and workers."""
    seeds: tuple[int, ...]
    """Every trial trains once per seed, on the same seeds (the paper baseline too)."""
    objective: Objective
    sampler: Algorithm
    pruner: Algorithm
    space: SearchSpace
    baseline: dict = field(default_factory=dict)
    """Overlay on the run config that gives the paper's fixed parameters ({}: the config's own)."""
    description: str = ""

    @property
    def is_grid(self) -> bool:
        return self.sampler.is_a("GridSampler")

    def make_sampler(self, seed: int):
        given = {"search_space": self.space.grid()} if self.is_grid else {}
        if "seed" in inspect.signature(self.sampler.cls).parameters:
            given["seed"] = seed
        return self.sampler.build(**given)

    def make_pruner(self):
        given = {}
        if self.pruner.is_a("HyperbandPruner") and "max_resource" not in dict(self.pruner.kwargs):
            given["max_resource"] = len(self.seeds)
        return self.pruner.build(**given)

    def unsolved_value(self, settings: Settings) -> float:
        return float(settings.run.max_episodes) + self.objective.unsolved_penalty

    def fingerprint(self, run_cfg: dict, raw: dict) -> str:
        """Hash of what the objective measures: run config (less seed and tracking), space, seeds, objective."""
        measured = {k: v for k, v in run_cfg.items() if k != "tracking"}
        measured["run"] = {k: v for k, v in measured.get("run", {}).items() if k != "seed"}
        objective = self.objective.measured(raw["objective"])
        payload = {"run": measured, "space": raw.get("space"), "seeds": list(self.seeds), "objective": objective}
        return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:16]

    def describe_objective(self, settings: Settings) -> str:
        o = self.objective
        seeds = ",".join(map(str, self.seeds))
        if o.metric == "final_eval_success":
            return f"{o.statistic} {o.metric} over seeds {seeds}, maximised"
        return (
            f"{o.statistic} {o.metric} over seeds {seeds}, minimised "
            f"(an unsolved seed counts run.max_episodes {settings.run.max_episodes} "
            f"+ penalty {o.unsolved_penalty:g} = {self.unsolved_value(settings):g})"
        )


def study_name(definition: str, settings: Settings) -> str:
    """``<definition>-<modality label>``: one study per definition and modality."""
    return f"{definition}-{settings.modality.label}"


def _seeds(value) -> tuple[int, ...]:
    allowed = "a count >= 1, or a non-empty list of distinct seeds >= 0"
    if isinstance(value, int) and not isinstance(value, bool):
        if value < 1:
            raise ConfigError("study.seeds", value, f"allowed: {allowed}")
        return tuple(range(value))
    seeds = typed_value("study.seeds", value, tuple[int, ...], allowed)
    if not seeds or any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise ConfigError("study.seeds", value, f"allowed: {allowed}")
    return seeds


def parse_definition(raw: dict, run_cfg: dict) -> StudyDefinition:
    """Validate the definition part of the ``study`` section against the run config ``run_cfg``.

    Raises :class:`ConfigError` (one line naming key, value and what is allowed); the sampler
    and pruner are built once here, so a bad keyword or a missing package fails before any trial.
    """
    for k in ("n_trials", "seeds", "objective", "sampler", "pruner", "space"):
        if k not in raw:
            raise ConfigError(f"study.{k}", "missing", "every study file gives it (see studies/tuned.yaml)")
    settings = settings_from_dict(run_cfg)
    space = parse_space(raw["space"], run_cfg)
    seeds = _seeds(raw["seeds"])
    objective = build(Objective, raw["objective"], "study.objective")
    solve_rule = str(settings.run.solve_rule)
    if solve_rule not in METRICS[objective.metric][1]:
        fits = [m for m, (_, rules) in METRICS.items() if solve_rule in rules]
        raise ConfigError(
            "study.objective.metric",
            objective.metric,
            f"it needs run.solve_rule={' or '.join(METRICS[objective.metric][1])} (this run's is {solve_rule}); "
            f"allowed with run.solve_rule={solve_rule}: {', '.join(fits)}",
        )
    if objective.evaluates and settings.eval.every == 0:
        raise ConfigError("study.objective.metric", objective.metric, "it needs eval.every > 0 (greedy evaluations)")
    sampler = parse_algorithm("study.sampler", raw["sampler"], "tpe")
    pruner = parse_algorithm("study.pruner", raw["pruner"], "median")
    n_trials = raw["n_trials"]
    grid_size = None
    if sampler.is_a("GridSampler"):
        for p in space.params:
            if p.kind != "categorical":
                raise ConfigError(f"study.space.{p.key}.kind", p.kind, "the grid sampler needs kind: categorical")
        grid_size = 1
        for p in space.params:
            grid_size *= len(p.choices)
        n_trials = grid_size if n_trials is None else n_trials
    n_trials = typed_value("study.n_trials", n_trials, int, "an integer >= 1")
    if n_trials < 1 or (grid_size is not None and n_trials > grid_size):
        upto = f"1 ... {grid_size} (the grid has {grid_size} points)" if grid_size else "an integer >= 1"
        raise ConfigError("study.n_trials", n_trials, f"allowed: {upto}")
    baseline = raw.get("baseline") or {}
    if not isinstance(baseline, dict):
        raise ConfigError("study.baseline", baseline, "allowed: a mapping overlaid on the run config")
    try:
        settings_from_dict(_overlay(run_cfg, baseline))
    except ConfigError as exc:
        raise ConfigError(f"study.baseline.{exc.key}", exc.value, exc.allowed) from None
    defn = StudyDefinition(
        definition=str(raw.get("definition") or "study"),
        n_trials=n_trials,
        seeds=seeds,
        objective=objective,
        sampler=sampler,
        pruner=pruner,
        space=space,
        baseline=baseline,
        description=str(raw.get("description") or ""),
    )
    defn.make_sampler(sampler.seed)
    defn.make_pruner()
    return defn


def _overlay(cfg: dict, over: dict) -> dict:
    """``cfg`` with the nested mapping ``over`` merged in (a new dict; ``cfg`` is not changed)."""
    out = dict(cfg)
    for k, v in over.items():
        out[k] = _overlay(cfg[k], v) if isinstance(v, dict) and isinstance(cfg.get(k), dict) else v
    return out


def baseline_config(defn: StudyDefinition, run_cfg: dict) -> dict:
    """The run config with the paper's fixed parameters (the definition's ``baseline`` overlay)."""
    return _overlay(run_cfg, defn.baseline)
