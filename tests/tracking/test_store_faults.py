"""A tracking store that cannot be used is one line and an exit code, and leaves no run RUNNING.

Each fault must end what met it: a call or a command that hangs fails its test at a generous
timeout. How long a fault takes to be said is a timing, which no test asserts.

Real stores only: SQLite files made unusable the way a user would, a socket that never
answers as a PostgreSQL server, a port nobody listens on, and a real ``mlflow server``
stopped in the middle of a run.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
from concurrent.futures import Future

import pytest
import server_support
from lifecycle_support import LONG_RUN, command, copy_store, env, runs, stop, wait_for

from mcq.tracking.store import StoreError, mlflow_uri, open_store

HANG_SECONDS = 120
"""How long a call or a command may take before its test fails: a bound on a hang, not a timing."""


def _fault(uri: str, **kwargs) -> StoreError:
    """The :class:`StoreError` of ``open_store(uri)``, called on a thread so that a call that hangs
    fails the test (``TimeoutError``) rather than the test waiting for ever."""
    outcome: Future = Future()

    def call() -> None:
        try:
            outcome.set_result(open_store(uri, echo=lambda _: None, **kwargs))
        except BaseException as exc:
            outcome.set_exception(exc)

    threading.Thread(target=call, name="open_store", daemon=True).start()
    with pytest.raises(StoreError) as info:
        outcome.result(timeout=HANG_SECONDS)
    return info.value


def _one_line(err: StoreError, uri: str) -> str:
    text = str(err)
    assert "\n" not in text and text.startswith(f"tracking.uri={uri}: "), text
    assert "; " in text  # what is wrong; what to do
    return text


def test_a_file_that_is_not_a_database(tmp_path):
    (tmp_path / "mlflow.db").write_text("my notes\n")
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    err = _fault(uri)
    assert err.exit_code == 1 and "is not an SQLite database" in _one_line(err, uri)
    assert (tmp_path / "mlflow.db").read_text() == "my notes\n"  # left as it was


@pytest.mark.slow
def test_a_sweep_on_a_broken_store_says_so_once(tmp_path):
    """Both workers meet the fault at once; the command says it in one line, with its exit code."""
    (tmp_path / "notes.db").write_text("my notes\n")
    p = command(tmp_path, "-m", "run.seed=0,1,2,3", "run.max_episodes=20", "tracking.uri=sqlite:///notes.db")
    assert p.returncode == 1, p.stderr
    assert p.stderr.count("error:") == 1 and "notes.db is not an SQLite database" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr


@pytest.mark.parametrize(
    "uri, fragment",
    [
        ("foo://bar", "unsupported scheme 'foo'; allowed: sqlite:///<file>"),
        ("sqlite://", "no database file named"),
        ("sqlite:///:memory:", "no database file named"),
        ("http://", "no server named"),
        ("postgresql+pg8000://mcq@127.0.0.1:1/db", "the database driver 'pg8000' is not installed"),
        ("postgresql+nosuch://mcq@127.0.0.1:1/db", "unknown database driver"),
    ],
)
def test_a_malformed_or_unsupported_uri_is_exit_2(uri, fragment):
    err = _fault(uri)
    assert err.exit_code == 2 and fragment in _one_line(err, uri)


def test_a_bare_postgresql_url_uses_the_installed_driver():
    # SQLAlchemy 2.1 would take psycopg 3, which mcq does not depend on.
    assert mlflow_uri("postgresql://u@h:5432/db") == "postgresql+psycopg2://u@h:5432/db"
    assert mlflow_uri("postgresql+psycopg2://u@h/db") == "postgresql+psycopg2://u@h/db"
    assert mlflow_uri("sqlite:///mlflow.db") == "sqlite:///mlflow.db"


def test_the_report_says_one_line_for_a_store_that_does_not_exist(tmp_path, monkeypatch, capsys):
    from mcq.commands.report import main

    monkeypatch.chdir(tmp_path)
    for uri, code, fragment in (
        ("sqlite:///nothing-here.db", 2, "there is no MLflow store"),
        ("foo://bar", 2, "unsupported scheme 'foo'"),
    ):
        assert main(["experiment=exp3", f"tracking.uri={uri}"]) == code
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0, err
        assert err.startswith(f"mcq.report: error: tracking.uri={uri}: ") and fragment in err
    assert not (tmp_path / "nothing-here.db").exists()


@pytest.mark.slow
def test_a_postgresql_server_that_does_not_answer(tmp_path):
    with socket.socket() as server:  # accepts connections into its backlog, never answers
        server.bind(("127.0.0.1", 0))
        server.listen(8)
        port = server.getsockname()[1]
        uri = f"postgresql://mcq@127.0.0.1:{port}/studies"  # bare: through the installed driver
        err = _fault(uri)
    assert err.exit_code == 1 and "the database does not answer (" in _one_line(err, uri)
    assert "timeout expired" in str(err)  # the connect timeout ended the wait
    uri = f"postgresql+psycopg2://mcq@127.0.0.1:{server_support.free_port()}/studies"
    err = _fault(uri)
    assert err.exit_code == 1 and "Connection refused" in _one_line(err, uri)


def _mcq(cwd, *args, prefix=()) -> subprocess.CompletedProcess:
    """``python -m mcq`` in a real process (``prefix``: a command it runs under), which must end:
    one that hangs fails the test (``subprocess.TimeoutExpired``)."""
    return subprocess.run(
        [*prefix, sys.executable, "-m", "mcq", "run.max_episodes=5", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        env=env(),
        timeout=HANG_SECONDS,
    )


def _assert_one_line(p, code: int, fragment: str, prog: str = "mcq") -> None:
    assert p.returncode == code, (p.stdout, p.stderr)
    lines = [line for line in p.stderr.splitlines() if line.strip()]  # no progress bar: stderr is no terminal
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: error: tracking.uri="), p.stderr
    assert fragment in lines[0], lines[0]


@pytest.fixture
def unprivileged():
    """A command prefix under which file permissions hold: root without the capabilities that
    let it ignore them (root's own files then obey their mode bits, as a user's do)."""
    if os.geteuid() != 0:
        return ()
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        pytest.skip("running as root without setpriv (util-linux), so permissions cannot be made to hold")
    return (setpriv, "--bounding-set=-dac_override,-dac_read_search,-fowner")


@pytest.mark.slow
def test_an_unwritable_folder_and_a_read_only_store(tmp_path, unprivileged, template_db):
    locked = tmp_path / "locked"  # no one may write in it
    locked.mkdir()
    mine = tmp_path / "ro.db"
    shutil.copyfile(template_db, mine)
    locked.chmod(0o555)
    mine.chmod(0o444)
    try:
        p = _mcq(tmp_path, f"tracking.uri=sqlite:///{locked}/new.db", prefix=unprivileged)
        _assert_one_line(p, 1, f"cannot write in the folder {locked} (Permission denied)")
        p = _mcq(tmp_path, "tracking.uri=sqlite:///ro.db", prefix=unprivileged)
        _assert_one_line(p, 1, "ro.db is read-only; make it writable (chmod u+w ro.db)")
    finally:
        locked.chmod(0o755)


@pytest.mark.slow
def test_a_tracking_server_nobody_runs_is_one_line_and_ends_even_a_long_run(tmp_path):
    """A run that would train for hours: the command meets the fault, says it in one line and
    ends (one that went on training would fail the test at the subprocess's timeout)."""
    uri = "http://127.0.0.1:1"
    p = _mcq(tmp_path, f"tracking.uri={uri}", "run.max_episodes=100000000", "run.wins_to_solve=100000000")
    _assert_one_line(p, 1, "tracking.uri=http://127.0.0.1:1: the tracking server does not answer (Connection refused)")
    assert "Traceback" not in p.stderr and not (tmp_path / "mlflow.db").exists()


@pytest.fixture
def template_db(mlflow_template):
    return mlflow_template


@pytest.mark.slow
def test_a_tracking_server_stopped_mid_run_fails_clearly_and_nothing_hangs(tmp_path, template_db):
    from lifecycle_support import runs, start

    backend = tmp_path / "server.db"
    shutil.copyfile(template_db, backend)
    server = server_support.start(tmp_path, f"sqlite:///{backend}", artifacts=tmp_path / "artifacts")
    run = None
    try:
        uri = server.ready()
        run = start(tmp_path, f"tracking.uri={uri}", "modality=fm3", "discretizer.bins=25", "run.max_episodes=200000")
        wait_for(lambda: [s for _, s in runs(backend)] == ["RUNNING"], proc=run)
        os.killpg(server.proc.pid, signal.SIGTERM)
        server.proc.wait(timeout=30)
        out, err = run.communicate(timeout=60)  # generous: the command must end, and one that hangs fails here
    finally:
        if run is not None:
            stop(run)
        server.stop()
    assert run.returncode == 1, (out, err)
    lines = [line for line in err.splitlines() if line.strip()]  # no progress bar: stderr is no terminal
    assert len(lines) == 1 and lines[0].startswith(f"mcq: error: tracking.uri={uri}: the tracking server"), err
    [(run_id, status)] = runs(backend)
    assert status == "RUNNING" and run_id in lines[0]  # the server went away before it could be ended

    # The next command on that store (here, straight on its database) marks the orphan KILLED.
    from mcq.tracking.store import KILLED_REASON_TAG

    client = open_store(f"sqlite:///{backend}")
    got = client.get_run(run_id)
    assert got.info.status == "KILLED" and f"process {run.pid} " in got.data.tags[KILLED_REASON_TAG]


@pytest.mark.slow  # a real process
@pytest.mark.skipif(os.geteuid() != 0, reason="mounts a small tmpfs: needs root")
def test_the_disk_filling_mid_run_is_one_line_and_the_run_ends_failed(tmp_path, template_db):
    """A store on a 3 MB file system that a long run's live series fill: the training stops at
    its next report, the command says so in one line with exit code 1, and the run is FAILED."""
    disk = tmp_path / "disk"
    disk.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(disk)], check=True)
    try:
        db = copy_store(template_db, disk)
        done = command(disk, *LONG_RUN, timeout=600)
        statuses = [s for _, s in runs(db)]
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)
    assert done.returncode == 1, done.stderr
    [line] = done.stderr.strip().splitlines()
    assert line.startswith("mcq: error: tracking.uri=sqlite:///mlflow.db: ") and "disk is full" in line
    assert statuses == ["FAILED"]
