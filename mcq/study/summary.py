"""The table a study ends with: its best parameters and score beside the paper's, same seeds."""

from __future__ import annotations

from optuna.trial import TrialState

from mcq.settings import Settings
from mcq.study.definition import StudyDefinition

__all__ = ["fmt", "state_counts", "best_trial", "seed_values", "summary_table"]


def fmt(v) -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def state_counts(study) -> dict[str, int]:
    out = {"COMPLETE": 0, "PRUNED": 0, "FAIL": 0, "RUNNING": 0, "WAITING": 0}
    for t in study.get_trials(deepcopy=False):
        out[t.state.name] = out.get(t.state.name, 0) + 1
    return out


def best_trial(study):
    done = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    return min(done, key=lambda t: (t.value, t.number)) if done else None


def seed_values(attrs: dict, seeds) -> list:
    """Per-seed results in seed order, from trial user attributes (None where not trained)."""
    return [attrs.get(f"seed.{s}") for s in seeds]


def _seeds_text(results) -> str:
    return " ".join(
        "-" if r is None else fmt(int(r["value"]) if float(r["value"]).is_integer() else r["value"]) for r in results
    )


def _solved_text(results) -> str:
    done = [r for r in results if r is not None]
    return f"{sum(1 for r in done if r['solved'])}/{len(done)}"


def summary_table(study, defn: StudyDefinition, settings: Settings, baseline=None) -> str:
    counts = state_counts(study)
    best = best_trial(study)
    head = (
        f"study {study.study_name}: {sum(counts[s] for s in ('COMPLETE', 'PRUNED', 'FAIL'))} of {defn.n_trials} trials "
        f"({counts['COMPLETE']} complete, {counts['PRUNED']} pruned, {counts['FAIL']} failed"
        + (f", {counts['RUNNING']} running" if counts["RUNNING"] else "")
        + f"), modality {settings.modality.label}\n"
        f"objective: {defn.describe_objective(settings)}\n"
    )
    best_vals = defn.space.from_optuna(best.params) if best else {}
    paper_vals = baseline.values if baseline else {}
    best_name = f"best (trial {best.number})" if best else "best (none complete)"
    rows = [
        (p.label, p.describe(), fmt(best_vals.get(p.label, "-")), fmt(paper_vals.get(p.label, "-")))
        for p in defn.space.params
    ]
    b_seeds = baseline.seeds if baseline else None
    t_seeds = seed_values(best.user_attrs, defn.seeds) if best else None
    rows += [
        ("objective", "", fmt(best.value) if best else "-", fmt(baseline.value) if baseline else "not evaluated"),
        (
            "per seed",
            ",".join(map(str, defn.seeds)),
            _seeds_text(t_seeds) if t_seeds else "-",
            _seeds_text(b_seeds) if b_seeds else "-",
        ),
        ("seeds solved", "", _solved_text(t_seeds) if t_seeds else "-", _solved_text(b_seeds) if b_seeds else "-"),
    ]
    head_row = ("", "searched", best_name, "paper")
    widths = [max(len(r[i]) for r in [head_row, *rows]) for i in range(3)]
    lines = [f"{a:<{widths[0]}}  {b:<{widths[1]}}  {c:>{widths[2]}}  {d}".rstrip() for a, b, c, d in [head_row, *rows]]
    return head + "\n".join(lines)
