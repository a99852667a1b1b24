"""What a study is: one YAML file in ``studies/``, composed by Hydra under the ``study`` key.

A definition is versioned with the code because it *is* the experiment: the search space,
the algorithms, how many trials and seeds, and how a trial is scored. The options of one
invocation (storage, workers, ...) are kept apart in :mod:`mcq.study.options`, so that
resuming a study from another machine cannot silently change what it measures: the parts
that define the measurement are fingerprinted (:meth:`StudyDefinition.fingerprint`) and a
resumed study must match them.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

from mcq.settings import ConfigError, Settings, settings_from_dict
from mcq.study.search_space import SearchSpace, parse_space

__all__ = [
    "DEFINITION_KEYS",
    "STATISTICS",
    "ObjectiveSpec",
    "AlgorithmSpec",
    "StudyDefinition",
    "parse_definition",
    "study_name",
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
STATISTICS = ("mean", "median")


@dataclass(frozen=True)
class ObjectiveSpec:
    statistic: str = "mean"
    """How a trial's per-seed values combine: 'mean' or 'median'."""
    unsolved_penalty: float = 1000.0
    """Episodes added to ``run.max_episodes`` for a seed that never solved, so that an unsolved
    seed always scores worse than any solved one."""


@dataclass(frozen=True)
class AlgorithmSpec:
    """A sampler or pruner by name with its Optuna keyword options."""

    name: str
    options: tuple[tuple[str, Any], ...] = ()
    seed: int = 0
    declared: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = ()
    """The options given for every algorithm (checked even when another one is chosen)."""

    def declared_options(self) -> dict[str, dict[str, Any]]:
        out = {n: dict(o) for n, o in self.declared}
        out.setdefault(self.name, self.kwargs)
        return out

    @property
    def kwargs(self) -> dict[str, Any]:
        return dict(self.options)


@dataclass(frozen=True)
class StudyDefinition:
    definition: str
    """The file's name in ``studies/`` (set when the file is registered)."""
    n_trials: int
    """Total trials of the study (complete, pruned and failed), however many invocations."""
    seeds: tuple[int, ...]
    """Every trial trains once per seed, on the same seeds (the paper baseline too)."""
    objective: ObjectiveSpec
    sampler: AlgorithmSpec
    pruner: AlgorithmSpec
    space: SearchSpace
    baseline: dict = field(default_factory=dict)
    """Overlay on the run config that gives the paper's fixed parameters ({}: the config's own)."""
    description: str = ""

    def unsolved_value(self, settings: Settings) -> float:
        return float(settings.run.max_episodes) + self.objective.unsolved_penalty

    def fingerprint(self, run_cfg: dict, raw: dict) -> str:
        """Hash of what the objective measures: run config (less seed and tracking), space, seeds, objective."""
        measured = {k: v for k, v in run_cfg.items() if k != "tracking"}
        measured["run"] = {k: v for k, v in measured.get("run", {}).items() if k != "seed"}
        payload = {
            "run": measured,
            "space": raw.get("space"),
            "seeds": list(self.seeds),
            "objective": raw.get("objective"),
        }
        return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:16]

    def describe_objective(self, settings: Settings) -> str:
        seeds = ",".join(map(str, self.seeds))
        return (
            f"{self.objective.statistic} episodes_to_solve over seeds {seeds} "
            f"(an unsolved seed counts run.max_episodes {settings.run.max_episodes} "
            f"+ penalty {self.objective.unsolved_penalty:g} = {self.unsolved_value(settings):g})"
        )


def study_name(definition: str, settings: Settings) -> str:
    """``<definition>-<modality label>``: one study per definition and modality."""
    return f"{definition}-{settings.modality.label}"


def _mapping(key: str, value: Any, allowed: tuple[str, ...]) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(key, value, f"allowed: a mapping with keys {', '.join(allowed)}")
    for k in value:
        if k not in allowed:
            raise ConfigError(f"{key}.{k}", value[k], f"unknown key; allowed keys in '{key}': {', '.join(allowed)}")
    return value


