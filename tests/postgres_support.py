"""A real PostgreSQL server on 127.0.0.1 in a tmp folder, for the tests that need one.

A pytest plugin of the suite (``pytest_plugins`` in conftest.py): its fixture serves every folder.
"""

from __future__ import annotations

import glob
import os
import shutil
import socket
import subprocess
import tempfile

import pytest


def _pg_bin() -> str | None:
    found = shutil.which("pg_ctl")
    if found:
        return os.path.dirname(os.path.realpath(found))
    versions = sorted(glob.glob("/usr/lib/postgresql/*/bin/pg_ctl"), key=lambda p: int(p.split("/")[-3]))
    return os.path.dirname(versions[-1]) if versions else None


def free_port() -> int:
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
    data, port = os.path.join(root, "data"), free_port()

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
