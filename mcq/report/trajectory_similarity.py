"""How alike learned trajectories are, as a number: the paper's Fig. 10 read without the eye.

The paper says the modalities have "little to no influence on the state-space trajectory".
What a trajectory is, here: the states (x, v) a trained agent passes through when it acts
greedily, pooled over a fixed set of start positions. The measure between two agents is the
Jensen-Shannon distance between their x-v visitation distributions on one fixed 12 x 12 grid
over the environment's bounds (the same grid for every modality and bin count, so that it
compares where the car goes, not how the agent discretises). The grid's size changes the
distances but hardly the comparison: on exp3 at 10 bins (FM0-FM2, 20 seeds) the excess
defined below was +4%, +3%, +3%, +3% and +2% on grids of 6, 8, 12, 16 and 24 cells a side;
12 keeps one agent's 10 greedy episodes (about 1,200 states) from leaving most cells empty.

Why this measure: a distribution of visited states ignores timing and the order of the
swings (which differ by a step or two between any two agents) but keeps what the figure
shows, the shape of the spiral and where it reaches; Jensen-Shannon is symmetric, bounded in
[0, 1] (base 2) and defined when one agent visits cells the other never does.

The yardstick is explicit: the same distance between seeds of one modality. Seeds share
everything but their random streams, so their spread is what "no influence" looks like.
The modality effect is the mean distance between agents of different modalities relative to
the mean distance between agents of the same modality (``excess``, 0 when modalities differ
no more than seeds do), and a label-permutation test (the ANOSIM/PERMANOVA idea, via
``scipy.stats.permutation_test``) says whether the excess could be chance; a bootstrap that
resamples agents within each modality gives the excess a 95% interval.

Pure functions of arrays: no MLflow, no files.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import combinations

import numpy as np
from scipy import stats
from scipy.spatial.distance import jensenshannon

from mcq.core.mountain_car import MAX_POSITION, MAX_SPEED, MIN_POSITION

__all__ = ["GRID", "visitation", "distance_matrix", "Similarity", "similarity"]

#: Cells of the visitation grid over x in [-1.2, 0.6] and v in [-0.07, 0.07].
GRID = (12, 12)
_EDGES = (np.linspace(MIN_POSITION, MAX_POSITION, GRID[0] + 1), np.linspace(-MAX_SPEED, MAX_SPEED, GRID[1] + 1))


def visitation(x: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Share of the visited states in each x-v cell, flattened (sums to 1)."""
    x = np.clip(np.asarray(x, dtype=np.float64), MIN_POSITION, MAX_POSITION)
    v = np.clip(np.asarray(v, dtype=np.float64), -MAX_SPEED, MAX_SPEED)
    h, _, _ = np.histogram2d(x, v, bins=_EDGES)
    total = h.sum()
    return (h / total).ravel() if total > 0 else h.ravel()


def distance_matrix(hists: Sequence[np.ndarray]) -> np.ndarray:
    """Pairwise Jensen-Shannon distances (base 2, in [0, 1]) between visitation distributions."""
    n = len(hists)
    d = np.zeros((n, n))
    for i, j in combinations(range(n), 2):
        d[i, j] = d[j, i] = float(jensenshannon(hists[i], hists[j], base=2))
    return d


@dataclass(frozen=True)
class Similarity:
    """Distances within and between groups (modalities) of agents."""

    groups: tuple[str, ...]
    n: tuple[int, ...]  # agents per group
    within: tuple[float, ...]  # mean distance between seeds of each group (the yardstick)
    between: dict[tuple[str, str], float]  # mean distance between agents of two groups
    pooled_within: float  # mean over all same-group pairs
    pooled_between: float  # mean over all different-group pairs
    excess: float  # pooled_between / pooled_within - 1
    p_value: float  # permutation test of pooled_between - pooled_within > 0
    n_resamples: int
    excess_ci: tuple[float, float] = (float("nan"), float("nan"))  # stratified bootstrap 95% interval


