"""From a composed config to checked :class:`~mcq.core.settings.Settings`, through Hydra and OmegaConf.

The schema's dataclasses are registered in Hydra's ConfigStore (:func:`register_configs`), so
Hydra rejects unknown keys and mistyped values itself; the resolved config becomes
:class:`Settings` through ``OmegaConf.to_object``, which runs each section's ``__post_init__``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Optional

from mcq.core.channels import MODALITIES, PRESETS_WITH_BOUNDS
from mcq.core.settings import ConfigError, Settings

__all__ = ["CONF_DIR", "SCHEMA_GROUP", "register_configs", "settings_from_config", "settings_from_dict", "section_from"]

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"
"""The Hydra config folder at the top of the checkout (mcq is installed editable)."""

SCHEMA_GROUP = "schema"
"""Hydra's config group of the schemas: ``conf/config.yaml`` chooses ``schema: run`` first,
and the study command's root overrides it with ``schema: study``."""


@dataclass
class _WithStudy(Settings):
    """The study command's root: a run's settings plus its ``study`` section (checked by mcq.study)."""

    study: Any = None


def register_configs() -> None:
    """Register the schemas in Hydra's ConfigStore (idempotent), before Hydra composes."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    cs.store(group=SCHEMA_GROUP, name="run", node=Settings, package="_global_")
    # The modality group's options are the presets themselves, so they have one home.
    for name, channels in MODALITIES.items():
        cs.store(group="modality", name=name, node={"name": name, "channels": list(channels)})
    for name, (channels, bounds) in PRESETS_WITH_BOUNDS.items():
        cs.store(group="modality", name=name, node={"name": name, "channels": list(channels), "bounds": bounds})
    cs.store(group=SCHEMA_GROUP, name="study", node=_WithStudy, package="_global_")
    # mcq's Hydra plugins (mcq/commands/hydra_plugins), chosen in conf/config.yaml; the
    # commands register their classes with Hydra before it instantiates them (mcq.commands.entry)
    cs.store(group="hydra/sweeper", name="cached", node=CachedSweeperConf, provider="mcq")
    cs.store(group="hydra/launcher", name="forked", node=ForkedLauncherConf, provider="mcq")


@dataclass
class CachedSweeperConf:
    """Hydra's basic sweeper, composing from one cache (``hydra/sweeper: cached``)."""

    _target_: str = "hydra_plugins.mcq_sweeper.cached_sweeper.CachedSweeper"
    max_batch_size: Optional[int] = None  # noqa: UP045 -- OmegaConf reads Optional
    params: Optional[dict[str, str]] = None  # noqa: UP045


@dataclass
class ForkedLauncherConf:
    """A sweep's jobs on workers forked from the launching process (``hydra/launcher: forked``)."""

    _target_: str = "hydra_plugins.mcq_sweeper.forked_launcher.ForkedLauncher"
    n_jobs: int = -1
    """Workers; -1 for one per core."""
    warm_up: Optional[str] = "mcq.tracking.tracked_run.warm_up"  # noqa: UP045
    """A function given the first job's task config, run in the launching process before the
    workers fork: what it loads, every worker inherits."""


def settings_from_config(cfg) -> Settings:
    """A composed config (DictConfig or plain dict) as :class:`Settings`, through OmegaConf.

    A config Hydra composed on the schema is already typed (OmegaConf refused unknown keys
    and mistyped values while composing); a plain dict is merged into the schema first.
    ``OmegaConf.to_object`` then builds the dataclasses, running every ``__post_init__``.
    Keys the schema lacks (``+agent.beta=1`` forces one past Hydra's struct check) and
    OmegaConf's errors become a :class:`ConfigError`.
    """
    from omegaconf import DictConfig, OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from mcq.config.errors import from_omegaconf

    try:
        if isinstance(cfg, DictConfig) and issubclass(OmegaConf.get_type(cfg) or dict, Settings):
            typed = cfg
        else:
            plain = cfg if isinstance(cfg, dict) else OmegaConf.to_container(cfg, resolve=True)
            typed = OmegaConf.merge(_schema(Settings), {k: v for k, v in plain.items() if k != "hydra"})
        _refuse_unknown(typed, OmegaConf.get_type(typed), "")
        return OmegaConf.to_object(typed)
    except OmegaConfBaseException as exc:
        raise from_omegaconf(exc, OmegaConf.to_container(cfg) if isinstance(cfg, DictConfig) else cfg) from None


@functools.cache
def _schema(cls: type):
    """A schema as an OmegaConf config, built once (building it costs tens of milliseconds)."""
    from omegaconf import OmegaConf

    return OmegaConf.structured(cls)


def section_from(cls: type, raw: dict, key: str):
    """The section dataclass ``cls`` from the plain mapping ``raw`` found at config key ``key``.

    For a section outside the composed schema (the study's, whose keys Hydra's ``~key`` must
    be able to delete, and its free-form space): OmegaConf checks types, missing and unknown
    keys, then the section's own rules run; every error is one :class:`ConfigError` naming the
    full key (a section without a ``_key`` of its own gets ``key``'s).
    """
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from mcq.config.errors import from_omegaconf

    try:
        return OmegaConf.to_object(OmegaConf.merge(_schema(cls), raw))
    except OmegaConfBaseException as exc:
        raise from_omegaconf(exc, raw, prefix=f"{key}.") from None
    except ConfigError as exc:
        if cls._key:
            raise
        raise ConfigError(f"{key}.{exc.key}", exc.value, exc.allowed) from None


def _refuse_unknown(node, cls, prefix: str) -> None:
    """Raise for a key that is no field of the section's dataclass (checked per section)."""
    from dataclasses import is_dataclass

    from omegaconf import DictConfig

    names = {f.name: f for f in fields(cls)}
    for key in node.keys():
        if key == "hydra" and not prefix:
            continue
        if key not in names:
            from mcq.config.errors import unknown_key

            raise unknown_key(cls, f"{prefix}{key}", node[key])
        sub = node._get_node(key)
        hint = cls.__dataclass_fields__[key].default_factory
        if isinstance(sub, DictConfig) and is_dataclass(hint):
            _refuse_unknown(sub, hint, f"{prefix}{key}.")


def settings_from_dict(cfg: dict) -> Settings:
    """Validate a plain config dict (any subset of the keys; the rest default) as :class:`Settings`."""
    return settings_from_config(cfg)
