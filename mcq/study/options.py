"""How one invocation of a study runs: where it is stored, by how many workers, what it compares.

None of these change what a trial measures, so a study can be resumed with other options
(more workers, another machine) and stay one study. Their defaults live in
``conf/study_config.yaml`` only.
"""

from __future__ import annotations

from dataclasses import dataclass

from mcq.study.typed import build, rule

__all__ = ["OPTION_KEYS", "StudyOptions", "parse_options"]


@dataclass(frozen=True)
class StudyOptions:
    name: str | None = rule("a non-empty name, or null for <definition>-<modality>", lambda v: bool(v.strip()))
    storage: str | None = rule("a SQLAlchemy URL, or null for the embedded SQLite file", lambda v: bool(v))
    workers: int = rule("an integer >= 1 (worker processes on this machine)", lambda v: v >= 1)
    heartbeat_seconds: int = rule("an integer >= 1", lambda v: v >= 1)
    """A running trial records a heartbeat this often (Optuna's ``heartbeat_interval``)."""
    grace_seconds: int = rule("an integer >= 2", lambda v: v >= 2)
    """A running trial silent this long is failed and re-run (Optuna's ``grace_period``)."""
    evaluate_baseline: bool = rule("true, false")
    compare: tuple[str, ...] = rule("modality labels, each once: [fm0,fm1]", lambda v: len(set(v)) == len(v))


OPTION_KEYS = tuple(StudyOptions.__dataclass_fields__)


def parse_options(raw: dict) -> StudyOptions:
    options = build(StudyOptions, {k: raw[k] for k in OPTION_KEYS if k in raw}, "study")
    if options.grace_seconds <= options.heartbeat_seconds:
        from mcq.settings import ConfigError

        raise ConfigError(
            "study.grace_seconds",
            options.grace_seconds,
            f"allowed: more than study.heartbeat_seconds={options.heartbeat_seconds}",
        )
    return options