def _algorithm(key: str, value: Any, names: tuple[str, ...], default: str, with_seed: bool) -> AlgorithmSpec:
    """A sampler or pruner; ``options`` holds keyword arguments per algorithm name, so that
    ``study.sampler.name=random`` on a command line drops the TPE options instead of failing."""
    allowed = ("name", "options", "seed") if with_seed else ("name", "options")
    d = _mapping(f"study.{key}", value, allowed)
    name = d.get("name", default)
    if name not in names:
        raise ConfigError(f"study.{key}.name", name, f"allowed: {', '.join(names)}")
    per_name = d.get("options") or {}
    if not isinstance(per_name, dict):
        raise ConfigError(
            f"study.{key}.options", per_name, f"allowed: a mapping of {key} name -> Optuna keyword arguments"
        )
    for n, opts in per_name.items():
        if n not in names:
            raise ConfigError(f"study.{key}.options.{n}", opts, f"unknown {key}; allowed: {', '.join(names)}")
        if not isinstance(opts, dict):
            raise ConfigError(f"study.{key}.options.{n}", opts, "allowed: a mapping of Optuna keyword arguments")
    options = per_name.get(name) or {}
    seed = d.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"study.{key}.seed", seed, "allowed: an integer >= 0")
    declared = tuple((n, tuple(sorted(o.items()))) for n, o in per_name.items())
    return AlgorithmSpec(name, tuple(sorted(options.items())), seed, declared)


def _seeds(value: Any) -> tuple[int, ...]:
    if isinstance(value, int) and not isinstance(value, bool):
        if value < 1:
            raise ConfigError("study.seeds", value, "allowed: a count >= 1 or a list of seeds >= 0")
        return tuple(range(value))
    if not isinstance(value, list) or not value:
        raise ConfigError("study.seeds", value, "allowed: a count >= 1 or a non-empty list of seeds >= 0")
    for s in value:
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise ConfigError("study.seeds", value, "allowed: a count >= 1 or a list of integers >= 0")
    if len(set(value)) != len(value):
        raise ConfigError("study.seeds", value, "allowed: each seed once")
    return tuple(value)


def parse_definition(raw: dict, run_cfg: dict) -> StudyDefinition:
    """Validate the definition part of the ``study`` section against the run config ``run_cfg``.

    Raises :class:`ConfigError` (one line naming key, value and what is allowed); the sampler
    and pruner options are checked by building them (:mod:`mcq.study.sampler`, ``pruner``).
    """
    from mcq.study.pruner import PRUNERS, check_pruner
    from mcq.study.sampler import SAMPLERS, check_sampler

    settings_from_dict(run_cfg)
    space = parse_space(raw.get("space"), run_cfg)
    seeds = _seeds(raw.get("seeds", 5))

    obj = _mapping("study.objective", raw.get("objective"), ("statistic", "unsolved_penalty"))
    statistic = obj.get("statistic", "mean")
    if statistic not in STATISTICS:
        raise ConfigError("study.objective.statistic", statistic, f"allowed: {', '.join(STATISTICS)}")
    penalty = obj.get("unsolved_penalty", 1000)
    if isinstance(penalty, bool) or not isinstance(penalty, (int, float)) or penalty < 0:
        raise ConfigError("study.objective.unsolved_penalty", penalty, "allowed: a number of episodes >= 0")

    sampler = _algorithm("sampler", raw.get("sampler"), tuple(SAMPLERS), "tpe", with_seed=True)
    pruner = _algorithm("pruner", raw.get("pruner"), tuple(PRUNERS), "median", with_seed=False)

    n_trials = raw.get("n_trials")
    grid_size = None
    if sampler.name == "grid":
        for p in space.params:
            if p.kind != "categorical":
                raise ConfigError(
                    f"study.space.{p.key}.kind", p.kind, "the grid sampler needs kind: categorical (list choices)"
                )
        grid_size = 1
        for p in space.params:
            grid_size *= len(p.choices)
        if n_trials is None:
            n_trials = grid_size
    if isinstance(n_trials, bool) or not isinstance(n_trials, int) or n_trials < 1:
        raise ConfigError("study.n_trials", n_trials, "allowed: an integer >= 1")
    if grid_size is not None and n_trials > grid_size:
        raise ConfigError("study.n_trials", n_trials, f"the grid has {grid_size} points; allowed: 1 ... {grid_size}")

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
        objective=ObjectiveSpec(statistic, float(penalty)),
        sampler=sampler,
        pruner=pruner,
        space=space,
        baseline=baseline,
        description=str(raw.get("description") or ""),
    )
    check_sampler(defn)
    check_pruner(defn)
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
