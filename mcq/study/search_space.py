"""The search space of a study: which run-config keys a trial sets, and over what range.

A space mirrors the run config's nesting (``space.agent.alpha: {kind: float, ...}``), so a
command line can change one bound with ``study.space.agent.alpha.high=0.5`` and a reader sees
at once which config key is tuned. Every bound is checked against the run config's own
validation before any trial starts: a range the agent could never run fails in one line, not
as a hundred failed trials.

``log: complement`` samples ``1 - value`` on a log scale. A decay factor or a discount matters
through ``1 / (1 - value)`` (the episodes epsilon lasts, the steps a reward is seen ahead),
so a plain log scale on 0.3 ... 0.9999 would almost never try the values near 1 where the
behaviour changes most; the Optuna parameter is then named ``1-<key>``.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any

from mcq.settings import ConfigError, settings_from_dict

__all__ = ["Param", "SearchSpace", "parse_space", "KINDS"]

KINDS = ("float", "int", "categorical")
SPEC_FIELDS = ("kind", "low", "high", "log", "step", "choices", "index")
_NOT_TUNABLE = {
    "tracking": "tracking is not part of the agent",
    "run.seed": "a trial's seeds are study.seeds",
    "modality": "a study is of one modality (choose it with modality=...)",
}


@dataclass(frozen=True)
class Param:
    """One tuned config key."""

    key: str
    """Dotted config path, e.g. ``agent.alpha`` (``agent.q_init`` with ``index``)."""
    kind: str
    low: float | int | None = None
    high: float | int | None = None
    log: bool | str = False
    """False, True, or 'complement' (log scale on ``1 - value``)."""
    step: float | int | None = None
    choices: tuple | None = None
    index: int | None = None
    """Element of a list-valued key, e.g. 1 for q_init's upper value."""

    @property
    def name(self) -> str:
        """The Optuna parameter name: the config key, ``[i]`` for a list element, ``1-`` for a complement."""
        base = self.key if self.index is None else f"{self.key}[{self.index}]"
        return f"1-{base}" if self.log == "complement" else base

    @property
    def label(self) -> str:
        """The config key the value lands in (what tables show)."""
        return self.key if self.index is None else f"{self.key}[{self.index}]"

    def distribution(self):
        import optuna.distributions as d

        if self.kind == "categorical":
            return d.CategoricalDistribution(list(self.choices))
        low, high = self.bounds_sampled()
        if self.kind == "int":
            return d.IntDistribution(int(low), int(high), log=bool(self.log), step=int(self.step or 1))
        return d.FloatDistribution(low, high, log=bool(self.log), step=self.step)

    def bounds_sampled(self) -> tuple[float, float]:
        """The range Optuna samples (the complement's range for ``log: complement``)."""
        if self.log == "complement":
            return 1.0 - float(self.high), 1.0 - float(self.low)
        return self.low, self.high

    def suggest(self, trial) -> Any:
        """Ask ``trial`` for this parameter and return the value as the config takes it."""
        if self.kind == "categorical":
            return trial.suggest_categorical(self.name, list(self.choices))
        low, high = self.bounds_sampled()
        if self.kind == "int":
            return trial.suggest_int(self.name, int(low), int(high), step=int(self.step or 1), log=bool(self.log))
        value = trial.suggest_float(self.name, low, high, step=self.step, log=bool(self.log))
        return 1.0 - value if self.log == "complement" else value

    def config_value(self, optuna_value: Any) -> Any:
        """The config value of a stored Optuna parameter value."""
        return 1.0 - optuna_value if self.log == "complement" else optuna_value

    def describe(self) -> str:
        if self.kind == "categorical":
            return "{" + ", ".join(map(str, self.choices)) + "}"
        scale = {True: " log", "complement": " log(1-x)"}.get(self.log, "")
        return f"[{self.low:g}, {self.high:g}]{scale}"


