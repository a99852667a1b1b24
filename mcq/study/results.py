"""A study's results: its best trial beside the paper's parameters, and modalities side by side.

Everything here is read from the studies in the storage; nothing trains. The comparison of
several modalities' studies (of one definition) is the question the paper could not answer:
each modality with its own best parameters, next to the paper's shared ones on the same seeds.
"""

from __future__ import annotations

from collections import Counter

from mcq.settings import ConfigError, Settings
from mcq.study.definition import StudyDefinition, StudySection
from mcq.study.objective import SEEDS_ATTR, latest_baseline

__all__ = ["state_counts", "best_trial", "summary_table", "compare_studies"]


def fmt(v) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def state_counts(study) -> Counter:
    return Counter(t.state.name for t in study.get_trials(deepcopy=False))


def best_trial(study):
    """The best complete trial, the first of equals (Optuna's ``best_trial`` leaves ties to the storage's order)."""
    from optuna.study import StudyDirection
    from optuna.trial import TrialState

    sign = 1 if study.direction == StudyDirection.MINIMIZE else -1
    done = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    return min(done, key=lambda t: (sign * t.value, t.number)) if done else None


def _table(rows: list[list[str]]) -> list[str]:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return ["  ".join(v.ljust(w) for v, w in zip(r, widths)).rstrip() for r in rows]


def _seeds_text(results) -> str:
    return " ".join(fmt(int(r["value"]) if float(r["value"]).is_integer() else r["value"]) for r in results) or "-"


def _solved_text(results) -> str:
    return f"{sum(1 for r in results if r['solved'])}/{len(results)}" if results else "-"


def summary_table(study, defn: StudyDefinition, settings: Settings, baseline=None) -> str:
    c, best = state_counts(study), best_trial(study)
    head = (
        f"study {study.study_name}: {c['COMPLETE'] + c['PRUNED']} of {defn.n_trials} trials "
        f"({c['COMPLETE']} complete, {c['PRUNED']} pruned; besides them {c['FAIL']} failed"
        + (f", {c['RUNNING']} running" if c["RUNNING"] else "")
        + (f", {c['WAITING']} queued" if c["WAITING"] else "")
        + f"), modality {settings.modality.label}\nobjective: {defn.describe_objective(settings)}\n"
    )
    best_vals = defn.space.from_optuna(best.params) if best else {}
    paper_vals = baseline.values if baseline else {}
    best_seeds = (best.user_attrs.get(SEEDS_ATTR) or []) if best else []
    paper_seeds = baseline.seeds if baseline else []
    rows = [["", "searched", f"best (trial {best.number})" if best else "best (none complete)", "paper"]]
    rows += [
        [p.label, p.describe(), fmt(best_vals.get(p.label, "-")), fmt(paper_vals.get(p.label, "-"))]
        for p in defn.space.params
    ]
    rows += [
        ["objective", "", fmt(best.value) if best else "-", fmt(baseline.value) if baseline else "not evaluated"],
        ["per seed", ",".join(map(str, defn.seeds)), _seeds_text(best_seeds), _seeds_text(paper_seeds)],
        ["seeds solved", "", _solved_text(best_seeds), _solved_text(paper_seeds)],
    ]
    return head + "\n".join(_table(rows))


class ModalityBest:
    def __init__(self, modality: str, study, defn: StudyDefinition):
        self.modality, self.study, self.counts, self.best = modality, study, state_counts(study), best_trial(study)
        self.value = self.best.value if self.best else None
        self.params = defn.space.from_optuna(self.best.params) if self.best else {}
        self.seeds = (self.best.user_attrs.get(SEEDS_ATTR) or []) if self.best else []
        self.baseline = latest_baseline(study)


