"""Optuna samplers by name, seeded, with the definition's keyword options.

GP and CMA-ES are offered where Optuna has them; they need packages mcq does not depend on
(torch, cmaes), so asking for one without its package fails before any trial starts.
"""

from __future__ import annotations

import importlib.util
import inspect
import warnings

import numpy as np

from mcq.settings import ConfigError

__all__ = ["SAMPLERS", "build_sampler", "check_sampler", "worker_seed"]

SAMPLERS = {
    "tpe": ("TPESampler", None),
    "random": ("RandomSampler", None),
    "grid": ("GridSampler", None),
    "qmc": ("QMCSampler", None),
    "gp": ("GPSampler", "torch"),
    "cmaes": ("CmaEsSampler", "cmaes"),
}


def worker_seed(defn, worker: int, trials_before: int) -> int:
    """The sampler seed of one worker process.

    Two workers with one seed would propose the same startup trials, and a resumed sampler
    re-seeded like the first run would repeat its random trials; mixing in the worker index
    and the study's trial count avoids both, and one worker on a fresh study is reproducible.
    The grid sampler is the exception: its seed shuffles the grid, and trial number i runs
    grid point i, so every worker must shuffle it alike or they run points twice.
    """
    seed = defn.sampler.seed
    if defn.sampler.name == "grid":
        return seed
    return int(np.random.SeedSequence([seed, worker, trials_before]).generate_state(1)[0])


def build_sampler(defn, seed: int | None = None):
    import optuna
    from optuna.exceptions import ExperimentalWarning

    spec = defn.sampler
    cls = getattr(optuna.samplers, SAMPLERS[spec.name][0])
    seed = spec.seed if seed is None else seed
    kwargs = spec.kwargs
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ExperimentalWarning)
        if spec.name == "grid":
            return cls(defn.space.grid(), seed=seed, **kwargs)
        return cls(seed=seed, **kwargs)


def check_sampler(defn) -> None:
    """Build the sampler once so that a bad name, option or missing package fails in one line."""
    spec = defn.sampler
    cls_name, needs = SAMPLERS[spec.name]
    if needs and importlib.util.find_spec(needs) is None:
        raise ConfigError(
            "study.sampler.name",
            spec.name,
            f"needs the package {needs} (pip install {needs}); "
            f"allowed without it: {', '.join(n for n, (_, p) in SAMPLERS.items() if p is None)}",
        )
    import optuna

    for name, opts in spec.declared_options().items():
        cls = getattr(optuna.samplers, SAMPLERS[name][0])
        allowed = [p for p in inspect.signature(cls).parameters if p not in ("self", "seed", "search_space")]
        for k, v in opts.items():
            if k not in allowed:
                raise ConfigError(
                    f"study.sampler.options.{name}.{k}",
                    v,
                    f"unknown option of {cls.__name__}; allowed: {', '.join(allowed) or 'none'}",
                )
    cls_name = SAMPLERS[spec.name][0]
    try:
        build_sampler(defn)
    except (TypeError, ValueError) as exc:
        raise ConfigError(
            f"study.sampler.options.{spec.name}", dict(spec.options), f"{cls_name} refused them: {exc}"
        ) from None
