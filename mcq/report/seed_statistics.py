"""Statistics of episodes to solve over seeds: the numbers a verdict on the paper can rest on.

The paper compared configurations by one run each. Here every configuration has many seeds,
and a run that never solved is not dropped: its episodes to solve is ``inf`` (it needed more
than ``max_episodes``). Rank statistics (quantiles, Mann-Whitney U, Spearman) handle that
honestly, since an unsolved run ranks behind every solved one whatever its true value; a
mean cannot, so means and their bootstrap intervals are over the solved runs only and say so.

Pure functions of arrays: no MLflow, no files. The heavy lifting is scipy.stats.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

__all__ = [
    "UNSOLVED",
    "MIN_FOR_INTERVAL",
    "censored_quantiles",
    "bootstrap_mean_ci",
    "ConfigStats",
    "config_stats",
    "Comparison",
    "compare",
    "holm",
    "Trend",
    "trend",
]

#: Episodes to solve of a run that did not solve: it ranks behind every solved run.
UNSOLVED = np.inf

#: Solved runs a bootstrap interval of their mean needs to be shown: BCa from fewer is noise
#: dressed as precision (its acceleration and bias terms rest on a handful of values).
MIN_FOR_INTERVAL = 5

_SENTINEL = 1e300  # finite stand-in for inf while numpy interpolates quantiles


def censored_quantiles(values: np.ndarray, qs: Sequence[float]) -> np.ndarray:
    """Quantiles (numpy's linear rule) of values that may hold ``inf``.

    A quantile that falls on or between unsolved runs is ``inf``: the data then only say it is
    beyond ``max_episodes``. Interpolating against a huge finite stand-in gives exactly that
    (anything past the largest solved value is mapped back to ``inf``) without the NaN that
    ``inf * 0`` would give.
    """
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        return np.full(len(qs), np.nan)
    finite = v[np.isfinite(v)]
    top = finite.max() if finite.size else -np.inf
    q = np.quantile(np.where(np.isfinite(v), v, _SENTINEL), qs)
    return np.where(q > top, np.inf, q)


def bootstrap_mean_ci(values: np.ndarray, confidence: float = 0.95, n_resamples: int = 2000, seed: int = 0):
    """BCa bootstrap interval of the mean of finite ``values`` (NaNs when fewer than two).

    Seeded, so the report is reproducible and a test can recompute the same interval.
    """
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size < 2:
        return (float("nan"), float("nan"))
    if np.ptp(v) == 0:  # BCa is undefined on constant data; the interval is the point
        return (float(v[0]), float(v[0]))
    res = stats.bootstrap(
        (v,),
        np.mean,
        confidence_level=confidence,
        n_resamples=n_resamples,
        method="BCa",
        rng=np.random.default_rng(seed),
    )
    return (float(res.confidence_interval.low), float(res.confidence_interval.high))


@dataclass(frozen=True)
class ConfigStats:
    """One configuration over its seeds (the report's table row)."""

    n: int
    n_solved: int
    share_solved: float
    median: float  # episodes to solve, unsolved as inf (so inf when half or more failed)
    q25: float
    q75: float
    mean_solved: float  # mean episodes to solve of the solved runs
    mean_ci: tuple[float, float]  # bootstrap 95% interval of that mean (NaN below MIN_FOR_INTERVAL solved)
    best_streak_max: int  # longest run of wins in any seed
    best_streak_median: float
    mean_reward_before_solve: float  # mean over seeds of each run's mean reward up to solving


def config_stats(
    episodes_to_solve: np.ndarray,
    best_streaks: np.ndarray,
    mean_rewards_before_solve: np.ndarray,
    confidence: float = 0.95,
    seed: int = 0,
) -> ConfigStats:
    """Table row of one configuration from its runs' per-seed numbers."""
    e = np.asarray(episodes_to_solve, dtype=np.float64)
    solved = e[np.isfinite(e)]
    q25, med, q75 = censored_quantiles(e, [0.25, 0.5, 0.75])
    streaks = np.asarray(best_streaks, dtype=np.float64)
    return ConfigStats(
        n=int(e.size),
        n_solved=int(solved.size),
        share_solved=float(solved.size / e.size) if e.size else float("nan"),
        median=float(med),
        q25=float(q25),
        q75=float(q75),
        mean_solved=float(solved.mean()) if solved.size else float("nan"),
        mean_ci=bootstrap_mean_ci(solved, confidence, seed=seed)
        if solved.size >= MIN_FOR_INTERVAL
        else (float("nan"), float("nan")),
        best_streak_max=int(streaks.max()) if streaks.size else 0,
        best_streak_median=float(np.median(streaks)) if streaks.size else float("nan"),
        mean_reward_before_solve=float(np.mean(mean_rewards_before_solve))
        if len(mean_rewards_before_solve)
        else float("nan"),
    )


@dataclass(frozen=True)
class Comparison:
    """Mann-Whitney U test of two configurations' episodes to solve.

    ``effect`` is Cliff's delta (equal to the rank-biserial correlation),
    ``P(a > b) - P(a < b)`` over all pairs of one run of each: -1 when every run of ``a``
    solved sooner than every run of ``b``, 0 when neither tends to be sooner.
    """

    a: str
    b: str
    n_a: int
    n_b: int
    u: float  # U statistic of sample a
    p_value: float
    alternative: str  # of scipy: 'two-sided', 'less' (a solves sooner), 'greater'
    effect: float


def compare(
    a: np.ndarray, b: np.ndarray, alternative: str = "two-sided", names: tuple[str, str] = ("a", "b")
) -> Comparison:
    """Mann-Whitney U of ``a`` against ``b`` with Cliff's delta derived from U."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.size == 0 or b.size == 0:
        return Comparison(names[0], names[1], a.size, b.size, float("nan"), float("nan"), alternative, float("nan"))
    if np.array_equal(np.unique(a), np.unique(b)) and np.unique(a).size == 1:
        u, p = a.size * b.size / 2.0, 1.0  # identical constant samples (e.g. none solved)
    else:
        res = stats.mannwhitneyu(a, b, alternative=alternative, method="auto")
        u, p = float(res.statistic), float(res.pvalue)
    effect = 2.0 * u / (a.size * b.size) - 1.0
    return Comparison(names[0], names[1], int(a.size), int(b.size), float(u), float(p), alternative, float(effect))


def holm(p_values: Sequence[float]) -> np.ndarray:
    """Holm-Bonferroni adjusted p-values: a family of tests keeps its overall error rate.

    (scipy has only Benjamini-Hochberg, which controls a different error rate.)
    """
    p = np.asarray(p_values, dtype=np.float64)
    m = p.size
    order = np.argsort(p)
    adj = np.empty(m)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        adj[i] = running
    return adj


@dataclass(frozen=True)
class Trend:
    """Spearman rank correlation of a parameter with episodes to solve."""

    rho: float
    p_value: float
    alternative: str
    n: int


def trend(x: np.ndarray, y: np.ndarray, alternative: str = "two-sided") -> Trend:
    """Monotone association of ``x`` (a parameter's value per run) with ``y`` (episodes)."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.size < 3 or np.unique(x).size < 2 or np.unique(y).size < 2:
        return Trend(float("nan"), float("nan"), alternative, int(x.size))
    res = stats.spearmanr(x, y, alternative=alternative)
    return Trend(float(res.statistic), float(res.pvalue), alternative, int(x.size))
