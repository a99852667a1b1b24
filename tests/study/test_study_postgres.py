"""A study on a real PostgreSQL server, shared by two commands as two machines would share it.

The test starts its own server (initdb + pg_ctl into a tmp folder, on a free loopback port;
as the 'postgres' user when run as root, since PostgreSQL refuses to run as root). It skips,
saying why, only where no PostgreSQL server binaries exist; .ci/run installs them.
"""

from __future__ import annotations

import pytest
from postgres_support import free_port
from test_study_support import children, run_command, study_args
from test_study_workers import check_budget, distinct, start_two_at_once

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
