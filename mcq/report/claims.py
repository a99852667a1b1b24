"""The paper's conclusions as testable claims, each with a verdict derived by a stated rule.

The paper drew each conclusion from one run per configuration and figures read by eye. Here
a claim is a function of the runs of many seeds; its verdict is ``holds``, ``does not hold``
or ``inconclusive``, never written by hand. The rules (all in :class:`Rules`):

- *A is best / fewest episodes* (FM0 among modalities, decay 0.35 among decays): one-sided
  Mann-Whitney U of A against each other configuration, Holm-adjusted over the family.
  Holds when A solves in significantly fewer episodes than every other; does not hold when
  any other solves in significantly fewer than A; inconclusive otherwise (A ties with one).
- *Larger P needs more (or fewer) episodes*: one-sided Spearman correlation of P with
  episodes to solve over all runs; holds when significant in the claimed direction, does not
  hold when significant the other way, inconclusive otherwise. With only two levels of P there
  is no trend, only two groups: a one-sided Mann-Whitney U of one level against the other.
- *M cannot solve within 10,000 episodes*: holds when no seed solved within the horizon,
  does not hold when any did (one solving seed shows it can); inconclusive when the runs
  stopped before the horizon.
- *Trajectories do not depend on the modality*: see :mod:`mcq.report.trajectory_similarity`; does
  not hold when the between-modality distance exceeds the between-seed yardstick by at
  least ``margin`` and the permutation test is significant; holds when the bootstrap 95%
  interval of the excess lies wholly below the margin ("little to no influence");
  inconclusive otherwise. The verdict names the modalities left out.

Every rule first asks for enough data: ``min_seeds`` runs per configuration (the trajectory
claim too, and ``min_solved`` solved agents per modality to take part in it), else inconclusive.
Unsolved runs take part in the rank tests as slower than any solved run.

Pure functions: no MLflow, no files.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from mcq.report.position_only import position_only_bound
from mcq.report.records import Configuration
from mcq.report.seed_statistics import compare, holm, trend
from mcq.report.trajectory_similarity import Similarity

__all__ = [
    "HOLDS",
    "FAILS",
    "INCONCLUSIVE",
    "Rules",
    "Claim",
    "best_of",
    "monotone",
    "cannot_solve",
    "trajectories_alike",
    "paper_claims",
    "CRITERIA",
]

HOLDS, FAILS, INCONCLUSIVE = "holds", "does not hold", "inconclusive"


@dataclass(frozen=True)
class Rules:
    alpha: float = 0.05
    """Significance level of every test (after Holm adjustment within a family)."""
    min_seeds: int = 5
    """Runs a configuration needs before any verdict is drawn from it."""
    min_solved: int = 3
    """Solved agents a modality needs to take part in the trajectory comparison."""
    margin: float = 0.25
    """'Little' influence: modalities at most 25% further apart than seeds of one modality."""
    horizon: int = 10_000
    """The paper's episode budget, the horizon of 'cannot solve'."""


@dataclass(frozen=True)
class Claim:
    id: str
    experiment: str
    statement: str  # the paper's conclusion
    paper: str  # what the paper reported
    measured: str  # what mcq measured
    verdict: str
    rule: str  # the rule that gave the verdict, in short


def _p(p: float) -> str:
    return "n/a" if not np.isfinite(p) else (f"{p:.2g}" if p >= 1e-4 else "<1e-4")


def _med(v: np.ndarray) -> str:
    m = float(np.median(v)) if v.size else float("nan")
    return "unsolved" if np.isinf(m) else f"{m:.0f}"


def best_of(groups: Mapping[str, np.ndarray], best: str, rules: Rules) -> tuple[str, str]:
    """Verdict and measurement of '``best`` needs the fewest episodes among ``groups``'."""
    if best not in groups:
        return INCONCLUSIVE, f"no runs of {best}"
    others = [g for g in groups if g != best]
    if not others:
        return INCONCLUSIVE, "nothing to compare with"
    small = [g for g, v in groups.items() if len(v) < rules.min_seeds]
    if small:
        return INCONCLUSIVE, f"fewer than {rules.min_seeds} seeds: {', '.join(small)}"
    a = groups[best]
    sooner = holm([compare(a, groups[g], "less").p_value for g in others])
    later = holm([compare(groups[g], a, "less").p_value for g in others])
    parts = [f"{best} median {_med(a)}"] + [
        f"{g} {_med(groups[g])} (p={_p(sooner[i])}"
        f"{', ' + g + ' sooner p=' + _p(later[i]) if later[i] < rules.alpha else ''})"
        for i, g in enumerate(others)
    ]
    measured = "; ".join(parts)
    if np.any(later < rules.alpha):
        return FAILS, measured
    if np.all(sooner < rules.alpha):
        return HOLDS, measured
    return INCONCLUSIVE, measured


