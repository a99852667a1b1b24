"""``python -m mcq.study study=<name> modality=<fm> [overrides]``: run, resume or compare studies.

A Hydra app on the shared entry path (:mod:`mcq.entry`), like ``python -m mcq``: Hydra
composes ``conf/study_config.yaml``, the run's own config groups (so ``modality=fm3``,
``agent.gamma=0.99`` or ``run.max_episodes=2000`` mean what they mean for ``python -m mcq``)
plus a study definition from ``studies/`` under ``study`` (:mod:`mcq.study.catalog`). A
study is one long job in the launch folder; ``--help`` is the config's help template.

Everything is checked before anything is created; bad input prints one line naming the
key, the value and what is allowed. Exit codes: 0 done, 1 the storage is down or the study
fell short of ``n_trials``, 2 bad input, 130 Ctrl-C and 143 SIGTERM (finished trials kept;
re-run the same command to resume).
"""

from __future__ import annotations

import sys
from typing import Any, NamedTuple

from mcq.entry import App, fail, run
from mcq.settings import ConfigError, Settings

__all__ = ["APP", "StudyCommand", "main", "validate"]

EXIT_STORAGE_DOWN = 1


class StudyCommand(NamedTuple):
    """A composed study command line, checked."""

    run_cfg: dict
    """The run config every trial starts from."""
    raw: dict
    """The ``study`` section as composed (what the parent run logs and the fingerprint hashes)."""
    defn: Any
    """The :class:`~mcq.study.definition.StudyDefinition`: what is measured."""
    options: Any
    """The :class:`~mcq.study.options.StudyOptions`: how this invocation runs it."""
    settings: Settings


def validate(cfg) -> StudyCommand:
    """A composed config (DictConfig or plain dict) as a :class:`StudyCommand`; raises :class:`ConfigError`."""
    from omegaconf import DictConfig, OmegaConf

    from mcq.settings import settings_from_dict
    from mcq.study.catalog import check_study_file
    from mcq.study.definition import DEFINITION_KEYS, parse_definition
    from mcq.study.options import OPTION_KEYS, parse_options
    from mcq.study.storage import experimental_once, resolve_url

    experimental_once()  # before the sampler and pruner are built
    if isinstance(cfg, DictConfig):
        cfg = OmegaConf.to_container(cfg, resolve=True, enum_to_str=True)
    cfg = {k: v for k, v in cfg.items() if k != "hydra"}
    raw = cfg.pop("study", None) or {}
    check_study_file(str(raw.get("definition")))
    allowed = DEFINITION_KEYS + OPTION_KEYS
    for k in raw:
        if k not in allowed:
            raise ConfigError(f"study.{k}", raw[k], f"unknown key; allowed keys in 'study': {', '.join(allowed)}")
    settings = settings_from_dict(cfg)
    options = parse_options(raw)
    defn = parse_definition(raw, cfg)
    resolve_url(options.storage)
    return StudyCommand(cfg, raw, defn, options, settings)


def _job(command: StudyCommand) -> int:
    from mcq.study.storage import StorageDown

    try:
        if command.options.compare:
            from mcq.study.comparison import compare_studies

            compare_studies(command.defn, command.options, command.settings)
            return 0
        from mcq.study.runner import run_study

        return run_study(*command)
    except StorageDown as exc:
        return fail(APP.prog, exc, EXIT_STORAGE_DOWN)
    except ConfigError as exc:  # found only once the storage is open (a changed study, no such study)
        return fail(APP.prog, exc)


def _register() -> None:
    from mcq.study.catalog import register_studies

    register_studies()


APP = App(
    prog="mcq.study",
    config_name="study_config",
    validate=validate,
    job=_job,
    register=_register,
    one_job="a study command runs one study (loop over modalities in the shell)",
)


def main(argv: list[str] | None = None) -> int:
    return run(APP, argv)


if __name__ == "__main__":
    sys.exit(main())
