"""``python -m mcq``'s run tracked in its own process: what it logs, that it is live while it
trains, and how a run whose process was killed outright is ended. Real processes, real signals,
real SQLite stores."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time

import pytest
from lifecycle_support import LONG_RUN, command, copy_store, env, runs, session_processes, start, stop, wait_for
from mlflow.tracking import MlflowClient

from mcq.tracking.store import KILLED_REASON_TAG, PID_START_TAG, PID_TAG
from mcq.tracking.tracked_run import tracked_run

pytestmark = pytest.mark.slow  # real processes that import MLflow

TIMING = {"wall_seconds", "steps_per_second", "eval_seconds", "train_seconds"}
"""Metrics that measure the run's own time, which differs between any two runs."""


def _artifacts(client: MlflowClient, run_id: str, path: str | None = None) -> list[str]:
    found = []
    for f in client.list_artifacts(run_id, path):
        found += _artifacts(client, run_id, f.path) if f.is_dir else [f.path]
    return sorted(found)


def test_a_command_logs_what_a_run_in_process_logs(tmp_path, compose, mlflow_template):
    copy_store(mlflow_template, tmp_path / "cmd")  # the command's default store, ready
    args = ["run.max_episodes=40", "run.record_every=10"]
    proc = start(tmp_path / "cmd", *args)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert session_processes(proc.pid) == []
    shutil.copyfile(mlflow_template, tmp_path / "here.db")
    here = f"sqlite:///{tmp_path / 'here.db'}"
    _, _, here_id = tracked_run(compose(*args, f"tracking.uri={here}"), show_progress=False, echo=lambda *_: None)

    cmd_client, here_client = MlflowClient(f"sqlite:///{tmp_path / 'cmd' / 'mlflow.db'}"), MlflowClient(here)
    [cmd_run] = cmd_client.search_runs([cmd_client.get_experiment_by_name("mcq").experiment_id])
    here_run = here_client.get_run(here_id)
    assert f"MLflow run {cmd_run.info.run_id} in experiment 'mcq'" in out
    assert cmd_run.info.status == "FINISHED" and cmd_run.info.run_name == here_run.info.run_name
    cmd_params, here_params = dict(cmd_run.data.params), dict(here_run.data.params)
    assert cmd_params.pop("tracking.uri") == "sqlite:///mlflow.db" and here_params.pop("tracking.uri") == here
    assert cmd_params == here_params
    assert cmd_run.data.tags[PID_TAG] == str(proc.pid)
    # it spans the training: created before it starts
    assert cmd_run.info.end_time - cmd_run.info.start_time > cmd_run.data.metrics["wall_seconds"] * 1000
    skip = {PID_TAG, PID_START_TAG}
    assert {k: v for k, v in cmd_run.data.tags.items() if k not in skip} == {
        k: v for k, v in here_run.data.tags.items() if k not in skip
    }
    for key in set(cmd_run.data.metrics) | set(here_run.data.metrics):
        cmd_series = [(m.step, m.value) for m in cmd_client.get_metric_history(cmd_run.info.run_id, key)]
        here_series = [(m.step, m.value) for m in here_client.get_metric_history(here_id, key)]
        assert len(cmd_series) == len(here_series) > 0, key
        if key not in TIMING:
            assert cmd_series == here_series, key
    files = _artifacts(cmd_client, cmd_run.info.run_id)
    assert files == _artifacts(here_client, here_id)
    assert len([f for f in files if f.startswith("figures/") and f.endswith(".png")]) == 5