@dataclass(frozen=True)
class SearchSpace:
    params: tuple[Param, ...]

    def suggest(self, trial) -> dict[str, Any]:
        """The trial's config values, by config label (in the space's order, so sampling is reproducible)."""
        return {p.label: p.suggest(trial) for p in self.params}

    def from_optuna(self, params: dict[str, Any]) -> dict[str, Any]:
        """Config values by label from a finished trial's Optuna params (those it got to)."""
        return {p.label: p.config_value(params[p.name]) for p in self.params if p.name in params}

    def apply(self, cfg: dict, values: dict[str, Any]) -> dict:
        """A copy of ``cfg`` with each labelled value set at its key."""
        out = copy.deepcopy(cfg)
        by_label = {p.label: p for p in self.params}
        for label, value in values.items():
            p = by_label[label]
            _set(out, p.key, value, p.index)
        return out

    def current(self, cfg: dict) -> dict[str, Any]:
        """The values ``cfg`` has for the tuned keys (the paper's, for the baseline)."""
        return {p.label: _get(cfg, p.key, p.index) for p in self.params}

    def grid(self) -> dict[str, list]:
        """The search space of Optuna's GridSampler (every parameter categorical)."""
        return {p.name: list(p.choices) for p in self.params}


def _get(cfg: dict, key: str, index: int | None):
    node: Any = cfg
    for part in key.split("."):
        node = node[part]
    return node if index is None else node[index]


def _set(cfg: dict, key: str, value: Any, index: int | None) -> None:
    *parents, last = key.split(".")
    node = cfg
    for part in parents:
        node = node[part]
    if index is None:
        node[last] = value
    else:
        seq = list(node[last])
        seq[index] = value
        node[last] = seq


def _leaves(space: dict, prefix: str = ""):
    """(dotted key, spec) pairs: a leaf is a mapping with a ``kind``."""
    for k, v in space.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and "kind" in v:
            yield key, v
        elif isinstance(v, dict) and v:
            yield from _leaves(v, key + ".")
        else:
            raise ConfigError(
                f"study.space.{key}", v, f"allowed: a parameter {{kind: {'|'.join(KINDS)}, ...}} or a section of them"
            )


def _check_key(key: str, spec: dict, cfg: dict) -> Any:
    for bad, why in _NOT_TUNABLE.items():
        if key == bad or key.startswith(bad + "."):
            raise ConfigError(f"study.space.{key}", spec, f"not tunable: {why}")
    node: Any = cfg
    parts = key.split(".")
    for i, part in enumerate(parts):
        if not isinstance(node, dict) or part not in node:
            where = ".".join(parts[:i])
            allowed = ", ".join(node) if isinstance(node, dict) else "none (not a section)"
            raise ConfigError(
                f"study.space.{key}",
                spec,
                f"unknown config key; allowed keys in {repr(where) if where else 'the top level'}: {allowed}",
            )
        node = node[part]
    if isinstance(node, dict):
        raise ConfigError(f"study.space.{key}", spec, f"'{key}' is a section; tune one of its keys: {', '.join(node)}")
    return node


def _num(key: str, field: str, value: Any, integer: bool) -> float | int:
    ok = not isinstance(value, bool) and isinstance(value, int if integer else (int, float))
    if not ok or (not integer and not math.isfinite(value)):
        raise ConfigError(
            f"study.space.{key}.{field}", value, "allowed: an integer" if integer else "allowed: a finite number"
        )
    return value


