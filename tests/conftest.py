"""Shared fixtures: a real MLflow store in a temporary folder, and Hydra composition."""

from __future__ import annotations

import fcntl
import os
import shutil

import pytest

from mcq.commands.run import CONF_DIR
from mcq.config.check import compose_config

pytest_plugins = ["postgres_support"]  # the postgres_url fixture


@pytest.fixture(scope="session")
def mlflow_template(tmp_path_factory):
    """A whole SQLite MLflow store, created once per test session (creating one costs 2-6 CPU s of
    MLflow's schema migrations): copy it into a test's folder rather than create another.

    Under pytest-xdist the workers share one: the first builds it in the session's common base
    folder under an exclusive ``flock`` (``fcntl``, as pytest-xdist's docs do with the filelock
    package, which mcq does not install); the others wait for it and reuse it.
    """
    from mcq.tracking.store import open_store

    folder = _shared_folder(tmp_path_factory, "mlflow-template")
    db = folder / "mlflow.db"
    with open(folder / "template.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not db.exists():  # mcq's creation moves a whole store into place, or none
            open_store(f"sqlite:///{db}", echo=lambda _: None)
    return db


def _shared_folder(tmp_path_factory, name: str):
    """A folder every xdist worker of this session sees (its own, when not distributed)."""
    if "PYTEST_XDIST_WORKER" not in os.environ:
        return tmp_path_factory.mktemp(name)
    folder = tmp_path_factory.getbasetemp().parent / name
    folder.mkdir(exist_ok=True)
    return folder


@pytest.fixture(scope="session", autouse=True)
def compiled_kernel(tmp_path_factory):
    """numba's cache of the kernel filled before the first test, by one worker.

    A fresh checkout has none, so every process compiles the kernel on its first run (about
    20 CPU s): at the suite's start the two workers and the commands their first tests start
    (study workers too) all compiled it at once. One worker compiles it here under an
    exclusive ``flock``, dense and sparse tables, the greedy evaluation and the gym engine's
    compiled parts; the other waits, then loads it from the cache like every later process.
    """
    from mcq.config.schema import settings_from_dict
    from mcq.engines.training import train

    off = {"tracking": {"enabled": False}}
    configs = (
        {**off, "run": {"max_episodes": 2}, "eval": {"every": 1}},
        {**off, "run": {"max_episodes": 2}, "agent": {"table": "sparse"}},
        {**off, "run": {"max_episodes": 1}, "engine": "gym"},
    )
    with open(_shared_folder(tmp_path_factory, "numba-warm") / "warm.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        for config in configs:
            train(settings_from_dict(config))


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


# The tests that take tens of seconds (several processes, servers or long trainings), longest
# first, as measured with --durations. pytest-xdist hands each worker the next test when it is
# ready for more, in collection order (after the xdist_group groups, largest first): a long
# test collected last would run alone at the end, and with two workers the suite's wall time is
# bounded by its longest chain. So these are collected first, then every other slow test, then
# the fast ones. An entry that goes stale costs only balance, never a test.
LONGEST_FIRST = (
    "tests/study/test_study_workers.py::test_ctrl_c_of_the_group_then_a_resume_holds_the_budget",
    "tests/study/test_study_workers.py::test_a_killed_worker_then_a_resume",
    "tests/study/test_study_workers.py::test_a_worker_stopped_past_the_grace_period",
    "tests/tracking/test_tracking_server.py",
    "tests/study/test_study_workers.py::test_two_commands_started_together",
    "tests/tracking/test_store_faults.py::test_a_tracking_server_stopped_mid_run",
    "tests/study/test_study.py::test_a_tracked_study_its_resume_and_a_comparison",
    "tests/commands/test_lifecycle.py::test_ctrl_c_while_the_store_is_created",
    "tests/tracking/test_mlflow_ui.py",
    "tests/study/test_study.py::test_the_objective_metric_sets_the_direction",
    "tests/engines/test_fast_engine.py::test_kernel_cache_is_dropped",
    "tests/commands/test_launchers.py::test_joblib_sweep",
    "tests/engines/test_engine_parity.py::test_default_fm0_run_solves_identically",
    "tests/commands/test_cli.py::test_ctrl_c_ends_the_run_as_killed",
    "tests/bench/test_bench.py::test_quick_benchmark",
    "tests/tracking/test_store_faults.py::test_an_unwritable_folder",
    "tests/tracking/test_tracked_run.py::test_a_command_logs_what_a_run_in_process_logs",
    "tests/commands/test_cli.py::test_fm3_run_from_the_command_line",
    "tests/study/test_study.py::test_a_failing_trial_is_recorded",
)


def pytest_collection_modifyitems(config, items):
    def rank(item) -> tuple[int, int]:
        for i, prefix in enumerate(LONGEST_FIRST):
            if item.nodeid.startswith(prefix):
                return 0, i
        return (1 if item.get_closest_marker("slow") else 2), 0

    items.sort(key=rank)  # stable: collection order within a rank
