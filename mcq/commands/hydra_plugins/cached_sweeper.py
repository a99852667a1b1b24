"""Hydra's basic sweeper, with each job's config composed from a cache.

Hydra composes every job of a sweep from scratch, twice: when the sweeper checks a batch
(``validate_batch_is_legal``) and when the launcher runs the job. A composition (the defaults
tree, the YAML files, their merges) took about 0.2 CPU s, five times the training of a default
run, and it was most of a sweep's per-job cost. The jobs of a sweep mostly differ in values
(``run.seed=3``), not in config groups, and Hydra itself applies value overrides only after it
has composed the defaults list (``ConfigLoaderImpl._apply_overrides_to_config``). So
:class:`CachedSweepConfigLoader` composes once per distinct set of config-group and ``hydra.``
overrides, through Hydra's own loader, and gives each job a copy with its value overrides
applied by Hydra's own function, in their order: the config Hydra would have composed, with
the same ``hydra.overrides.task`` and ``hydra.job.override_dirname``. The copy is a pickle
round trip of the composition, pickled once: OmegaConf's ``deepcopy`` took 5 ms a job, the
round trip 1.6 ms, with the same nodes, types and flags. (A config holding a structured
config class that Hydra executed outside ``sys.modules``, as in joblib's workers, does not
pickle; it is deep-copied.)

Hydra's batch check (``validate_batch_is_legal``) composes every job of a batch before the
first runs. ``python -m mcq`` has by then validated every job of the sweep further than
composing it (:func:`mcq.config.check.check_jobs`, which records them in
:data:`mcq.config.check.CHECKED_JOBS`), so the check here composes only the jobs it did not
(a sweep above its limit is sampled): the 320-job ``exp1`` paid about 4 s for the second check.

Everything else is the basic sweeper's (``hydra.sweeper.params``, batches, the check), and
the cache serves every launcher that composes in the launching process (basic, joblib,
submitit). No ``from __future__ import annotations``: Hydra executes plugin modules outside
``sys.modules``, where dataclasses cannot resolve string annotations.
"""

import copy
import pickle
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydra._internal.config_loader_impl import ConfigLoaderImpl, get_overrides_dirname
from hydra._internal.core_plugins import basic_sweeper
from hydra.core.config_store import ConfigStore
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import Override
from hydra.plugins.sweeper import Sweeper
from hydra.types import HydraContext, TaskFunction
from omegaconf import DictConfig, OmegaConf, open_dict


class CachedSweepConfigLoader(ConfigLoaderImpl):
    """Hydra's config loader whose sweep configs share one composition per set of group overrides."""

    def __init__(self, config_search_path) -> None:
        super().__init__(config_search_path=config_search_path)
        self._composed: dict[tuple[int, tuple[str, ...]], Callable[[], DictConfig]] = {}
        self._parser = OverridesParser.create()

    def _is_value(self, override: Override) -> bool:
        """Whether Hydra applies ``override`` after composing (its defaults-list rule:
        a dict value, or a key that is no config group), ``hydra.`` keys aside."""
        if override.is_hydra_override():
            return False
        return isinstance(override.value(), dict) or not self.repository.group_exists(override.key_or_group)

    def load_sweep_config(self, master_config: DictConfig, sweep_overrides: list[str]) -> DictConfig:
        parsed = self._parser.parse_overrides(list(sweep_overrides))
        values = [o for o in parsed if self._is_value(o)]
        structure = tuple(o.input_line for o in parsed if not self._is_value(o))
        key = (id(master_config), structure)
        if key not in self._composed:
            self._composed[key] = _copier(super().load_sweep_config(master_config, list(structure)))
        cfg = self._composed[key]()
        ConfigLoaderImpl._apply_overrides_to_config(values, cfg)
        task = [o for o in parsed if not o.is_hydra_override()]
        with open_dict(cfg.hydra):
            cfg.hydra.overrides.task = [o.input_line for o in task]
            dirname = cfg.hydra.job.config.override_dirname
            cfg.hydra.job.override_dirname = get_overrides_dirname(
                overrides=task, kv_sep=dirname.kv_sep, item_sep=dirname.item_sep, exclude_keys=dirname.exclude_keys
            )
        OmegaConf.copy_cache(from_config=master_config, to_config=cfg)
        return cfg


