"""A study's sampler and pruner: any Optuna class, built by Hydra from ``_target_`` and keyword arguments.

``sampler: {_target_: tpe, seed: 0, multivariate: true}`` or
``pruner: {_target_: optuna.pruners.WilcoxonPruner, p_threshold: 0.1}``: the short names
below stand for Optuna's common classes, any other ``_target_`` is a dotted class path, and
the other keys go to its constructor (``hydra.utils.instantiate``), so mcq keeps no registry
of what each class accepts. Two things are filled in from the study: the grid sampler's
search space, and the hyperband pruner's ``max_resource`` (the number of seeds). A sampler's
``seed`` is the study's base seed; every worker process derives its own from it
(:func:`mcq.study.worker.process_seed`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mcq.settings import ConfigError

__all__ = ["SAMPLERS", "PRUNERS", "Algorithm", "parse_algorithm"]

SAMPLERS = {
    "tpe": "optuna.samplers.TPESampler",
    "random": "optuna.samplers.RandomSampler",
    "grid": "optuna.samplers.GridSampler",
    "qmc": "optuna.samplers.QMCSampler",
    "gp": "optuna.samplers.GPSampler",
    "cmaes": "optuna.samplers.CmaEsSampler",
}
PRUNERS = {
    "median": "optuna.pruners.MedianPruner",
    "percentile": "optuna.pruners.PercentilePruner",
    "successive_halving": "optuna.pruners.SuccessiveHalvingPruner",
    "hyperband": "optuna.pruners.HyperbandPruner",
    "wilcoxon": "optuna.pruners.WilcoxonPruner",
    "none": "optuna.pruners.NopPruner",
}


@dataclass(frozen=True)
class Algorithm:
    """A sampler or pruner as configured: picklable, built anew in every worker process."""

    key: str
    """``study.sampler`` or ``study.pruner`` (for messages)."""
    target: str
    """The dotted class path."""
    kwargs: tuple[tuple[str, Any], ...]

    @property
    def seed(self) -> int:
        return int(dict(self.kwargs).get("seed") or 0)

    @property
    def cls(self) -> type:
        return self._partial().func

    @property
    def name(self) -> str:
        return self.cls.__name__

    def is_a(self, class_name: str) -> bool:
        return any(c.__name__ == class_name for c in self.cls.__mro__)

    def _partial(self):
        from hydra.errors import InstantiationException
        from hydra.utils import instantiate

        try:
            return instantiate({"_target_": self.target, "_partial_": True, **dict(self.kwargs)})
        except InstantiationException:
            short = SAMPLERS if self.key.endswith("sampler") else PRUNERS
            raise ConfigError(
                f"{self.key}._target_", self.target, f"not an importable class; short names: {', '.join(short)}"
            ) from None

    def build(self, **study_given):
        """The Optuna object; ``study_given`` (seed, search_space, ...) overrides the configured keywords."""
        partial = self._partial()
        try:
            return partial(**study_given)
        except (TypeError, ValueError, ImportError) as exc:
            raise ConfigError(self.key, dict(self.kwargs), f"{self.name} refused them: {exc}") from None


def parse_algorithm(key: str, raw: Any, default: str) -> Algorithm:
    """The section ``key`` (``study.sampler``/``study.pruner``) with its short name resolved."""
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ConfigError(key, raw, "allowed: a mapping {_target_: <short name or class path>, <keyword>: ...}")
    raw = dict(raw)
    target = raw.pop("_target_", default)
    short = SAMPLERS if key.endswith("sampler") else PRUNERS
    if not isinstance(target, str) or not target:
        raise ConfigError(f"{key}._target_", target, f"allowed: {', '.join(short)} or a dotted class path")
    return Algorithm(key, short.get(target, target), tuple(sorted(raw.items())))