def _load_bests(options: StudySection, defn: StudyDefinition) -> list[ModalityBest]:
    import optuna

    from mcq.study.storage import open_storage, resolve_url, shown_url, sqlite_path

    url = resolve_url(options.storage)
    path = sqlite_path(url)
    if path is not None and not path.exists():
        raise ConfigError("study.storage", url, f"no study storage at {path}; run the studies first")
    storage = open_storage(url, options.heartbeat_seconds, options.grace_seconds)
    names = set(optuna.get_all_study_names(storage))
    out = []
    for m in options.compare:
        name = f"{defn.definition}-{m}"
        if name not in names:
            there = ", ".join(sorted(names)) or "none"
            raise ConfigError("study.compare", m, f"no study '{name}' in {shown_url(url)}; studies there: {there}")
        out.append(ModalityBest(m, optuna.load_study(study_name=name, storage=storage), defn))
    return out


def comparison_table(bests: list[ModalityBest], defn: StudyDefinition) -> str:
    labels = [p.label for p in defn.space.params]
    rows = [["modality", "trials c/p/f", "best", "paper", "best/paper", "solved", "paper solved", *labels]]
    for b in bests:
        c, paper = b.counts, b.baseline.value if b.baseline else None
        rows.append(
            [
                b.modality,
                f"{c['COMPLETE']}/{c['PRUNED']}/{c['FAIL']}",
                fmt(b.value) if b.value is not None else "-",
                fmt(paper) if paper is not None else "-",
                f"{b.value / paper:.3f}" if (b.value is not None and paper) else "-",
                _solved_text(b.seeds),
                _solved_text(b.baseline.seeds if b.baseline else []),
                *(fmt(b.params.get(k, "-")) for k in labels),
            ]
        )
    objectives = [f"  {b.modality}: {(b.study.user_attrs.get('mcq.study') or {}).get('objective')}" for b in bests]
    title = f"comparison of '{defn.definition}' studies: best trial vs the paper's shared fixed parameters"
    title += " on the same seeds"
    return "\n".join([title, *objectives, *_table(rows)])


def comparison_figure(bests: list[ModalityBest], defn: StudyDefinition):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from optuna.trial import TrialState

    fig, (ax, hist) = plt.subplots(1, 2, figsize=(13, 5))
    w = 0.38
    for i, b in enumerate(bests):
        for x, value, seeds, colour, label in (
            (i - w / 2, b.value, b.seeds, "tab:blue", "tuned (best trial)"),
            (
                i + w / 2,
                b.baseline and b.baseline.value,
                b.baseline and b.baseline.seeds,
                "tab:grey",
                "paper's parameters",
            ),
        ):
            if value is not None:
                ax.bar(x, value, w, color=colour, label=label if i == 0 else None)
                vals = [r["value"] for r in seeds]
                ax.scatter(np.full(len(vals), x), vals, color="k", s=12, zorder=3)
        done = sorted(b.study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)), key=lambda t: t.number)
        if done:
            best_so_far = np.minimum.accumulate([t.value for t in done])
            hist.step([t.number for t in done], best_so_far, where="post", label=b.modality)
    ax.set_xticks(np.arange(len(bests)), [b.modality for b in bests])
    ax.set_ylabel(f"{defn.objective.statistic} {defn.objective.metric} (dots: seeds)")
    ax.set_title("each modality tuned on its own vs the paper's shared parameters")
    ax.legend()
    hist.set(xlabel="trial", ylabel="best objective so far", title="optimisation history")
    hist.legend()
    fig.tight_layout()
    return fig


def compare_studies(defn: StudyDefinition, options: StudySection, settings, echo=print) -> str | None:
    """Print the comparison; log it to MLflow when tracking is on (returns the run id)."""
    bests = _load_bests(options, defn)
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
        metrics = {mlflow_name(f"best_value.{b.modality}"): b.value for b in bests if b.value is not None}
        metrics |= {mlflow_name(f"paper_value.{b.modality}"): b.baseline.value for b in bests if b.baseline}
        run.log_metrics(metrics)
        run.client.log_text(run.run_id, table + "\n", "comparison.txt")
        fig = comparison_figure(bests, defn)
        run.client.log_figure(run.run_id, fig, "figures/comparison.png")
        plt.close(fig)
    echo(f"mcq.study: comparison logged as MLflow run {run.run_id} in experiment '{settings.tracking.experiment}'")
    return run.run_id
