"""``python -m mcq.study study=<name> modality=<fm> [overrides]``: run, resume or compare studies.

Hydra composes ``conf/study_config.yaml``: the run's own config groups (so ``modality=fm3``,
``agent.gamma=0.99`` or ``run.max_episodes=2000`` mean what they mean for ``python -m mcq``)
plus a study definition from ``studies/`` under ``study``. Hydra's compose API is used, not
``@hydra.main``: a study is one long job that needs no output folder.

This module is only the command line: everything is checked before anything is created, bad
input prints one line naming the key, the value and what is allowed. Exit codes: 0 done,
1 the storage is down or the study fell short of ``n_trials``, 2 bad input, 130 interrupted
(finished trials kept; re-run the same command to resume).
"""

from __future__ import annotations

import sys

from mcq.cli import CONF_DIR, EXIT_BAD_INPUT
from mcq.settings import ConfigError

__all__ = ["main", "parse_config", "compose_study"]

CONFIG_NAME = "study_config"
EXIT_STORAGE_DOWN = 1
EXIT_INTERRUPTED = 130

USAGE = """usage: python -m mcq.study [study=<name>] [modality=<fm>] [key=value ...]

Runs (or resumes) the Optuna study <name> (a file in studies/) for one modality, then prints
its best parameters next to the paper's. Any run-config key can be overridden; study.<key>
overrides the definition (study.n_trials=200, study.space.agent.alpha.high=0.5,
study.sampler._target_=random) and the options: study.workers=N,
study.storage=<SQLAlchemy URL>, study.name=<name>, study.evaluate_baseline=false,
study.compare=[fm0,fm1,...] (compare those modalities' studies of this definition instead).

studies: {studies}
"""


def parse_config(cfg: dict):
    """Split and validate a composed study config: (run config, raw study, definition, options, settings)."""
    from mcq.settings import settings_from_dict
    from mcq.study.definition import DEFINITION_KEYS, parse_definition
    from mcq.study.options import OPTION_KEYS, parse_options
    from mcq.study.storage import resolve_url

    cfg = dict(cfg)
    raw = cfg.pop("study", None) or {}
    allowed = DEFINITION_KEYS + OPTION_KEYS
    for k in raw:
        if k not in allowed:
            raise ConfigError(f"study.{k}", raw[k], f"unknown key; allowed keys in 'study': {', '.join(allowed)}")
    settings = settings_from_dict(cfg)
    options = parse_options(raw)
    defn = parse_definition(raw, cfg)
    resolve_url(options.storage)
    return cfg, raw, defn, options, settings


def _chosen_study(overrides: list[str]) -> str:
    """The study a command line selects (``study=<name>``, else the config's default)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf import OmegaConf

    try:
        parsed = OverridesParser.create().parse_overrides(overrides)
    except Exception:
        parsed = []  # check_overrides reports syntax errors in its own words
    for o, text in zip(parsed, overrides):
        if o.is_sweep_override():
            raise ConfigError(
                o.get_key_element(),
                text.split("=", 1)[-1],
                "a study command runs one study; allowed: one value (loop over modalities in the shell)",
            )
        if o.key_or_group == "study" and isinstance(o.value(), str):
            return o.value()
    defaults = OmegaConf.to_container(OmegaConf.load(CONF_DIR / f"{CONFIG_NAME}.yaml").defaults)
    return next(d["study"] for d in defaults if isinstance(d, dict) and "study" in d)


def compose_study(overrides: list[str]) -> dict:
    """The composed config of a study command line (checked: raises :class:`ConfigError`)."""
    from mcq.config_check import check_overrides, compose_config
    from mcq.study.catalog import check_study_file, register_studies

    broken = register_studies()
    overrides = [o for o in overrides if not o.startswith("hydra.")]
    check_study_file(_chosen_study(overrides), broken)
    check_overrides(CONF_DIR, CONFIG_NAME, overrides, parse_config)
    return compose_config(CONF_DIR, CONFIG_NAME, overrides)


def _help() -> str:
    from mcq.study.catalog import register_studies, study_names

    broken = register_studies()
    names = [f"{n} (broken: {broken[n]})" if n in broken else n for n in study_names()]
    return USAGE.format(studies=", ".join(names))


def main(argv: list[str] | None = None) -> int:
    from mcq.study.storage import StorageDown

    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in argv):
        print(_help())
        return 0
    bad = next((a for a in argv if a.startswith("-")), None)
    if bad:
        print(
            f"mcq.study: error: {bad} is not allowed; allowed: key=value overrides only (see --help)", file=sys.stderr
        )
        return EXIT_BAD_INPUT
    try:
        run_cfg, raw, defn, options, settings = parse_config(compose_study(argv))
        if options.compare:
            from mcq.study.comparison import compare_studies

            compare_studies(defn, options, settings)
            return 0
        from mcq.study.runner import run_study

        return run_study(run_cfg, raw, defn, options, settings)
    except ConfigError as exc:
        print(f"mcq.study: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except StorageDown as exc:
        print(f"mcq.study: error: {exc}", file=sys.stderr)
        return EXIT_STORAGE_DOWN
    except KeyboardInterrupt:
        print("mcq.study: interrupted; finished trials are kept: re-run the same command to resume", file=sys.stderr)
        return EXIT_INTERRUPTED
