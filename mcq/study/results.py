"""A study's results: its best trial beside the paper's parameters, and modalities side by side.

Everything here is read from the studies in the storage; nothing trains. The comparison of
several modalities' studies (of one definition) is the question the paper could not answer:
each modality with its own best parameters, next to the paper's shared ones on the same seeds.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import optuna
from optuna.study import StudyDirection
from optuna.trial import TrialState

from mcq.core.settings import ConfigError, Settings
from mcq.study.definition import STUDY_ATTR, StudyDefinition, StudySection
from mcq.study.objective import SEEDS_ATTR, Baseline, latest_baseline
from mcq.study.storage import open_storage, resolve_url, shown_url, sqlite_path

__all__ = ["state_counts", "counted", "best_trial", "summary_table", "compare_studies"]


def fmt(v) -> str:
    return "-" if v is None else f"{v:.6g}" if isinstance(v, float) else str(v)


def state_counts(study) -> Counter:
    return Counter(t.state.name for t in study.get_trials(deepcopy=False))


def counted(study, states=("COMPLETE", "PRUNED")) -> int:
    """Trials that count towards ``n_trials`` (or in ``states``)."""
    return sum(state_counts(study)[s] for s in states)


def best_trial(study):
    """The best complete trial, the first of equals (Optuna's ``best_trial`` leaves ties to the storage's order)."""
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


class StudyResult:
    """A study's counts and best trial (its config values and seeds), and the paper's baseline beside it."""

    def __init__(self, study, defn: StudyDefinition, baseline: Baseline | None):
        self.study, self.counts, self.best = study, state_counts(study), best_trial(study)
        self.baseline = baseline or Baseline(None, [], {})  # value None: not evaluated
        self.value = self.best.value if self.best else None
        self.params = defn.space.from_optuna(self.best.params) if self.best else {}
        self.seeds = (self.best.user_attrs.get(SEEDS_ATTR) or []) if self.best else []


def summary_table(r: StudyResult, defn: StudyDefinition, settings: Settings) -> str:
    c, best, paper = r.counts, r.best, r.baseline
    head = (
        f"study {r.study.study_name}: {c['COMPLETE'] + c['PRUNED']} of {defn.n_trials} trials "
        f"({c['COMPLETE']} complete, {c['PRUNED']} pruned; besides them {c['FAIL']} failed"
        + (f", {c['RUNNING']} running" if c["RUNNING"] else "")
        + (f", {c['WAITING']} queued" if c["WAITING"] else "")
        + f"), modality {settings.modality.label}\nobjective: {defn.describe_objective(settings)}\n"
    )
    rows = [["", "searched", f"best (trial {best.number})" if best else "best (none complete)", "paper"]]
    rows += [
        [p.label, p.describe(), fmt(r.params.get(p.label, "-")), fmt(paper.values.get(p.label, "-"))]
        for p in defn.space.params
    ]
    rows += [
        ["objective", "", fmt(r.value), "not evaluated" if paper.value is None else fmt(paper.value)],
        ["per seed", ",".join(map(str, defn.seeds)), _seeds_text(r.seeds), _seeds_text(paper.seeds)],
        ["seeds solved", "", _solved_text(r.seeds), _solved_text(paper.seeds)],
    ]
    return head + "\n".join(_table(rows))


def _load_bests(options: StudySection, defn: StudyDefinition) -> dict[str, StudyResult]:
    url = resolve_url(options.storage)
    path = sqlite_path(url)
    if path is not None and not path.exists():
        raise ConfigError("study.storage", url, f"no study storage at {path}; run the studies first")
    storage = open_storage(url, options.heartbeat_seconds, options.grace_seconds)
    names = set(optuna.get_all_study_names(storage))
    out = {}
    for m in options.compare:
        name = f"{defn.definition}-{m}"
        if name not in names:
            there = ", ".join(sorted(names)) or "none"
            raise ConfigError("study.compare", m, f"no study '{name}' in {shown_url(url)}; studies there: {there}")
        study = optuna.load_study(study_name=name, storage=storage)
        out[m] = StudyResult(study, defn, latest_baseline(study))
    return out


def comparison_table(bests: dict[str, StudyResult], defn: StudyDefinition) -> str:
    labels = [p.label for p in defn.space.params]
    rows = [["modality", "trials c/p/f", "best", "paper", "best/paper", "solved", "paper solved", *labels]]
    for m, b in bests.items():
        c, paper = b.counts, b.baseline.value
        rows.append(
            [
                m,
                f"{c['COMPLETE']}/{c['PRUNED']}/{c['FAIL']}",
                fmt(b.value),
                fmt(paper),
                f"{b.value / paper:.3f}" if (b.value is not None and paper) else "-",
                _solved_text(b.seeds),
                _solved_text(b.baseline.seeds),
                *(fmt(b.params.get(k, "-")) for k in labels),
            ]
        )
    objectives = [f"  {m}: {(b.study.user_attrs.get(STUDY_ATTR) or {}).get('objective')}" for m, b in bests.items()]
    title = f"comparison of '{defn.definition}' studies: best trial vs the paper's shared fixed parameters"
    title += " on the same seeds"
    return "\n".join([title, *objectives, *_table(rows)])


def comparison_figure(bests: dict[str, StudyResult], defn: StudyDefinition):
    """A plain Matplotlib figure, as :mod:`mcq.plots.run_figures` draws: no pyplot, no backend, no global state."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13, 5), layout="tight")
    ax, hist = fig.subplots(1, 2)
    w, better = 0.38, np.minimum if defn.objective.direction == "minimize" else np.maximum
    for i, (m, b) in enumerate(bests.items()):
        for x, value, seeds, colour, label in (
            (i - w / 2, b.value, b.seeds, "tab:blue", "tuned (best trial)"),
            (i + w / 2, b.baseline.value, b.baseline.seeds, "tab:grey", "paper's parameters"),
        ):
            if value is not None:
                ax.bar(x, value, w, color=colour, label=label if i == 0 else None)
                vals = [r["value"] for r in seeds]
                ax.scatter(np.full(len(vals), x), vals, color="k", s=12, zorder=3)
        done = sorted(b.study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)), key=lambda t: t.number)
        if done:
            best_so_far = better.accumulate([t.value for t in done])
            hist.step([t.number for t in done], best_so_far, where="post", label=m)
    ax.set_xticks(np.arange(len(bests)), list(bests))
    ax.set_ylabel(f"{defn.objective.statistic} {defn.objective.metric} (dots: seeds)")
    ax.set_title("each modality tuned on its own vs the paper's shared parameters")
    ax.legend()
    hist.set(xlabel="trial", ylabel="best objective so far", title="optimisation history")
    hist.legend()
    return fig