def _copier(cfg: DictConfig) -> Callable[[], DictConfig]:
    """A function returning a fresh copy of ``cfg``."""
    try:
        blob = pickle.dumps(cfg)
    except pickle.PicklingError:
        return lambda: copy.deepcopy(cfg)
    return lambda: pickle.loads(blob)


class CachedSweeper(Sweeper):
    """Hydra's :class:`BasicSweeper`, whose batch check and launcher compose through
    :class:`CachedSweepConfigLoader`.

    It holds a basic sweeper rather than deriving from one: Hydra's plugin scan executes its
    core plugin modules again (a scan runs whenever its plugin registry is built anew), which
    replaces the ``BasicSweeper`` class whose ``__init__`` names itself, so a subclass defined
    before a scan fails to construct after it. The module's current class is used instead.
    """

    def __init__(self, max_batch_size: int | None = None, params: dict[str, str] | None = None) -> None:
        self.basic = basic_sweeper.BasicSweeper(max_batch_size=max_batch_size, params=params)
        self._check_batch = self.basic.validate_batch_is_legal
        self.basic.validate_batch_is_legal = self._unchecked_only

    def _unchecked_only(self, batch: Sequence[Sequence[str]]) -> None:
        """Hydra's batch check, on the jobs mcq's own check has not validated."""
        from mcq.config.check import CHECKED_JOBS

        self._check_batch([job for job in batch if tuple(job) not in CHECKED_JOBS])

    def setup(self, *, hydra_context: HydraContext, task_function: TaskFunction, config: DictConfig) -> None:
        loader = CachedSweepConfigLoader(hydra_context.config_loader.get_search_path())
        context = HydraContext(config_loader=loader, callbacks=hydra_context.callbacks)
        self.basic.setup(hydra_context=context, task_function=task_function, config=config)
        launch, saved = self.basic.launcher.launch, Path(str(config.hydra.sweep.dir)) / "multirun.yaml"

        def launch_checked(*args, **kwargs):
            _mask_file(saved)  # written by the basic sweeper just before its first launch
            try:
                results = launch(*args, **kwargs)
            except Exception as exc:  # the launcher's own work (a job's output folder, its pool)
                _stop(f"the sweep's launcher failed: {type(exc).__name__}: {exc}")
            _stop_at_a_failed_job(results, kwargs.get("initial_job_idx", args[1] if len(args) > 1 else 0))
            return results

        self.basic.launcher.launch = launch_checked

    def sweep(self, arguments: list[str]) -> Any:
        return self.basic.sweep(arguments)


def _stop_at_a_failed_job(results, first: int) -> None:
    """A job that failed by an error (not bad input or a store fault, which stop the sweep in
    their own words) ends the sweep with one line naming the job and the error, exit code 1.

    Hydra's basic sweeper would re-raise the job's error with a traceback instead.
    """
    for i, ret in enumerate(results):
        if ret is not None and ret.status.name == "FAILED":
            exc = ret._return_value  # Hydra's return_value raises it
            _stop(f"job {first + i} ({' '.join(ret.overrides or [])}) failed: {type(exc).__name__}: {exc}")


def _stop(what: str) -> None:
    from mcq.commands.entry import EXIT_FAILED, JobFailure
    from mcq.config.masking import masked

    raise JobFailure(EXIT_FAILED, masked("mcq: error: " + " ".join(what.split())))


def _mask_file(path: Path) -> None:
    """Passwords in the URIs of a file Hydra wrote (the sweep's ``multirun.yaml``) masked."""
    from mcq.config.masking import masked

    if path.exists():
        text = path.read_text()
        if masked(text) != text:
            path.write_text(masked(text))


@dataclass
class CachedSweeperConf:
    _target_: str = "hydra_plugins.mcq_sweeper.cached_sweeper.CachedSweeper"
    max_batch_size: int | None = None
    params: dict[str, str] | None = None


ConfigStore.instance().store(group="hydra/sweeper", name="cached", node=CachedSweeperConf, provider="mcq")
