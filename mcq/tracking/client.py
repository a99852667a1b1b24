"""One ``MlflowClient`` per tracking URI per process, and safe to inherit through a fork.

Every ``MlflowClient(...)`` resolves its URI and builds its tracking, tracing and registry
clients anew (about 25 ms each on the 2-core development machine, most of it in
MLflow's store registry), and a sweep's jobs, a study's trials or a worker's runs all log
to the same store from one process. The client keeps no per-run state (mcq never uses
MLflow's global active run), so one is safely shared by every run of a process.

A process forked after the client was made (the forked launcher's workers) inherits it, with
the database connections its SQLAlchemy engines hold. SQLAlchemy's rule for a fork is that
the child drops the inherited pool without closing the parent's connections
(``Engine.dispose(close=False)``) and opens its own; :func:`mlflow_client` registers that
for every engine of MLflow's SQL stores, which keep one engine per database URI.

A process closes its connections when it ends (:func:`close_connections`, called by
:func:`mcq.tracking.store.release`): a SQLite store is in WAL mode while mcq writes to it, and only
the last connection's close folds the ``-wal`` file back into the database. mcq's processes
end without the interpreter's clean-up (a forked child by ``os._exit``; any process leaves
its connections to a garbage collector whose last collection it spares, :func:`mcq.commands.entry.run`).
"""

from __future__ import annotations

import functools
import os
import sys

__all__ = ["mlflow_client", "close_connections"]

_SQL_STORES = (
    ("mlflow.store.tracking.sqlalchemy_store", "SqlAlchemyStore"),
    ("mlflow.store.model_registry.sqlalchemy_store", "SqlAlchemyStore"),
    ("mlflow.store.jobs.sqlalchemy_store", "SqlAlchemyJobStore"),
)


@functools.cache
def mlflow_client(uri: str):
    """The process's client for ``uri`` (imports MLflow on the first call)."""
    from mlflow.tracking import MlflowClient

    _register_fork_hook()
    return MlflowClient(tracking_uri=uri)


@functools.cache
def _register_fork_hook() -> None:
    if hasattr(os, "register_at_fork"):
        os.register_at_fork(after_in_child=_drop_inherited_connections)


def _engines() -> list:
    engines = []
    for module, name in _SQL_STORES:
        store = getattr(sys.modules.get(module), name, None)
        engines += list(getattr(store, "_engine_map", {}).values())
    return engines


def _drop_inherited_connections() -> None:
    """In a forked child: new connections for every inherited engine, the parent's left open.

    A child that multiprocessing started (the forked launcher's workers) closes its own when
    it ends: multiprocessing runs the finalizers a child registered, not its exit handlers.
    """
    for engine in _engines():
        engine.dispose(close=False)
    from multiprocessing.util import Finalize

    from mcq.tracking.store import release

    Finalize(None, release, exitpriority=0)


def close_connections() -> None:
    """Close this process's connections to MLflow's SQL stores (idle ones; the process is ending)."""
    for engine in _engines():
        try:
            engine.dispose()
        except Exception:  # a store that failed: its connections are gone with the process
            pass
