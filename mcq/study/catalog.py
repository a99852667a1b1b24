"""The study definitions in ``studies/``, offered to Hydra as the config group ``study``.

They live beside ``conf/`` rather than in it because a definition is an experiment, not a
building block of a run; registering each file in Hydra's ConfigStore lets
``python -m mcq.study study=<name>`` select one and ``study.<key>=...`` override any of its
keys like any other config value. The file's name is recorded as ``study.definition``.
"""

from __future__ import annotations

from pathlib import Path

from mcq.cli import CONF_DIR

__all__ = ["STUDIES_DIR", "study_names", "register_studies"]

STUDIES_DIR = CONF_DIR.parent / "studies"


def study_names(folder: Path = STUDIES_DIR) -> list[str]:
    return sorted(p.stem for p in folder.glob("*.yaml"))


def register_studies(folder: Path = STUDIES_DIR) -> list[str]:
    """Store every ``<folder>/<name>.yaml`` as ``study/<name>`` (again on every call: files may change)."""
    from hydra.core.config_store import ConfigStore
    from omegaconf import OmegaConf

    cs = ConfigStore.instance()
    names = study_names(folder)
    for name in names:
        node = OmegaConf.load(folder / f"{name}.yaml")
        node["definition"] = name
        cs.store(group="study", name=name, node=node)
    return names
