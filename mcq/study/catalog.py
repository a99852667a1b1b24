"""The study definitions in ``studies/``, offered to Hydra as the config group ``study``.

They live beside ``conf/`` rather than in it because a definition is an experiment, not a
building block of a run; registering each file in Hydra's ConfigStore lets
``python -m mcq.study study=<name>`` select one and ``study.<key>=...`` override any of its
keys like any other config value. The file's name is recorded as ``study.definition``.
A file that does not parse is registered empty and remembered with its error, so that only
the study it defines fails (naming the file and line) while the others and ``--help`` (which
marks it broken) still work.
"""

from __future__ import annotations

from pathlib import Path

from mcq.entry import CONF_DIR, OPTION_NOTES
from mcq.settings import ConfigError

__all__ = ["STUDIES_DIR", "BROKEN", "study_names", "register_studies", "check_study_file"]

STUDIES_DIR = CONF_DIR.parent / "studies"
BROKEN: dict[str, str] = {}
"""{name: the one-line reason its file does not parse}, as last registered."""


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


def register_studies(folder: Path | None = None) -> None:
    """Store every ``<folder>/<name>.yaml`` as ``study/<name>``; a broken one empty, its error in :data:`BROKEN`."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    cs.repo.pop("study", None)  # a file removed since the last registration is no study any more
    BROKEN.clear()
    folder = folder or STUDIES_DIR
    for name in study_names(folder):
        node = _load(folder / f"{name}.yaml")
        if isinstance(node, str):
            BROKEN[name], node = node, {}
        node["definition"] = name
        cs.store(group="study", name=name, node=node)
    OPTION_NOTES["study"] = {name: f"broken: {error}" for name, error in BROKEN.items()}


def check_study_file(name: str) -> None:
    """Raise the one-line error of the chosen study when its file is broken."""
    if name in BROKEN:
        raise ConfigError("study", name, f"its file does not parse: {BROKEN[name]}")
