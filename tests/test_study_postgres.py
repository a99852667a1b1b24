"""A study on a real PostgreSQL server, shared by two commands as two machines would share it.

The test starts its own server (initdb + pg_ctl into a tmp folder, on a free loopback port;
as the 'postgres' user when run as root, since PostgreSQL refuses to run as root). It skips,
saying why, only where no PostgreSQL server binaries exist; .ci/run installs them.
"""

from __future__ import annotations

import glob
import os
import shutil
import socket
import subprocess
import sys
import tempfile

import pytest
from test_study_support import children, env, states, study_args, trials


def _pg_bin() -> str | None:
    found = shutil.which("pg_ctl")
    if found:
        return os.path.dirname(os.path.realpath(found))
    versions = sorted(glob.glob("/usr/lib/postgresql/*/bin/pg_ctl"), key=lambda p: int(p.split("/")[-3]))
    return os.path.dirname(versions[-1]) if versions else None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def postgres_url():
    pytest.importorskip("psycopg2", reason="psycopg2 (the PostgreSQL driver, a dependency of mcq) is not installed")
    bindir = _pg_bin()
    if bindir is None:
        pytest.skip(
            "no PostgreSQL server binaries (pg_ctl, initdb): "
            "install them with apt-get install postgresql, as .ci/run does"
        )
    as_user: list[str] = []
    root = tempfile.mkdtemp(prefix="mcq-pg-")
    if os.geteuid() == 0:
        import pwd

        try:
            pg = pwd.getpwnam("postgres")
        except KeyError:
            pytest.skip("running as root and there is no 'postgres' user to run the server as")
        runuser = shutil.which("runuser")
        if runuser is None:
            pytest.skip("running as root and runuser is missing, so the server cannot run as 'postgres'")
        os.chown(root, pg.pw_uid, pg.pw_gid)
        as_user = [runuser, "-u", "postgres", "--"]
    data, port = os.path.join(root, "data"), _free_port()

    def pg(*cmd, check=True):
        return subprocess.run([*as_user, *cmd], capture_output=True, text=True, check=check, timeout=120)

    pg(f"{bindir}/initdb", "-D", data, "-U", "mcq", "--auth=trust", "-E", "UTF8", "--no-sync")
    pg(
        f"{bindir}/pg_ctl",
        "-D",
        data,
        "-l",
        os.path.join(root, "server.log"),
        "-w",
        "-t",
        "60",
        "-o",
        f"-p {port} -k {root} -c listen_addresses=127.0.0.1 -c fsync=off",
        "start",
    )
    try:
        import psycopg2

        conn = psycopg2.connect(host="127.0.0.1", port=port, user="mcq", dbname="postgres")
        conn.autocommit = True
        conn.cursor().execute("CREATE DATABASE studies")
        conn.close()
        yield f"postgresql+psycopg2://mcq@127.0.0.1:{port}/studies"
    finally:
        pg(f"{bindir}/pg_ctl", "-D", data, "-m", "immediate", "-w", "stop", check=False)
        shutil.rmtree(root, ignore_errors=True)


@pytest.mark.slow
def test_two_commands_share_one_postgresql_study(tmp_path, postgres_url):
    # The grid study: the two commands must also split the grid, never run a point twice.
    args = study_args(
        tmp_path, "study=paper_grid", "engine=gym", "run.max_episodes=30", "study.n_trials=8", storage=postgres_url
    )
    cmd = [sys.executable, "-m", "mcq.study", *args]
    from mlflow.tracking import MlflowClient

    # One MLflow store for both, created first: two machines would share a tracking server,
    # not race to create one SQLite file.
    MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}").search_experiments()
    procs = [
        subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env())
        for _ in range(2)
    ]
    outs = [p.communicate(timeout=180)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    ts = trials(postgres_url, "paper_grid-fm0")
    assert states(ts) == {"COMPLETE": 8}
    assert len({tuple(sorted(t.params.items())) for t in ts}) == 8
    assert sorted(t.number for t in ts) == list(range(8))
    assert len({t.user_attrs["worker"] for t in ts}) == 2  # both "machines" took trials
    parents, kids = children(f"sqlite:///{tmp_path / 'mlflow.db'}")
    assert len(parents) == 1 and parents[0].data.tags["optuna.storage"].startswith(
        "postgresql+psycopg2://mcq@127.0.0.1"
    )
    assert sorted(int(r.data.tags["optuna.trial"]) for r in kids) == list(range(8))
