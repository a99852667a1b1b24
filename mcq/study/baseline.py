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

from mcq.study.definition import StudyDefinition, baseline_config
from mcq.study.objective import SeedResult, evaluate

__all__ = ["Baseline", "baseline_attr", "stored_baseline", "latest_baseline", "evaluate_baseline"]


class Baseline:
    def __init__(self, value: float, seeds: list[dict], values: dict):
        self.value = value
        self.seeds = seeds
        """Per-seed results (``SeedResult`` as dicts)."""
        self.values = values
        """The tuned keys' values in the paper configuration."""

    def to_attr(self) -> dict:
        return {"value": self.value, "seeds": self.seeds, "values": self.values}


def baseline_attr(defn: StudyDefinition, run_cfg: dict) -> str:
    cfg = baseline_config(defn, run_cfg)
    payload = {
        "cfg": {k: v for k, v in cfg.items() if k != "tracking"},
        "seeds": list(defn.seeds),
        "objective": [defn.objective.statistic, defn.objective.unsolved_penalty],
    }
    return "baseline." + hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:12]


def stored_baseline(study, defn: StudyDefinition, run_cfg: dict) -> Baseline | None:
    d = study.user_attrs.get(baseline_attr(defn, run_cfg))
    return Baseline(d["value"], d["seeds"], d["values"]) if d else None


def latest_baseline(study) -> Baseline | None:
    """The baseline the study's last invocation evaluated (what a comparison shows)."""
    key = study.user_attrs.get("mcq.baseline")
    d = study.user_attrs.get(key) if key else None
    return Baseline(d["value"], d["seeds"], d["values"]) if d else None


def evaluate_baseline(study, defn: StudyDefinition, run_cfg: dict) -> Baseline:
    """The stored baseline, or train it now and store it."""
    key = baseline_attr(defn, run_cfg)
    found = stored_baseline(study, defn, run_cfg)
    if found is not None:
        if study.user_attrs.get("mcq.baseline") != key:
            study.set_user_attr("mcq.baseline", key)
        return found
    cfg = baseline_config(defn, run_cfg)
    value, results = evaluate(cfg, defn)
    b = Baseline(value, [r.to_attr() for r in results], defn.space.current(cfg))
    study.set_user_attr(key, b.to_attr())
    study.set_user_attr("mcq.baseline", key)
    return b


def seed_results(b: Baseline) -> list[SeedResult]:
    return [SeedResult(**d) for d in b.seeds]
