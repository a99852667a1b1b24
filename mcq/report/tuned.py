"""Tuned vs paper parameters: each modality's best study result beside the paper's shared ones.

The paper compared modalities under one parameter set tuned for FM0; a study
(``python -m mcq.study``) tunes each modality on its own and trains the paper's parameters on
the same seeds as its baseline. This module reads what the studies log to MLflow (a parent
run per study, tagged ``mcq.kind=study``, with ``best.json`` holding the best trial's and the
baseline's per-seed results) and sets the two side by side per modality. It trains nothing.
With no study in the store the section says so.
"""

from __future__ import annotations

import json

import numpy as np

from mcq.report.seed_statistics import compare

__all__ = ["COLUMNS", "tuned_section", "tuned_rows"]

COLUMNS = [
    "definition",
    "modality",
    "study",
    "trials",
    "tuned solved",
    "paper solved",
    "tuned median",
    "paper median",
    "tuned objective",
    "paper objective",
    "p (Mann-Whitney)",
    "best parameters",
]


def _episodes(seeds: list[dict]) -> np.ndarray:
    """Per-seed episodes to solve, unsolved as inf (the study's penalty value is not an episode count)."""
    return np.array([float(s["value"]) if s.get("solved") else np.inf for s in seeds if s is not None])


def _median(e: np.ndarray):
    if not e.size:
        return None
    m = float(np.median(e))
    return "not solved" if np.isinf(m) else m


def tuned_rows(studies: list[dict]) -> list[dict]:
    """Rows of the section from each study's tags, metrics and ``best.json`` (pure)."""
    rows = []
    for s in sorted(studies, key=lambda s: (s["tags"].get("study.definition", ""), s["tags"].get("modality", ""))):
        tags, metrics, best = s["tags"], s["metrics"], s.get("best") or {}
        tuned = _episodes((best.get("best") or {}).get("seeds") or [])
        paper = _episodes((best.get("paper") or {}).get("seeds") or [])
        p = compare(tuned, paper).p_value if tuned.size and paper.size else float("nan")
        params = (best.get("best") or {}).get("params") or {k[5:]: v for k, v in tags.items() if k.startswith("best.")}
        rows.append(
            {
                "definition": tags.get("study.definition", "?"),
                "modality": tags.get("modality", "?"),
                "study": tags.get("optuna.study", "?"),
                "trials": int(metrics.get("n_complete", 0) + metrics.get("n_pruned", 0)),
                "tuned solved": f"{int(np.isfinite(tuned).sum())}/{tuned.size}" if tuned.size else "-",
                "paper solved": f"{int(np.isfinite(paper).sum())}/{paper.size}" if paper.size else "-",
                "tuned median": _median(tuned),
                "paper median": _median(paper),
                "tuned objective": metrics.get("best_value"),
                "paper objective": metrics.get("paper_value"),
                "p (Mann-Whitney)": None if np.isnan(p) else float(p),
                "best parameters": ", ".join(
                    f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in params.items()
                ),
            }
        )
    return rows


def tuned_section(store) -> dict:
    """The section's rows from every finished study in the store (``store``: a :class:`RunStore`)."""
    studies = []
    for run in store.search("tags.`mcq.kind` = 'study'"):
        entry = {"tags": dict(run.data.tags), "metrics": dict(run.data.metrics)}
        try:
            entry["best"] = json.loads(store.artifact(run.info.run_id, "best.json").read_text())
        except Exception:  # a study stopped before its final table: tags and metrics only
            entry["best"] = None
        studies.append(entry)
    if not studies:
        return {
            "rows": [],
            "columns": COLUMNS,
            "note": "No studies found in the store (python -m mcq.study study=tuned modality=<fm> adds one).",
        }
    rows = tuned_rows(studies)
    modalities = {r["modality"] for r in rows}
    note = (
        "Per study: the best trial's seeds against the paper's parameters (alpha 0.1, gamma 0.95, epsilon 0.95, "
        "decay 0.35, 10 bins) trained on the same seeds; medians of episodes to solve (unsolved seeds rank last), "
        "two-sided Mann-Whitney U between the two; objective as the study scored it (unsolved seeds penalised)."
    )
    if len(modalities) < 2:
        note += " Only one modality has a study so far: run the others to compare modalities once tuned."
    return {"rows": rows, "columns": COLUMNS, "note": note}
