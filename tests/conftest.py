"""Shared fixtures: a real MLflow store in a temporary folder, and Hydra composition."""

from __future__ import annotations

import pytest

from mcq.cli import CONF_DIR
from mcq.config_check import compose_config


@pytest.fixture
def mlflow_uri(tmp_path):
    """A fresh SQLite MLflow store; its artifacts land beside it (tmp_path/mlruns)."""
    return f"sqlite:///{tmp_path / 'mlflow.db'}"


@pytest.fixture(scope="session")
def mlflow_template(tmp_path_factory):
    """A whole SQLite MLflow store, created once per session (creating one costs seconds):
    copy it into a test's folder rather than create another."""
    from mcq.store import open_store

    db = tmp_path_factory.mktemp("mlflow-template") / "mlflow.db"
    open_store(f"sqlite:///{db}", echo=lambda _: None)
    return db


@pytest.fixture
def compose():
    """Compose the real config with overrides, as ``python -m mcq`` would."""

    def _compose(*overrides: str) -> dict:
        return compose_config(CONF_DIR, "config", list(overrides))

    return _compose
