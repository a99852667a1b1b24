"""A study on a real PostgreSQL server, shared by two commands as two machines would share it,
and the server stopped under a running study.

The test starts its own server (initdb + pg_ctl into a tmp folder, on a free loopback port;
as the 'postgres' user when run as root, since PostgreSQL refuses to run as root). It skips,
saying why, only where no PostgreSQL server binaries exist; .ci/run installs them.
"""

from __future__ import annotations

import os
import re
import time

import pytest
from postgres_support import free_port
from test_study_support import (
    children,
    own_lines,
    run_command,
    signal,
    signal_group,
    start_command,
    states,
    study_args,
    trials,
    wait_for,
)
from test_study_workers import SLOW, _busy_worker, check_budget, distinct, start_two_at_once

pytestmark = [
    pytest.mark.xdist_group("postgres"),  # one worker builds the module's fixture, once
    pytest.mark.usefixtures("mlflow_uri"),  # tmp_path/mlflow.db: a copy of a whole store
]


@pytest.mark.slow
def test_two_commands_started_together_share_one_postgresql_study(tmp_path, postgres_url):
    # As two machines would: same command, same moment, one server. The URL without a driver
    # name works too (mcq maps it to the installed psycopg2).
    plain = postgres_url.replace("postgresql+psycopg2://", "postgresql://")
    args = study_args(tmp_path, "engine=gym", "run.max_episodes=30", "study.n_trials=10", storage=plain)
    logs = start_two_at_once(tmp_path, args)
    ts = check_budget(postgres_url, f"sqlite:///{tmp_path / 'mlflow.db'}", 10, workers=2)
    assert distinct(ts) and len({t.user_attrs["worker"] for t in ts}) == 2, logs
    parents, _ = children(f"sqlite:///{tmp_path / 'mlflow.db'}")
    assert parents[0].data.tags["optuna.storage"].startswith("postgresql+psycopg2://mcq@127.0.0.1")


@pytest.mark.slow
def test_a_grid_shared_by_two_commands_runs_every_point_once(tmp_path, postgres_url):
    args = study_args(tmp_path, "study=paper_grid", "engine=gym", "run.max_episodes=20", storage=postgres_url)
    start_two_at_once(tmp_path, args)
    ts = check_budget(postgres_url, f"sqlite:///{tmp_path / 'mlflow.db'}", 24, workers=2, name="paper_grid-fm0")
    points = [tuple(sorted(t.params.items())) for t in ts if t.params]
    assert len(points) == len(set(points)) == 24  # enqueued once at creation: no point twice, none left out
    assert all(t.state.name == "PRUNED" for t in ts if not t.params)  # a late ask runs nothing


@pytest.mark.slow
def test_a_server_that_is_down_is_one_line_and_the_command_ends(tmp_path):
    port = free_port()  # nothing listens there
    # run_command's subprocess timeout is generous: a command that hangs fails the test; nothing is timed
    p = run_command(tmp_path, study_args(tmp_path, storage=f"postgresql://mcq@127.0.0.1:{port}/studies"))
    lines = [line for line in p.stderr.splitlines() if line.strip()]
    assert p.returncode == 1 and len(lines) == 1, p.stderr
    assert lines[0].startswith(f"mcq.study: error: study.storage=postgresql+psycopg2://mcq@127.0.0.1:{port}/studies")
    assert "cannot be used" in lines[0]


