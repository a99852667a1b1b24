"""Shared fixtures: a real MLflow store in a temporary folder, and Hydra composition."""

from __future__ import annotations

import fcntl
import shutil

import pytest

from mcq.cli import CONF_DIR
from mcq.config_check import compose_config


@pytest.fixture(scope="session")
def mlflow_template(tmp_path_factory, worker_id):
    """A whole SQLite MLflow store, created once per test session (creating one costs 2-6 CPU s of
    MLflow's schema migrations): copy it into a test's folder rather than create another.

    Under pytest-xdist the workers share one: the first builds it in the session's common base
    folder under an exclusive ``flock`` (``fcntl``, as pytest-xdist's docs do with the filelock
    package, which mcq does not install); the others wait for it and reuse it.
    """
    from mcq.store import open_store

    if worker_id == "master":  # not distributed
        folder = tmp_path_factory.mktemp("mlflow-template")
    else:
        folder = tmp_path_factory.getbasetemp().parent / "mlflow-template"
        folder.mkdir(exist_ok=True)
    db = folder / "mlflow.db"
    with open(folder / "template.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not db.exists():  # mcq's creation moves a whole store into place, or none
            open_store(f"sqlite:///{db}", echo=lambda _: None)
    return db


@pytest.fixture
def mlflow_uri(tmp_path, mlflow_template):
    """A fresh, empty SQLite MLflow store (a copy of the template); its artifacts land beside it
    (tmp_path/mlruns)."""
    shutil.copyfile(mlflow_template, tmp_path / "mlflow.db")
    return f"sqlite:///{tmp_path / 'mlflow.db'}"


@pytest.fixture
def compose():
    """Compose the real config with overrides, as ``python -m mcq`` would."""

    def _compose(*overrides: str) -> dict:
        return compose_config(CONF_DIR, "config", list(overrides))

    return _compose