def _excess(d: np.ndarray, groups: Sequence[np.ndarray]) -> float:
    """The excess over agents drawn (with repeats) from each group; a pair of one agent with itself is no pair."""
    idx = np.concatenate(groups).astype(np.int64)
    lab = np.concatenate([np.full(len(g), k) for k, g in enumerate(groups)])
    iu = np.triu_indices(idx.size, k=1)
    real = idx[iu[0]] != idx[iu[1]]
    same = (lab[iu[0]] == lab[iu[1]]) & real
    dist = d[idx[iu[0]], idx[iu[1]]]
    pw, pb = dist[same].mean() if same.any() else np.nan, dist[~same & real].mean()
    return float(pb / pw - 1.0) if pw > 0 else float("nan")


def _split_means(d: np.ndarray, labels: np.ndarray) -> tuple[float, float]:
    iu = np.triu_indices(labels.size, k=1)
    same = labels[iu[0]] == labels[iu[1]]
    dist = d[iu]
    within = dist[same].mean() if same.any() else np.nan
    between = dist[~same].mean() if (~same).any() else np.nan
    return float(within), float(between)


def similarity(hists: Mapping[str, Sequence[np.ndarray]], n_resamples: int = 999, seed: int = 0) -> Similarity:
    """Within- and between-group distances of the agents' visitation distributions.

    ``hists`` maps each group to its agents' distributions (from :func:`visitation`); groups
    with fewer than two agents have no within-group yardstick and must be left out by the
    caller. The p-value comes from permuting the group labels over the agents.
    """
    names = tuple(hists)
    flat = [h for g in names for h in hists[g]]
    labels = np.array([k for k, g in enumerate(names) for _ in hists[g]])
    d = distance_matrix(flat)
    within = []
    for k in range(len(names)):
        idx = np.flatnonzero(labels == k)
        sub = d[np.ix_(idx, idx)][np.triu_indices(idx.size, k=1)]
        within.append(float(sub.mean()) if sub.size else float("nan"))
    between = {}
    for (ka, a), (kb, b) in combinations(enumerate(names), 2):
        ia, ib = np.flatnonzero(labels == ka), np.flatnonzero(labels == kb)
        between[(a, b)] = float(d[np.ix_(ia, ib)].mean())
    pw, pb = _split_means(d, labels)
    p = float("nan")
    excess_ci = (float("nan"), float("nan"))
    if len(names) >= 2 and all(len(hists[g]) >= 2 for g in names):
        samples = [np.flatnonzero(labels == k) for k in range(len(names))]

        def statistic(*groups):
            lab = np.empty(labels.size, dtype=np.int64)
            for k, g in enumerate(groups):
                lab[np.asarray(g, dtype=np.int64)] = k
            w, b = _split_means(d, lab)
            return b - w

        res = stats.permutation_test(
            samples,
            statistic,
            permutation_type="independent",
            alternative="greater",
            n_resamples=n_resamples,
            vectorized=False,
            rng=np.random.default_rng(seed),
        )
        p = float(res.pvalue)
        # How sure the excess is: agents resampled within each modality (scipy's bootstrap of
        # several samples resamples each on its own), the distances looked up, not recomputed.
        boot = stats.bootstrap(
            samples,
            lambda *g: _excess(d, g),
            n_resamples=n_resamples,
            method="percentile",
            vectorized=False,
            paired=False,
            rng=np.random.default_rng(seed),
        )
        excess_ci = (float(boot.confidence_interval.low), float(boot.confidence_interval.high))
    excess = pb / pw - 1.0 if pw > 0 else (0.0 if pb == 0 else float("inf"))
    return Similarity(
        groups=names,
        n=tuple(len(hists[g]) for g in names),
        within=tuple(within),
        between=between,
        pooled_within=pw,
        pooled_between=pb,
        excess=float(excess),
        p_value=p,
        n_resamples=n_resamples,
        excess_ci=excess_ci,
    )