@pytest.mark.slow
def test_a_server_stopped_mid_study_is_one_line_and_the_resume_goes_on_in_the_same_parent_run(tmp_path, postgres):
    url = postgres.database("stopped", password="s3cret")  # a password, to see it masked
    mlflow_uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    args = study_args(tmp_path, "study.workers=2", "study.n_trials=30", *SLOW, storage=url)  # past the parent's opening
    proc = start_command(tmp_path, args, "first.log", "first.err")
    stopped = False
    try:
        wait_for(
            lambda: children(mlflow_uri)[0] and (n := states(trials(url))).get("COMPLETE") and n.get("RUNNING"),
            120,
            "the parent run, a complete trial and a running one",
            proc,
        )
        postgres.stop()  # fast: the server ends every session now, mid-trial
        stopped = True
        code = proc.wait(timeout=120)
    finally:
        signal_group(proc, signal.SIGKILL)
        if stopped:
            postgres.start()  # also for the module's other tests
    out, err = (tmp_path / "first.log").read_text(), (tmp_path / "first.err").read_text()
    lines = own_lines(err)
    assert code == 1 and len(lines) == 1, err
    shown = f"postgresql+psycopg2://mcq:***@127.0.0.1:{postgres.port}/stopped"
    pattern = rf"mcq\.study: error: study\.storage={re.escape(shown)}: the database does not answer \(.+\); "
    assert re.fullmatch(pattern + "start it, then run the same command again to resume", lines[0]), lines[0]
    assert "Traceback" not in out + err and "s3cret" not in out + err
    (parent,), _ = children(mlflow_uri)
    assert parent.info.status == "FAILED" and "the database does not answer" in parent.data.tags["error"]
    assert "s3cret" not in parent.data.tags["optuna.storage"]
    # The server back, the same command resumes: into the same parent run, which it ends FINISHED.
    p = run_command(tmp_path, args)
    assert p.returncode == 0 and own_lines(p.stderr) == [], p.stdout + p.stderr
    check_budget(url, mlflow_uri, 30, workers=2)
    (resumed,), _ = children(mlflow_uri)
    assert resumed.info.run_id == parent.info.run_id and resumed.info.status == "FINISHED"


def _in_second_seed(url, pid: int) -> bool:
    return any(
        t.state.name == "RUNNING"
        and t.user_attrs.get("worker", "").endswith(f":{pid}")
        and len(t.user_attrs.get("seeds") or []) == 1
        for t in trials(url)
    )


def hold_mid_seed(url, pid: int, proc, attempts: int = 10) -> None:
    """SIGSTOP ``pid`` while it trains its trial's second (last) seed, not while it writes: a write
    cut short by the server's stop would fail as the worker goes on, stopping it too. As in
    ``stop_mid_trial``: past the writes that follow the first seed, then read again while it is stopped."""
    for _ in range(attempts):
        wait_for(lambda: _in_second_seed(url, pid), 60, "the worker in its trial's second seed", proc)
        time.sleep(0.4)
        os.kill(pid, signal.SIGSTOP)
        if _in_second_seed(url, pid):  # it cannot move on while stopped
            return
        os.kill(pid, signal.SIGCONT)
    raise AssertionError(f"process {pid} was not in a trial's second seed at each of {attempts} stops")


@pytest.mark.slow
def test_a_worker_stopped_by_the_storage_fails_the_command_though_the_other_finishes(tmp_path, postgres):
    # One worker held (SIGSTOP) mid-seed while the server is down, so that it never meets it: the
    # other meets it and stops; the server back, the held one goes on and reaches the budget.
    url = postgres.database("restarted")
    mlflow_uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    args = study_args(tmp_path, "study.workers=2", "study.n_trials=16", *SLOW, "run.max_episodes=80", storage=url)
    proc = start_command(tmp_path, args, "run.log", "run.err")
    stopped = False
    try:
        held = wait_for(
            lambda: children(mlflow_uri)[0] and _busy_worker(url, proc.pid),
            120,
            "the parent run and a busy worker",
            proc,
        )
        hold_mid_seed(url, held, proc)
        postgres.stop()
        stopped = True
        wait_for(lambda: "stopped: " in (tmp_path / "run.log").read_text(), 60, "the other worker stopped", proc)
        postgres.start()
        stopped = False
        os.kill(held, signal.SIGCONT)
        code = proc.wait(timeout=180)
    finally:
        signal_group(proc, signal.SIGCONT)
        signal_group(proc, signal.SIGKILL)
        if stopped:
            postgres.start()
    out, err = (tmp_path / "run.log").read_text(), (tmp_path / "run.err").read_text()
    counts = states(trials(url))
    assert counts.get("COMPLETE", 0) + counts.get("PRUNED", 0) >= 16 and not counts.get("RUNNING"), (counts, out)
    lines = own_lines(err)
    assert code == 1 and len(lines) == 1, out + err
    shown = re.escape(f"postgresql+psycopg2://mcq@127.0.0.1:{postgres.port}/restarted")
    pattern = rf"mcq\.study: error: worker \d stopped: study\.storage={shown}: the database does not answer \(.+\); "
    assert re.fullmatch(pattern + "start it, then run the same command again to resume", lines[0]), lines[0]
    assert "Traceback" not in out + err and out.count("stopped: ") == 1
    (parent,), _ = children(mlflow_uri)
    assert parent.info.status == "FAILED" and parent.data.tags["error"].startswith("WorkerFailed: worker ")