def _param(key: str, spec: dict, cfg: dict) -> Param:
    for f in spec:
        if f not in SPEC_FIELDS:
            raise ConfigError(f"study.space.{key}.{f}", spec[f], f"unknown field; allowed: {', '.join(SPEC_FIELDS)}")
    current = _check_key(key, spec, cfg)
    kind = spec["kind"]
    if kind not in KINDS:
        raise ConfigError(f"study.space.{key}.kind", kind, f"allowed: {', '.join(KINDS)}")
    index = spec.get("index")
    if index is not None:
        if not isinstance(current, list):
            raise ConfigError(
                f"study.space.{key}.index", index, f"allowed only for a list-valued key ('{key}' is {current!r})"
            )
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(current):
            raise ConfigError(f"study.space.{key}.index", index, f"allowed: 0 ... {len(current) - 1}")
    elif isinstance(current, list):
        raise ConfigError(f"study.space.{key}", current, "a list-valued key; give index: i to tune one element")

    if kind == "categorical":
        for f in ("low", "high", "log", "step"):
            if spec.get(f) not in (None, False):
                raise ConfigError(
                    f"study.space.{key}.{f}", spec[f], "not allowed with kind: categorical (give choices)"
                )
        choices = spec.get("choices")
        if not isinstance(choices, list) or not choices:
            raise ConfigError(f"study.space.{key}.choices", choices, "allowed: a non-empty list")
        for c in choices:
            if c is not None and not isinstance(c, (bool, int, float, str)):
                raise ConfigError(
                    f"study.space.{key}.choices", choices, "allowed: a list of numbers, strings, booleans"
                )
        if len(set(map(repr, choices))) != len(choices):
            raise ConfigError(f"study.space.{key}.choices", choices, "allowed: each choice once")
        p = Param(key, kind, choices=tuple(choices), index=index)
    else:
        if spec.get("choices") is not None:
            raise ConfigError(
                f"study.space.{key}.choices", spec["choices"], f"not allowed with kind: {kind} (give low, high)"
            )
        integer = kind == "int"
        for f in ("low", "high"):
            if f not in spec:
                raise ConfigError(f"study.space.{key}.{f}", "missing", f"kind: {kind} needs low and high")
        low = _num(key, "low", spec["low"], integer)
        high = _num(key, "high", spec["high"], integer)
        if not low < high:
            raise ConfigError(f"study.space.{key}", [low, high], "allowed: low < high")
        log = spec.get("log", False)
        if log not in (False, True, "complement"):
            raise ConfigError(f"study.space.{key}.log", log, "allowed: false, true, complement")
        if log is True and low <= 0:
            raise ConfigError(f"study.space.{key}.low", low, "allowed: low > 0 on a log scale")
        if log == "complement" and (integer or high >= 1):
            raise ConfigError(
                f"study.space.{key}.high", high, "allowed: a float range with high < 1 for log: complement"
            )
        step = spec.get("step")
        if step is not None:
            step = _num(key, "step", step, integer)
            if step <= 0:
                raise ConfigError(f"study.space.{key}.step", step, "allowed: step > 0")
            if log and not (integer and step == 1):
                raise ConfigError(f"study.space.{key}.step", step, "not allowed with a log scale")
        p = Param(key, kind, low=low, high=high, log=log, step=step, index=index)

    # Every value the range can produce must be one the run accepts; the ends are enough
    # because every run-config constraint is an interval.
    candidates = list(p.choices) if kind == "categorical" else [("low", p.low), ("high", p.high)]
    for item in candidates:
        field, value = item if kind != "categorical" else ("choices", item)
        trial_cfg = SearchSpace((p,)).apply(cfg, {p.label: value})
        try:
            settings_from_dict(trial_cfg)
        except ConfigError as exc:
            raise ConfigError(f"study.space.{key}.{field}", value, f"{exc.key} {exc.allowed}") from None
    return p


def parse_space(space: Any, cfg: dict) -> SearchSpace:
    """Validate a study's ``space`` against the run config ``cfg`` (raises :class:`ConfigError`)."""
    if not isinstance(space, dict) or not space:
        raise ConfigError("study.space", space, "allowed: a non-empty mapping of config keys to parameters")
    params = tuple(_param(key, spec, cfg) for key, spec in _leaves(space))
    names = [p.label for p in params]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup:
        raise ConfigError("study.space", dup, "allowed: each config key tuned once")
    return SearchSpace(params)
