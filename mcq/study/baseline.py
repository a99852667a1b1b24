"""The paper's fixed parameters, trained on the study's own seeds and scored the same way.

The paper compared modalities under one shared parameter set; the table at the end of a
study sets its best parameters next to those, measured on the same seeds with the same
objective, so the gain from tuning is read off directly. The result is stored in the Optuna
study (keyed by the configuration it measured), so resuming or re-printing a study does not
train it again.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

from mcq.study.definition import StudyDefinition, baseline_config
from mcq.study.objective import evaluate

__all__ = ["Baseline", "latest_baseline", "evaluate_baseline"]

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
    cfg = baseline_config(defn, run_cfg)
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
        cfg = baseline_config(defn, run_cfg)
        value, results = evaluate(cfg, defn)
        found = Baseline(value, [r.to_attr() for r in results], defn.space.current(cfg)).to_attr()
        study.set_user_attr(key, found)
    if study.user_attrs.get(LATEST_ATTR) != key:
        study.set_user_attr(LATEST_ATTR, key)
    return Baseline(**found)
