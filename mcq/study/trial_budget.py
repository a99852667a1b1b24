"""Exactly ``n_trials`` trials per study, however many workers and machines share it.

Optuna's own stop (``MaxTrialsCallback``) is checked after a trial ends, so workers that
finish together each start one more and the study overshoots. Here a worker counts the
study's trials and asks for a new one while holding a lock that every worker of the study
takes: the count includes trials still running, so the total of complete, pruned and failed
trials ends at ``n_trials`` exactly, and a trial number is never handed out twice. The lock is
held for a count and an ``ask`` (milliseconds), never while training.

The lock lives where the storage lives: a file lock beside a SQLite file (one machine), a
PostgreSQL advisory lock or a MySQL named lock on the database server (several machines).
A worker that dies holding it releases it (the kernel drops the file lock, the server the
session's lock).
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import time

from optuna.trial import TrialState

__all__ = ["StudyLock", "COUNTED", "claim_trial", "counted_trials"]

COUNTED = (TrialState.RUNNING, TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL)
"""States that use up the budget. WAITING does not: a waiting trial is popped by ``ask``."""


class StudyLock:
    """A lock shared by every worker of one study on one storage."""

    def __init__(self, url: str, study_name: str):
        from mcq.study.storage import sqlite_path

        self.url = url
        self.study_name = study_name
        self._path = sqlite_path(url)
        self._engine = None
        self._conn = None
        self.wait_seconds = 0.0

    @contextlib.contextmanager
    def hold(self):
        started = time.perf_counter()
        if self._path is not None:
            lock_path = self._path.with_name(self._path.name + f".{_key_text(self.study_name)}.lock")
            fd = os.open(lock_path, os.O_CREAT | os.O_RDWR, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX)
                self.wait_seconds += time.perf_counter() - started
                yield
            finally:
                fcntl.flock(fd, fcntl.LOCK_UN)
                os.close(fd)
            return
        conn = self._connection()
        from sqlalchemy import text

        if conn.dialect.name == "postgresql":
            acquire, release = "SELECT pg_advisory_lock(:k)", "SELECT pg_advisory_unlock(:k)"
            key = _key_int(self.study_name)
        else:  # mysql / mariadb
            acquire, release = "SELECT GET_LOCK(:k, -1)", "SELECT RELEASE_LOCK(:k)"
            key = "mcq-study-" + _key_text(self.study_name)
        conn.execute(text(acquire), {"k": key})
        self.wait_seconds += time.perf_counter() - started
        try:
            yield
        finally:
            conn.execute(text(release), {"k": key})

    def _connection(self):
        if self._conn is None:
            import sqlalchemy

            self._engine = sqlalchemy.create_engine(self.url, poolclass=sqlalchemy.pool.NullPool)
            self._conn = self._engine.connect().execution_options(isolation_level="AUTOCOMMIT")
        return self._conn

    def close(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._engine.dispose()
            self._conn = self._engine = None


def _key_text(name: str) -> str:
    return hashlib.sha256(name.encode()).hexdigest()[:16]


def _key_int(name: str) -> int:
    """A signed 64-bit advisory-lock key for the study."""
    return int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "big", signed=True)


def counted_trials(study) -> int:
    return len(study.get_trials(deepcopy=False, states=COUNTED))


def claim_trial(study, lock: StudyLock, n_trials: int, on_claim=None):
    """A new trial of ``study`` if its budget allows, else None.

    ``on_claim(trial)`` runs inside the lock (the first heartbeat is recorded there, so a worker
    killed right after asking still leaves a trial that can go stale).
    """
    import warnings

    with lock.hold():
        if counted_trials(study) >= n_trials:
            return None
        with warnings.catch_warnings():
            # ask() warns that heartbeats are meant for optimize(); the worker loop records them itself.
            warnings.filterwarnings("ignore", message="Heartbeat of storage is supposed")
            trial = study.ask()
        if on_claim is not None:
            on_claim(trial)
        return trial
