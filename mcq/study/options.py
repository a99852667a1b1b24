"""How one invocation of a study runs: where it is stored, by how many workers, what it prints.

None of these change what a trial measures, so a study can be resumed with other options
(more workers, another machine, a larger ``n_trials`` in the definition) and stay one study.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mcq.settings import ConfigError

__all__ = ["OPTION_KEYS", "StudyOptions", "parse_options"]

OPTION_KEYS = ("name", "storage", "workers", "heartbeat_seconds", "grace_seconds", "evaluate_baseline", "compare")


@dataclass(frozen=True)
class StudyOptions:
    name: str | None = None
    """Optuna study name; None derives ``<definition>-<modality>``."""
    storage: str | None = None
    """SQLAlchemy URL of the Optuna storage; None is the embedded SQLite file
    ``studies/storage/optuna.db`` in the launch folder."""
    workers: int = 1
    """Worker processes on this machine, all on the same storage."""
    heartbeat_seconds: int = 5
    """How often a running trial records that its worker is alive."""
    grace_seconds: int = 30
    """A running trial whose last heartbeat is older than this is marked failed."""
    evaluate_baseline: bool = True
    """Evaluate the paper's fixed parameters on the study's seeds for the final table."""
    compare: tuple[str, ...] = ()
    """Modalities whose studies (of this definition) to compare instead of optimising."""


def _int(key: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(key, value, f"allowed: an integer >= {minimum}")
    return value


def parse_options(raw: dict) -> StudyOptions:
    name = raw.get("name")
    if name is not None and (not isinstance(name, str) or not name.strip()):
        raise ConfigError("study.name", name, "allowed: a non-empty name, or null to derive it")
    storage = raw.get("storage")
    if storage is not None and (not isinstance(storage, str) or not storage):
        raise ConfigError("study.storage", storage, "allowed: a SQLAlchemy URL, or null for the embedded SQLite file")
    heartbeat = _int("study.heartbeat_seconds", raw.get("heartbeat_seconds", 5), 1)
    grace = _int("study.grace_seconds", raw.get("grace_seconds", 30), 1)
    if grace <= heartbeat:
        raise ConfigError("study.grace_seconds", grace, f"allowed: more than study.heartbeat_seconds={heartbeat}")
    baseline = raw.get("evaluate_baseline", True)
    if not isinstance(baseline, bool):
        raise ConfigError("study.evaluate_baseline", baseline, "allowed: true, false")
    compare = raw.get("compare") or []
    if isinstance(compare, str):
        compare = [compare]
    if not isinstance(compare, list) or not all(isinstance(m, str) and m for m in compare):
        raise ConfigError("study.compare", compare, "allowed: a list of modality labels, e.g. [fm0,fm1,fm2,fm3,fm4]")
    if len(set(compare)) != len(compare):
        raise ConfigError("study.compare", compare, "allowed: each modality once")
    return StudyOptions(
        name=name,
        storage=storage,
        workers=_int("study.workers", raw.get("workers", 1), 1),
        heartbeat_seconds=heartbeat,
        grace_seconds=grace,
        evaluate_baseline=baseline,
        compare=tuple(compare),
    )