def test_a_long_run_is_live_while_it_trains(tmp_path, mlflow_template):
    """Its newest points reach the store while it trains, and keep coming."""
    db = copy_store(mlflow_template, tmp_path)
    proc = start(tmp_path, *LONG_RUN)
    try:
        wait_for(lambda: [s for _, s in runs(db)] == ["RUNNING"], proc=proc)
        first = wait_for(lambda: _last_step(db, "episode_reward"), timeout=60, proc=proc)
        wait_for(lambda: _last_step(db, "episode_reward") > first, timeout=60, proc=proc)
        wait_for(lambda: _last_step(db, "window_reward_mean") and _last_step(db, "epsilon"), timeout=60, proc=proc)
        assert [s for _, s in runs(db)] == ["RUNNING"]
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        stop(proc)
    assert proc.returncode == 130, err
    assert [s for _, s in runs(db)] == ["KILLED"]
    steps = _steps(db, "episode_reward")
    assert steps[0] == 1 and len(steps) == len(set(steps))  # each point logged once


def _steps(db, key: str) -> list[int]:
    import sqlite3

    with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5) as con:
        return [r[0] for r in con.execute("SELECT step FROM metrics WHERE key = ? ORDER BY step", (key,))]


def _last_step(db, key: str) -> int:
    try:
        steps = _steps(db, key)
    except Exception:
        return 0
    return steps[-1] if steps else 0


def test_a_command_killed_outright_has_its_run_ended_killed_by_the_next_command(tmp_path, mlflow_template):
    db = copy_store(mlflow_template, tmp_path)
    proc = start(tmp_path, *LONG_RUN)
    try:
        wait_for(lambda: [s for _, s in runs(db)] == ["RUNNING"], proc=proc)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        assert [s for _, s in runs(db)] == ["RUNNING"]
        assert session_processes(proc.pid) == []
    finally:
        stop(proc)
    done = command(tmp_path, "run.max_episodes=1", "tracking.figures=false")
    assert done.returncode == 0, done.stderr
    [(run_id, status), _] = runs(db)
    assert status == "KILLED"
    reason = MlflowClient(f"sqlite:///{db}").get_run(run_id).data.tags[KILLED_REASON_TAG]
    assert f"process {proc.pid} " in reason


def test_no_process_outlives_a_command_that_tracks_nothing(tmp_path):
    """Bad input: the command returns, and leaves no process behind."""
    bad = subprocess.Popen(
        [sys.executable, "-m", "mcq", "agent.alpha=7"],
        cwd=tmp_path,
        stderr=subprocess.PIPE,
        text=True,
        env=env(),
        start_new_session=True,
    )
    _, err = bad.communicate(timeout=120)
    assert bad.returncode == 2 and "agent.alpha=7 is not allowed" in err
    assert session_processes(bad.pid) == []


def test_a_sweep_worker_killed_outright_has_its_run_ended_killed_by_the_next_command(tmp_path, mlflow_template):
    """A sweep's runs are logged by its workers: a worker killed outright (SIGKILL, out of
    memory) cannot end its run, the others go on, the command leaves no process behind, and
    the next command on the store marks the orphan KILLED with the reason."""
    db = copy_store(mlflow_template, tmp_path)
    proc = start(tmp_path, "-m", *LONG_RUN, "run.seed=0,1")
    try:
        wait_for(lambda: [s for _, s in runs(db)] == ["RUNNING", "RUNNING"], proc=proc)
        client = MlflowClient(f"sqlite:///{db}")
        victim_run, other_run = (r for r, _ in runs(db))
        victim = int(client.get_run(victim_run).data.tags[PID_TAG])
        assert victim != proc.pid  # a worker's run, logged in the worker
        os.kill(victim, signal.SIGKILL)
        time.sleep(1)
        assert dict(runs(db))[other_run] == "RUNNING"  # the other worker's run goes on
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        stop(proc)
    assert proc.returncode == 130, err
    assert dict(runs(db)) == {victim_run: "RUNNING", other_run: "KILLED"}
    assert session_processes(proc.pid) == []
    done = command(tmp_path, "run.max_episodes=1", "tracking.figures=false")
    assert done.returncode == 0, done.stderr
    assert dict(runs(db))[victim_run] == "KILLED"
    reason = client.get_run(victim_run).data.tags[KILLED_REASON_TAG]
    assert f"process {victim} " in reason