def monotone(
    x: np.ndarray, y: np.ndarray, direction: int, name: str, rules: Rules, counts: Sequence[int]
) -> tuple[str, str]:
    """Verdict of 'larger ``name`` needs more (direction +1) or fewer (-1) episodes'.

    Over three or more levels a one-sided Spearman trend; over two levels there is no trend to
    speak of, only two groups, so it is a one-sided Mann-Whitney U of the one against the other.
    """
    if min(counts, default=0) < rules.min_seeds:
        return INCONCLUSIVE, f"fewer than {rules.min_seeds} runs for some {name}"
    medians = ", ".join(f"{v:g}: {_med(y[x == v])}" for v in np.unique(x))
    levels = np.unique(x)
    if levels.size == 2:
        lo, hi = y[x == levels[0]], y[x == levels[1]]
        sooner, later = (lo, hi) if direction > 0 else (hi, lo)  # the claim: ``sooner`` solves sooner
        claimed, other = compare(sooner, later, "less").p_value, compare(later, sooner, "less").p_value
        measured = (
            f"medians by {name} {medians}; two levels, so a two-group comparison: one-sided Mann-Whitney U "
            f"of {name} {levels[0]:g} vs {levels[1]:g}, p={_p(claimed)}"
        )
    else:
        up = trend(x, y, "greater")
        down = trend(x, y, "less")
        measured = (
            f"medians by {name} {medians}; Spearman rho({name}, episodes to solve) = {up.rho:+.2f} over {up.n} runs"
        )
        claimed_t, other_t = (up, down) if direction > 0 else (down, up)
        claimed, other = claimed_t.p_value, other_t.p_value
        measured += f", one-sided p={_p(claimed)}"
    if np.isfinite(claimed) and claimed < rules.alpha:
        return HOLDS, measured
    if np.isfinite(other) and other < rules.alpha:
        return FAILS, measured + f" (the other way p={_p(other)})"
    return INCONCLUSIVE, measured


def cannot_solve(
    episodes: np.ndarray, max_episodes: int, rules: Rules, best_streaks: np.ndarray | None = None
) -> tuple[str, str]:
    """Verdict of 'this configuration cannot solve within the horizon'.

    The best streaks do not enter the verdict; they are reported because the paper backed
    its FM4 result with one ("a maximum number of consecutive wins of 7").
    """
    e = np.asarray(episodes, dtype=np.float64)
    k = int(np.sum(e <= rules.horizon))
    measured = f"{k} of {e.size} seeds solved within {rules.horizon} episodes"
    if best_streaks is not None and len(best_streaks):
        measured += f"; best streak max {int(np.max(best_streaks))}, median {np.median(best_streaks):g}"
    if k:
        return FAILS, measured + f" (median of those {np.median(e[e <= rules.horizon]):.0f})"
    if e.size < rules.min_seeds:
        return INCONCLUSIVE, measured + f"; fewer than {rules.min_seeds} seeds"
    if max_episodes < rules.horizon:
        return INCONCLUSIVE, measured + f", but runs stopped at {max_episodes} episodes"
    return HOLDS, measured


