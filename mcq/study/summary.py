"""The table a study ends with: its best parameters and score beside the paper's, same seeds."""

from __future__ import annotations

from optuna.trial import TrialState

from mcq.settings import Settings
from mcq.study.definition import StudyDefinition
from mcq.study.objective import SEEDS_ATTR

__all__ = ["fmt", "state_counts", "best_trial", "summary_table"]


def fmt(v) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def state_counts(study) -> dict[str, int]:
    out = {"COMPLETE": 0, "PRUNED": 0, "FAIL": 0, "RUNNING": 0, "WAITING": 0}
    for t in study.get_trials(deepcopy=False):
        out[t.state.name] += 1
    return out


def best_trial(study):
    """The best complete trial in the study's direction, the first of equals."""
    from optuna.study import StudyDirection

    sign = 1 if study.direction == StudyDirection.MINIMIZE else -1
    done = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    return min(done, key=lambda t: (sign * t.value, t.number)) if done else None


def _seeds_text(results) -> str:
    return " ".join(fmt(int(r["value"]) if float(r["value"]).is_integer() else r["value"]) for r in results) or "-"


def _solved_text(results) -> str:
    return f"{sum(1 for r in results if r['solved'])}/{len(results)}" if results else "-"


def summary_table(study, defn: StudyDefinition, settings: Settings, baseline=None) -> str:
    c = state_counts(study)
    best = best_trial(study)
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
    rows = [
        (p.label, p.describe(), fmt(best_vals.get(p.label, "-")), fmt(paper_vals.get(p.label, "-")))
        for p in defn.space.params
    ]
    rows += [
        ("objective", "", fmt(best.value) if best else "-", fmt(baseline.value) if baseline else "not evaluated"),
        ("per seed", ",".join(map(str, defn.seeds)), _seeds_text(best_seeds), _seeds_text(paper_seeds)),
        ("seeds solved", "", _solved_text(best_seeds), _solved_text(paper_seeds)),
    ]
    head_row = ("", "searched", f"best (trial {best.number})" if best else "best (none complete)", "paper")
    widths = [max(len(r[i]) for r in [head_row, *rows]) for i in range(3)]
    lines = [f"{a:<{widths[0]}}  {b:<{widths[1]}}  {c:>{widths[2]}}  {d}".rstrip() for a, b, c, d in [head_row, *rows]]
    return head + "\n".join(lines)
