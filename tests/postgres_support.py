"""A real PostgreSQL server on 127.0.0.1 in a tmp folder, for the tests that need one.

A pytest plugin of the suite (``pytest_plugins`` in conftest.py): its fixtures serve every
folder. ``postgres`` is the server itself (a test may stop and start it); ``postgres_url`` a
database on it.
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


class Server:
    """A PostgreSQL server of the test's own: started, stopped (``pg_ctl stop -m fast``, as an
    administrator would) and started again on the same port and data."""

    def __init__(self, bindir: str, root: str, as_user: list[str]):
        self.bindir, self.root, self.as_user = bindir, root, as_user
        self.data, self.port = os.path.join(root, "data"), free_port()

    def pg(self, *cmd, check=True):
        return subprocess.run([*self.as_user, *cmd], capture_output=True, text=True, check=check, timeout=120)

    def start(self) -> None:
        self.pg(
            f"{self.bindir}/pg_ctl",
            "-D",
            self.data,
            "-l",
            os.path.join(self.root, "server.log"),
            "-w",
            "-t",
            "60",
            "-o",
            f"-p {self.port} -k {self.root} -c listen_addresses=127.0.0.1 -c fsync=off",
            "start",
        )

    def stop(self, mode: str = "fast", check=True) -> None:
        self.pg(f"{self.bindir}/pg_ctl", "-D", self.data, "-m", mode, "-w", "stop", check=check)

    def database(self, name: str, password: str | None = None) -> str:
        """A new database ``name``; its URL (any password passes: the server trusts local connections)."""
        import psycopg2

        conn = psycopg2.connect(host="127.0.0.1", port=self.port, user="mcq", dbname="postgres")
        conn.autocommit = True
        conn.cursor().execute(f"CREATE DATABASE {name}")
        conn.close()
        user = f"mcq:{password}" if password else "mcq"
        return f"postgresql+psycopg2://{user}@127.0.0.1:{self.port}/{name}"


@pytest.fixture(scope="module")
def postgres():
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
    server = Server(bindir, root, as_user)
    server.pg(f"{bindir}/initdb", "-D", server.data, "-U", "mcq", "--auth=trust", "-E", "UTF8", "--no-sync")
    server.start()
    try:
        yield server
    finally:
        server.stop("immediate", check=False)
        shutil.rmtree(root, ignore_errors=True)


@pytest.fixture(scope="module")
def postgres_url(postgres):
    return postgres.database("studies")
