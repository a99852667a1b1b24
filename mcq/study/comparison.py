"""The best of several modality studies side by side: the question the paper could not answer.

Each modality's study (of one definition) has its own best parameters; the comparison sets
their scores next to each other and next to the paper's shared parameters on the same seeds,
as a table and a figure, logged to MLflow as one run. It trains nothing: everything comes
from the studies in the storage.
"""

from __future__ import annotations

from mcq.settings import ConfigError
from mcq.study.definition import StudyDefinition, StudySection
from mcq.study.objective import SEEDS_ATTR
from mcq.study.summary import best_trial, fmt, state_counts

__all__ = ["ModalityBest", "load_bests", "comparison_table", "comparison_figure", "compare_studies"]


class ModalityBest:
    def __init__(self, modality: str, study, defn: StudyDefinition):
        from mcq.study.objective import latest_baseline

        self.modality = modality
        self.study = study
        self.counts = state_counts(study)
        self.best = best_trial(study)
        self.params = defn.space.from_optuna(self.best.params) if self.best else {}
        self.seeds = (self.best.user_attrs.get(SEEDS_ATTR) or []) if self.best else []
        self.baseline = latest_baseline(study)

    @property
    def value(self) -> float | None:
        return self.best.value if self.best else None


def load_bests(options: StudySection, defn: StudyDefinition, modalities) -> list[ModalityBest]:
    import optuna

    from mcq.study.storage import open_storage, resolve_url, shown_url, sqlite_path

    url = resolve_url(options.storage)
    path = sqlite_path(url)
    if path is not None and not path.exists():
        raise ConfigError("study.storage", url, f"no study storage at {path}; run the studies first")
    storage = open_storage(url, options.heartbeat_seconds, options.grace_seconds)
    names = set(optuna.get_all_study_names(storage))
    out = []
    for m in modalities:
        name = f"{defn.definition}-{m}"
        if name not in names:
            there = ", ".join(sorted(names)) or "none"
            raise ConfigError("study.compare", m, f"no study '{name}' in {shown_url(url)}; studies there: {there}")
        out.append(ModalityBest(m, optuna.load_study(study_name=name, storage=storage), defn))
    return out


def comparison_table(bests: list[ModalityBest], defn: StudyDefinition) -> str:
    labels = [p.label for p in defn.space.params]
    head = ["modality", "trials c/p/f", "best", "paper", "best/paper", "solved", "paper solved", *labels]
    rows = []
    for b in bests:
        c = b.counts
        paper = b.baseline.value if b.baseline else None
        solved = f"{sum(1 for r in b.seeds if r and r['solved'])}/{sum(1 for r in b.seeds if r)}" if b.best else "-"
        p_solved = f"{sum(1 for r in b.baseline.seeds if r['solved'])}/{len(b.baseline.seeds)}" if b.baseline else "-"
        rows.append(
            [
                b.modality,
                f"{c['COMPLETE']}/{c['PRUNED']}/{c['FAIL']}",
                fmt(b.value) if b.value is not None else "-",
                fmt(paper) if paper is not None else "-",
                f"{b.value / paper:.3f}" if (b.value is not None and paper) else "-",
                solved,
                p_solved,
                *(fmt(b.params.get(k, "-")) for k in labels),
            ]
        )
    widths = [max(len(str(r[i])) for r in [head, *rows]) for i in range(len(head))]
    lines = ["  ".join(str(v).ljust(w) for v, w in zip(r, widths)).rstrip() for r in [head, *rows]]
    return (
        f"comparison of '{defn.definition}' studies: "
        "best trial vs the paper's shared fixed parameters on the same seeds\n"
        + "\n".join(f"  {b.modality}: {(b.study.user_attrs.get('mcq.study') or {}).get('objective')}" for b in bests)
        + "\n"
        + "\n".join(lines)
    )


def comparison_figure(bests: list[ModalityBest], defn: StudyDefinition):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from optuna.trial import TrialState

    fig, (ax, hist) = plt.subplots(1, 2, figsize=(13, 5))
    x = np.arange(len(bests))
    w = 0.38
    for i, b in enumerate(bests):
        if b.value is not None:
            ax.bar(i - w / 2, b.value, w, color="tab:blue", label="tuned (best trial)" if i == 0 else None)
            vals = [r["value"] for r in b.seeds if r]
            ax.scatter(np.full(len(vals), i - w / 2), vals, color="k", s=12, zorder=3)
        if b.baseline is not None:
            ax.bar(i + w / 2, b.baseline.value, w, color="tab:grey", label="paper's parameters" if i == 0 else None)
            vals = [r["value"] for r in b.baseline.seeds]
            ax.scatter(np.full(len(vals), i + w / 2), vals, color="k", s=12, zorder=3)
        done = b.study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
        if done:
            done = sorted(done, key=lambda t: t.number)
            hist.step(
                [t.number for t in done], np.minimum.accumulate([t.value for t in done]), where="post", label=b.modality
            )
    ax.set_xticks(x, [b.modality for b in bests])
    ax.set_ylabel(f"{defn.objective.statistic} {defn.objective.metric} (dots: seeds)")
    ax.set_title("each modality tuned on its own vs the paper's shared parameters")
    ax.legend()
    hist.set_xlabel("trial")
    hist.set_ylabel("best objective so far")
    hist.set_title("optimisation history")
    hist.legend()
    fig.tight_layout()
    return fig


def compare_studies(defn: StudyDefinition, options: StudySection, settings, echo=print) -> str | None:
    """Print the comparison; log it to MLflow when tracking is on (returns the run id)."""
    bests = load_bests(options, defn, options.compare)
    table = comparison_table(bests, defn)
    echo(table)
    if not settings.tracking.enabled:
        return None
    import matplotlib.pyplot as plt

    from mcq.study.storage import resolve_url, shown_url
    from mcq.study.tracking import mlflow_name
    from mcq.tracking import RunTracker, run_tags

    tags = {
        **{k: v for k, v in run_tags(settings, settings.engine).items() if k not in ("modality", "engine")},
        "mcq.kind": "study-comparison",
        "study.definition": defn.definition,
        "optuna.storage": shown_url(resolve_url(options.storage)),
        "modalities": ",".join(options.compare),
        "optuna.studies": ",".join(b.study.study_name for b in bests),
    }
    with RunTracker(settings.tracking, f"compare-{defn.definition}", {}, tags) as run:
        metrics = {}
        for b in bests:
            if b.value is not None:
                metrics[mlflow_name(f"best_value.{b.modality}")] = b.value
            if b.baseline is not None:
                metrics[mlflow_name(f"paper_value.{b.modality}")] = b.baseline.value
        run.log_metrics(metrics)
        run.client.log_text(run.run_id, table + "\n", "comparison.txt")
        fig = comparison_figure(bests, defn)
        run.client.log_figure(run.run_id, fig, "figures/comparison.png")
        plt.close(fig)
    echo(f"mcq.study: comparison logged as MLflow run {run.run_id} in experiment '{settings.tracking.experiment}'")
    return run.run_id
