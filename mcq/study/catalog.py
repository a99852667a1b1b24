"""The study definitions in ``studies/``, offered to Hydra as the config group ``study``.

They live beside ``conf/`` rather than in it because a definition is an experiment, not a
building block of a run; registering each file in Hydra's ConfigStore lets
``python -m mcq.study study=<name>`` select one and ``study.<key>=...`` override any of its
keys like any other config value. The file's name is recorded as ``study.definition``.
A file that does not parse is left out and remembered with its error, so that only the
study it defines fails (naming the file and line) while the others and ``--help`` still work.
"""

from __future__ import annotations

from pathlib import Path

from mcq.cli import CONF_DIR
from mcq.settings import ConfigError

__all__ = ["STUDIES_DIR", "study_names", "register_studies", "check_study_file"]

STUDIES_DIR = CONF_DIR.parent / "studies"


def study_names(folder: Path | None = None) -> list[str]:
    return sorted(p.stem for p in (folder or STUDIES_DIR).glob("*.yaml"))


def _load(path: Path):
    """The file as an OmegaConf mapping, or the one-line reason it is not one."""
    import yaml
    from omegaconf import DictConfig, OmegaConf

    try:
        node = OmegaConf.load(path)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{path}:{mark.line + 1}" if mark is not None else str(path)
        return f"{where}: {getattr(exc, 'problem', None) or 'not valid YAML'}"
    except Exception as exc:  # OmegaConf's own refusals (e.g. an interpolation it cannot parse)
        return f"{path}: {str(exc).splitlines()[0]}"
    return node if isinstance(node, DictConfig) else f"{path}:1: a study file is a mapping of keys"


def register_studies(folder: Path | None = None) -> dict[str, str]:
    """Store every parseable ``<folder>/<name>.yaml`` as ``study/<name>``; returns {name: error} of the others."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    broken = {}
    folder = folder or STUDIES_DIR
    for name in study_names(folder):
        node = _load(folder / f"{name}.yaml")
        if isinstance(node, str):
            broken[name] = node
            continue
        node["definition"] = name
        cs.store(group="study", name=name, node=node)
    return broken


def check_study_file(name: str, broken: dict[str, str]) -> None:
    """Raise the one-line error of the chosen study when its file is broken."""
    if name in broken:
        raise ConfigError("study", name, f"its file does not parse: {broken[name]}")