def compare_studies(defn: StudyDefinition, options: StudySection, settings, echo=print) -> str | None:
    """Print the comparison; log it to MLflow when tracking is on (returns the run id)."""
    bests = _load_bests(options, defn)
    table = comparison_table(bests, defn)
    echo(table)
    if not settings.tracking.enabled:
        return None
    from mcq.tracking.run_tracker import RunTracker, mlflow_name, run_tags

    tags = {
        **{k: v for k, v in run_tags(settings, settings.engine).items() if k not in ("modality", "engine")},
        "mcq.kind": "study-comparison",
        "study.definition": defn.definition,
        "optuna.storage": shown_url(resolve_url(options.storage)),
        "modalities": ",".join(options.compare),
        "optuna.studies": ",".join(b.study.study_name for b in bests.values()),
    }
    with RunTracker(settings.tracking, f"compare-{defn.definition}", {}, tags) as run:
        metrics = {mlflow_name(f"best_value.{m}"): b.value for m, b in bests.items() if b.value is not None}
        metrics |= {
            mlflow_name(f"paper_value.{m}"): b.baseline.value for m, b in bests.items() if b.baseline.value is not None
        }
        run.log_metrics(metrics)
        run.client.log_text(run.run_id, table + "\n", "comparison.txt")
        run.client.log_figure(run.run_id, comparison_figure(bests, defn), "figures/comparison.png")
    echo(f"mcq.study: comparison logged as MLflow run {run.run_id} in experiment '{settings.tracking.experiment}'")
    return run.run_id
