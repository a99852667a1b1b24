"""One composition per choice of config groups: the jobs of a sweep, composed as Hydra would.

Hydra composes every job of a sweep from scratch, each time it needs it. A composition (the
defaults tree, the YAML files, their merges) costs about 0.2 CPU s, five times the training
of a default run. A sweep's jobs mostly differ in values (``run.seed=3``), not in config
groups, and Hydra itself applies value overrides only after it has composed the defaults list
(``ConfigLoaderImpl._apply_overrides_to_config``). So :class:`CachedSweepConfigLoader`
composes once per distinct set of config-group and ``hydra.`` overrides, through Hydra's own
loader, and gives each job a copy with its value overrides applied by Hydra's own function, in
their order: the config Hydra would have composed, with the same ``hydra.overrides.task`` and
``hydra.job.override_dirname``. The copy is a pickle round trip of the composition, pickled
once (OmegaConf's ``deepcopy`` costs three times as much, for the same nodes, types and
flags); a config holding a structured config class that Hydra executed outside
``sys.modules``, as in joblib's workers, does not pickle and is deep-copied.

The one mechanism serves the up-front check of every job (:func:`mcq.config.check.check_jobs`)
and the sweeper that launches them (``mcq/commands/hydra_plugins/cached_sweeper.py``). It
subclasses Hydra's loader, a private class: the ``hydra-core`` bound in pyproject.toml pins the
minor version it was checked against.
"""

import copy
import pickle
from collections.abc import Callable

from hydra._internal.config_loader_impl import ConfigLoaderImpl, get_overrides_dirname
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import Override
from omegaconf import DictConfig, OmegaConf, open_dict

__all__ = ["CachedSweepConfigLoader"]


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