def trajectories_alike(
    sim: Similarity | None, excluded: Sequence[str], rules: Rules, seeds: Mapping[str, int] | None = None
) -> tuple[str, str]:
    """Verdict of 'the learned trajectories do not depend on the modality'.

    Holds only when the whole bootstrap 95% interval of the excess lies below the margin;
    does not hold when the excess reaches the margin and the permutation test is significant.
    Like every claim it needs ``min_seeds`` runs of each modality compared (``seeds``).
    """
    note = f"; left out (fewer than {rules.min_solved} solved): {', '.join(excluded)}" if excluded else ""
    if sim is None or len(sim.groups) < 2:
        return INCONCLUSIVE, "fewer than two modalities with enough solved agents" + note
    lo, hi = sim.excess_ci
    measured = (
        f"JS distance between modalities {sim.pooled_between:.3f} vs between seeds {sim.pooled_within:.3f} "
        f"(excess {sim.excess:+.0%}, 95% CI {lo:+.0%} to {hi:+.0%}, permutation p={_p(sim.p_value)}) "
        f"over {', '.join(sim.groups)}" + note
    )
    few = [g for g in sim.groups if seeds is not None and seeds.get(g, 0) < rules.min_seeds]
    if few:
        return INCONCLUSIVE, measured + f"; fewer than {rules.min_seeds} seeds: {', '.join(few)}"
    if np.isfinite(hi) and hi < rules.margin:
        return HOLDS, measured
    if sim.excess >= rules.margin and np.isfinite(sim.p_value) and sim.p_value < rules.alpha:
        return FAILS, measured
    return INCONCLUSIVE, measured


# --- the paper's claims, per experiment --------------------------------------------------

_BEST = "one-sided Mann-Whitney vs each other, Holm, alpha {a}"
_TREND = "one-sided Spearman (two levels: one-sided Mann-Whitney U), alpha {a}"
_CANNOT = "holds iff no seed solved within {h} episodes"
_TRAJ = "95% CI of the excess below {m:.0%} holds; excess >= {m:.0%} with permutation p < {a} does not"


#: The two solve criteria every claim is judged under: the paper's streak, and greedy evaluation.
CRITERIA = {"streak": "episodes_to_solve", "greedy": "episodes_to_robust_solve"}


def _by(configs: Sequence[Configuration], key: str, criterion: str = "streak", **where) -> dict[str, np.ndarray]:
    out: dict[str, list[float]] = {}
    for c in configs:
        if all(str(c.config[k]) == str(v) for k, v in where.items()):
            out.setdefault(str(c.config[key]), []).extend(c.column(CRITERIA[criterion]).tolist())
    return {k: np.asarray(v) for k, v in out.items()}


def _pooled(configs: Sequence[Configuration], key: str, criterion: str = "streak", **where):
    x, y, counts = [], [], {}
    for c in configs:
        if all(str(c.config[k]) == str(v) for k, v in where.items()):
            e = c.column(CRITERIA[criterion])
            x += [float(c.config[key])] * e.size
            y += e.tolist()
            counts[c.config[key]] = counts.get(c.config[key], 0) + e.size
    return np.asarray(x), np.asarray(y), list(counts.values())


def _claim(cid, exp, statement, paper, rule, result) -> Claim:
    verdict, measured = result
    return Claim(cid, exp, statement, paper, measured, verdict, rule)


def _bins_levels(configs) -> list[str]:
    return sorted({str(c.config["bins"]) for c in configs}, key=lambda b: (len(b), b))


