"""Optuna pruners by name. A trial's steps are its seeds, so a pruner stops a poor trial
after its first seeds instead of training all of them."""

from __future__ import annotations

import inspect

from mcq.settings import ConfigError

__all__ = ["PRUNERS", "build_pruner", "check_pruner"]

PRUNERS = {
    "median": "MedianPruner",
    "percentile": "PercentilePruner",
    "successive_halving": "SuccessiveHalvingPruner",
    "hyperband": "HyperbandPruner",
    "none": "NopPruner",
}


def build_pruner(defn):
    import optuna

    spec = defn.pruner
    kwargs = spec.kwargs
    if spec.name == "hyperband":
        kwargs.setdefault("max_resource", len(defn.seeds))
    return getattr(optuna.pruners, PRUNERS[spec.name])(**kwargs)


def check_pruner(defn) -> None:
    import optuna

    spec = defn.pruner
    for name, opts in spec.declared_options().items():
        cls = getattr(optuna.pruners, PRUNERS[name])
        allowed = [p for p in inspect.signature(cls).parameters if p != "self"]
        for k, v in opts.items():
            if k not in allowed:
                raise ConfigError(
                    f"study.pruner.options.{name}.{k}",
                    v,
                    f"unknown option of {cls.__name__}; allowed: {', '.join(allowed) or 'none'}",
                )
    cls_name = PRUNERS[spec.name]
    try:
        build_pruner(defn)
    except (TypeError, ValueError) as exc:
        raise ConfigError(
            f"study.pruner.options.{spec.name}", dict(spec.options), f"{cls_name} refused them: {exc}"
        ) from None
