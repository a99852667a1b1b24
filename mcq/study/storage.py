"""The Optuna storage a study lives in: an embedded SQLite file by default, any SQLAlchemy URL.

Always Optuna's RDB storage, because only it has a heartbeat: a trial whose worker was killed
stops sending one, and the next worker (or the next invocation) marks it failed instead of
leaving it RUNNING forever. SQLite runs in WAL mode with ``synchronous=NORMAL`` so that several
worker processes on one machine can write without blocking readers, and a commit costs no
fsync (a crash may lose the last commits, never corrupt the file); that brings a trial's
storage traffic from ~100 ms down to ~20 ms. PostgreSQL (``postgresql://user@host/db``) is
the storage for several machines.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

from mcq.settings import ConfigError

__all__ = ["DEFAULT_STORAGE", "resolve_url", "open_storage", "shown_url", "sqlite_path"]

DEFAULT_STORAGE = "sqlite:///studies/storage/optuna.db"
"""Relative to the launch folder, like MLflow's default ``sqlite:///mlflow.db``."""

SUPPORTED = ("sqlite", "postgresql", "mysql")


def resolve_url(storage: str | None) -> str:
    """The storage URL, checked (raises :class:`ConfigError` for a URL that cannot work)."""
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError

    url = storage or DEFAULT_STORAGE
    try:
        parsed = make_url(url)
    except ArgumentError:
        raise ConfigError(
            "study.storage", url, f"not a SQLAlchemy URL; allowed: {', '.join(s + '://...' for s in SUPPORTED)}"
        ) from None
    backend = parsed.get_backend_name()
    if backend not in SUPPORTED:
        raise ConfigError("study.storage", shown_url(url), f"allowed backends: {', '.join(SUPPORTED)}")
    if backend == "sqlite" and (not parsed.database or parsed.database == ":memory:"):
        raise ConfigError(
            "study.storage", url, "an in-memory SQLite cannot be shared or resumed; allowed: sqlite:///<file>"
        )
    return url


def sqlite_path(url: str) -> Path | None:
    from sqlalchemy.engine import make_url

    parsed = make_url(url)
    return Path(parsed.database) if parsed.get_backend_name() == "sqlite" else None


def shown_url(url: str) -> str:
    """The URL with any password masked, for logs and MLflow."""
    from sqlalchemy.engine import make_url

    try:
        return make_url(url).render_as_string(hide_password=True)
    except Exception:
        return url


def open_storage(url: str, heartbeat_seconds: int, grace_seconds: int):
    """An :class:`optuna.storages.RDBStorage` with the heartbeat on (creates a SQLite file's folder)."""
    import optuna
    from optuna.exceptions import ExperimentalWarning

    path = sqlite_path(url)
    engine_kwargs = {}
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        # Several processes write; wait for a lock instead of failing after sqlite's default 5 s.
        engine_kwargs = {"connect_args": {"timeout": 60}}
    from sqlalchemy.exc import DBAPIError

    for attempt in range(6):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ExperimentalWarning)
                storage = optuna.storages.RDBStorage(
                    url, engine_kwargs=engine_kwargs, heartbeat_interval=heartbeat_seconds, grace_period=grace_seconds
                )
            break
        except DBAPIError:
            # Two commands (machines) that open a new, empty database at once both create
            # Optuna's tables; the loser's CREATE fails. The tables exist then: try again.
            if attempt == 5:
                raise
            time.sleep(0.3 * (attempt + 1))
    if path is not None:
        from sqlalchemy import event

        @event.listens_for(storage.engine, "connect")
        def _pragmas(dbapi_conn, _record):  # every new connection of this process
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA synchronous=NORMAL")
            cur.close()

        storage.engine.dispose()  # connections opened while creating the schema lack the pragmas
    return storage