def paper_claims(
    experiment: str,
    configs: Sequence[Configuration],
    similarity: Mapping[str, tuple[Similarity | None, Sequence[str]]] | None = None,
    rules: Rules = Rules(),
    criterion: str = "streak",
) -> list[Claim]:
    """The paper's claims that ``experiment`` (exp1, exp2, exp3) can test, with verdicts.

    ``similarity`` maps a bins level to the trajectory comparison of the paper's Fig. 10
    modalities at that level and the modalities left out of it (exp3 only). ``criterion``
    says what "solved" means (:data:`CRITERIA`): ``streak`` (ten wins in a row while
    exploring, the paper's) or ``greedy`` (the robust solve of greedy evaluation); the same
    rules apply to either.
    """
    a = rules.alpha
    if criterion not in CRITERIA:
        raise ValueError(f"criterion={criterion} is not allowed; allowed: {', '.join(CRITERIA)}")
    out: list[Claim] = []
    if experiment == "exp1":
        for key, direction, statement, paper in (
            (
                "bins",
                +1,
                "Smaller bins are better (fewer episodes to solve)",
                "bins 10 best; 'dimensionality increases as the square of the bin size'",
            ),
            ("alpha", -1, "A larger learning rate alpha is better", "alpha 0.2 best (Fig. 4)"),
            ("gamma", -1, "A larger discount gamma is better", "gamma 0.95 best (Fig. 4)"),
            (
                "decay",
                -1,
                "A larger epsilon decay is better (within Experiment 1's range)",
                "decay 0.35, the largest tried, best (Fig. 4)",
            ),
        ):
            x, y, counts = _pooled(configs, key, criterion)
            out.append(
                _claim(
                    f"exp1-{key}",
                    experiment,
                    statement,
                    paper,
                    _TREND.format(a=a),
                    monotone(x, y, direction, key, rules, counts),
                )
            )
        groups = _by(configs, "decay", criterion)
        out.append(
            _claim(
                "exp1-decay-0.35",
                experiment,
                "Decay 0.35 is best",
                "fewest episodes at decay 0.35 (Sec. III-B)",
                _BEST.format(a=a),
                best_of(groups, "0.35", rules),
            )
        )
    elif experiment == "exp2":
        x, y, counts = _pooled(configs, "decay", criterion)
        out.append(
            _claim(
                "exp2-larger-decay",
                experiment,
                "A larger epsilon decay needs more episodes to solve",
                "larger decays 'tended to require more episodes' (Figs. 6-7)",
                _TREND.format(a=a),
                monotone(x, y, +1, "decay", rules, counts),
            )
        )
        out.append(
            _claim(
                "exp2-decay-0.35",
                experiment,
                "Decay 0.35 is best",
                "'decay 0.35 does result in the least number of episodes' (Sec. III-C)",
                _BEST.format(a=a),
                best_of(_by(configs, "decay", criterion), "0.35", rules),
            )
        )
    elif experiment == "exp3":
        for b in _bins_levels(configs):
            out.append(
                _claim(
                    f"exp3-fm0-fewest-b{b}",
                    experiment,
                    f"FM0 needs the fewest episodes ({b} bins)",
                    "FM0 'required the smallest number of episodes' (Fig. 9)",
                    _BEST.format(a=a),
                    best_of(_by(configs, "modality", criterion, bins=b), "fm0", rules),
                )
            )
        for m, paper in (
            ("fm4", "FM4 'failed to solve ten consecutive runs in the first 10,000 episodes', best streak 7"),
            (
                "fm4_paper",
                "the same result, measured on the paper code's FM4; fm4_paper reproduces its channel defect only "
                "(velocity seen through x's bounds), not its goal-step bootstrap nor its unclipped bins",
            ),
        ):
            for b in _bins_levels(configs):
                cs = [c for c in configs if c.config["modality"] == m and str(c.config["bins"]) == b]
                if not cs:
                    continue
                e = np.concatenate([c.column(CRITERIA[criterion]) for c in cs])
                streaks = np.concatenate([c.column("max_win_streak") for c in cs])
                max_ep = min(int(c.config["max_episodes"]) for c in cs)
                verdict, measured = cannot_solve(e, max_ep, rules, streaks)
                if m == "fm4":  # why, computed: a position-only policy lacks the energy (mcq/report/position_only.py)
                    measured += "; " + position_only_bound().text()
                out.append(
                    _claim(
                        f"exp3-{m}-cannot-b{b}",
                        experiment,
                        f"{m} cannot solve ten in a row within 10,000 episodes ({b} bins)",
                        paper,
                        _CANNOT.format(h=rules.horizon),
                        (verdict, measured),
                    )
                )
        for b in _bins_levels(configs):
            sim, excluded = (similarity or {}).get(b, (None, ()))
            seeds = {str(c.config["modality"]): len(c.runs) for c in configs if str(c.config["bins"]) == b}
            out.append(
                _claim(
                    f"exp3-trajectories-b{b}",
                    experiment,
                    f"Trajectories do not depend on the modality ({b} bins)",
                    "'little to no influence on the state-space trajectory' (FM0-FM3, Fig. 10)",
                    _TRAJ.format(m=rules.margin, a=a),
                    trajectories_alike(sim, excluded, rules, seeds),
                )
            )
        levels = _bins_levels(configs)
        if len(levels) > 1:
            x, y, counts = _pooled(configs, "bins", criterion, modality="fm0")
            out.append(
                _claim(
                    "exp3-bins",
                    experiment,
                    "Smaller bins are better (FM0)",
                    "bins 10 best (Sec. III-B)",
                    _TREND.format(a=a),
                    monotone(x, y, +1, "bins", rules, counts),
                )
            )
    return out
