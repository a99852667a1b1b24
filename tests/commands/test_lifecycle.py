"""A run is never left RUNNING: real ``python -m mcq`` processes, real signals, real SQLite stores.

The signal tests send the signal to the process group, as a terminal's Ctrl-C or a job
scheduler's SIGTERM does, then check how the process ended: its exit code, its output and its
runs in the store. They wait for it under a generous timeout, which fails a process that hangs
and times nothing.
"""

from __future__ import annotations

import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import time

import pytest
from lifecycle_support import (
    LONG_RUN,
    catches_sigterm,
    command,
    copy_store,
    metric_count,
    runs,
    session_processes,
    signal_and_wait,
    start,
    stop,
    wait_for,
)
from mlflow.tracking import MlflowClient

from mcq.commands.run import main as mcq_main
from mcq.config.schema import settings_from_dict
from mcq.core.settings import TrackingSettings
from mcq.processes.signals import Terminated, allowed, deferred
from mcq.tracking.run_tracker import RunTracker
from mcq.tracking.store import HOST_TAG, KILLED_REASON_TAG, PID_TAG, end_orphans, open_store, process_tags
from mcq.tracking.tracked_run import train_interruptibly

SIGNAL_EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143}


@pytest.fixture
def template(mlflow_template):
    return mlflow_template


def _assert_clean(err: str) -> None:
    assert "Traceback" not in err and "SystemError" not in err, err


# --- in-process: the pieces --------------------------------------------------------------


def test_a_signal_inside_deferred_is_delivered_at_its_end():
    reached = []
    with pytest.raises(KeyboardInterrupt):
        with deferred():
            signal.raise_signal(signal.SIGINT)
            reached.append("after the signal")
    assert reached == ["after the signal"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_allowed_takes_signals_inside_deferred_then_holds_them_again():
    reached = []
    with pytest.raises(KeyboardInterrupt):  # one held so far is raised as the allowed block starts
        with deferred():
            signal.raise_signal(signal.SIGINT)
            reached.append("held")
            with allowed():
                reached.append("not reached")
    assert reached == ["held"]
    with pytest.raises(KeyboardInterrupt):
        with deferred():
            with pytest.raises(KeyboardInterrupt):  # at once, inside the block
                with allowed():
                    signal.raise_signal(signal.SIGINT)
                    reached.append("not reached")
            signal.raise_signal(signal.SIGINT)  # held again after it: delivered as deferred ends
            reached.append("held again")
    assert reached == ["held", "held again"]
    with allowed():  # outside a deferred block: nothing changes
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_signal_that_lands_in_a_finalizer_is_raised_again_in_the_code_that_was_running():
    import weakref

    from mcq.processes.signals import install

    install()

    class Obj:
        pass

    fired = []

    def finalizer(ref):  # as SQLAlchemy's weakref callbacks during garbage collection
        if not fired:
            fired.append(1)
            signal.raise_signal(signal.SIGINT)  # Python can only drop an exception raised here

    objs = [Obj() for _ in range(3)]
    refs = [weakref.ref(o, finalizer) for o in objs]
    with pytest.raises(KeyboardInterrupt):
        del objs
        for _ in range(200):
            time.sleep(0.01)
    assert fired and len(refs) == 3


@pytest.mark.parametrize("engine", ["fast", "gym"])
def test_training_stops_at_its_next_report_when_the_main_thread_is_interrupted(engine):
    reports = []

    def progress(p):
        reports.append(p.episode)
        if len(reports) == 3:
            signal.raise_signal(signal.SIGINT)  # handled in the main thread, not here
        time.sleep(0.01)

    long_run = {"engine": engine, "run": {"max_episodes": 3_000_000, "wins_to_solve": 100_000_000}}
    with pytest.raises(KeyboardInterrupt):
        train_interruptibly(settings_from_dict({**long_run, "tracking": {"enabled": False}}), progress)
    seen = len(reports)
    assert seen >= 3
    time.sleep(0.2)
    assert len(reports) == seen  # the training thread has stopped


@pytest.mark.slow  # a real MLflow store: its creation and MLflow's import are seconds of a worker
def test_sigterm_ends_a_tracked_run_as_killed(tmp_path, template):
    uri = f"sqlite:///{copy_store(template, tmp_path)}"
    with pytest.raises(Terminated) as info:
        with RunTracker(TrackingSettings(uri=uri), "x", {"a": 1}, {}) as tracker:
            raise Terminated()
    run = MlflowClient(uri).get_run(tracker.run_id)
    assert run.info.status == "KILLED" and run.data.tags["mcq.signal"] == "SIGTERM"
    assert run.data.params["a"] == "1" and info.value.killed_runs == [tracker.run_id]
    assert run.data.tags[HOST_TAG] == process_tags()[HOST_TAG] and run.data.tags[PID_TAG].isdigit()


@pytest.mark.slow  # a real MLflow store: its creation and MLflow's import are seconds of a worker
def test_ctrl_c_while_a_run_is_created_ends_it_killed_with_all_its_params(tmp_path, template):
    class Interrupting:
        def __str__(self):
            signal.raise_signal(signal.SIGINT)  # Ctrl-C just after the run exists
            return "late"

    uri = f"sqlite:///{copy_store(template, tmp_path)}"
    params = {"a": 1, "b": Interrupting(), "c": 3}
    with pytest.raises(KeyboardInterrupt) as info:
        RunTracker(TrackingSettings(uri=uri), "x", params, {})
    [run_id] = info.value.killed_runs
    run = MlflowClient(uri).get_run(run_id)
    assert run.info.status == "KILLED" and run.data.params == {"a": "1", "b": "late", "c": "3"}


@pytest.mark.slow  # a real MLflow store: its creation and MLflow's import are seconds of a worker
def test_a_run_of_a_dead_process_is_marked_killed_and_a_live_one_kept(tmp_path, template):
    uri = f"sqlite:///{copy_store(template, tmp_path)}"
    client = open_store(uri)
    exp = client.create_experiment("e")
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    host = process_tags()[HOST_TAG]
    orphan = client.create_run(exp, tags={HOST_TAG: host, PID_TAG: dead.stdout.strip()}).info.run_id
    alive = client.create_run(exp, tags=process_tags()).info.run_id
    elsewhere = client.create_run(exp, tags={HOST_TAG: "another-host", PID_TAG: dead.stdout.strip()}).info.run_id
    assert end_orphans(client) == [orphan]
    got = {r: client.get_run(r) for r in (orphan, alive, elsewhere)}
    assert (
        got[orphan].info.status == "KILLED"
        and "ended without ending this run" in (got[orphan].data.tags[KILLED_REASON_TAG])
    )
    assert got[alive].info.status == "RUNNING" and got[elsewhere].info.status == "RUNNING"


# --- real processes, real signals -----------------------------------------------------------


@pytest.mark.slow
def test_ctrl_c_mid_training_in_a_multirun_kills_that_job_and_keeps_the_finished_one(tmp_path, template):
    db = copy_store(template, tmp_path)
    proc = start(tmp_path, "-m", *LONG_RUN, "run.max_episodes=5,3000000")
    try:  # the two jobs run side by side, on two workers: either may start first
        wait_for(lambda: sorted(s for _, s in runs(db)) == ["FINISHED", "RUNNING"], proc=proc)
        time.sleep(1.5)  # well into the kernel's chunks
        _, err = signal_and_wait(proc, signal.SIGINT)
    finally:
        stop(proc)
    assert proc.returncode == 130, err
    _assert_clean(err)
    assert sorted(s for _, s in runs(db)) == ["FINISHED", "KILLED"]
    killed = next(r for r, s in runs(db) if s == "KILLED")
    assert f"interrupted by SIGINT; run {killed} marked KILLED in MLflow" in err


@pytest.mark.slow
def test_sigterm_mid_training_kills_the_run_with_exit_143(tmp_path, template):
    db = copy_store(template, tmp_path)
    proc = start(tmp_path, *LONG_RUN)
    try:
        wait_for(lambda: [s for _, s in runs(db)] == ["RUNNING"], proc=proc)
        time.sleep(1.5)
        _, err = signal_and_wait(proc, signal.SIGTERM)
    finally:
        stop(proc)
    assert proc.returncode == 143, err
    _assert_clean(err)
    [(run_id, status)] = runs(db)
    assert status == "KILLED" and f"interrupted by SIGTERM; run {run_id} marked KILLED" in err
    assert MlflowClient(f"sqlite:///{db}").get_run(run_id).data.tags["mcq.signal"] == "SIGTERM"


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_start_up_exits_cleanly_and_leaves_no_run(tmp_path, template, signum):
    db = copy_store(template, tmp_path)
    proc = start(tmp_path, *LONG_RUN)
    wait_for(lambda: catches_sigterm(proc.pid), poll=0.005)  # the first thing mcq does, before its imports
    _, err = signal_and_wait(proc, signum)
    assert proc.returncode == SIGNAL_EXIT[signum], err
    _assert_clean(err)
    assert "marked KILLED" not in err and "no run was in progress" in err
    assert all(status != "RUNNING" for _, status in runs(db))
    wait_for(lambda: session_processes(proc.pid) == [], timeout=10)  # its tracking child ended with it


def _accepted(server: socket.socket) -> socket.socket | None:
    """A connection the (non-blocking) listening ``server`` has taken, if one is waiting."""
    try:
        return server.accept()[0]
    except BlockingIOError:
        return None


@pytest.mark.slow
def test_ctrl_c_while_artifacts_are_logged_kills_the_run(tmp_path, template):
    """The run's artifacts go to an HTTP artifact store (as to an MLflow server or S3) that takes
    the first upload and never answers it: the command is held inside its artifact logging,
    after training and the summary metrics, until Ctrl-C comes. No race: it cannot end first."""
    db = copy_store(template, tmp_path)
    with socket.create_server(("127.0.0.1", 0)) as artifact_store:
        artifact_store.setblocking(False)
        location = f"http://127.0.0.1:{artifact_store.getsockname()[1]}/artifacts"
        MlflowClient(f"sqlite:///{db}").create_experiment("mcq", artifact_location=location)
        # Short training, then the summary metrics, the npz files and the figures, then their upload, which waits
        # for the store's answer (MLFLOW_HTTP_REQUEST_TIMEOUT past mcq's 5 s bound: only the signal ends the wait).
        args = ("modality=fm3", "discretizer.bins=25", "run.max_episodes=3000", "run.wins_to_solve=10000")
        proc = start(tmp_path, *args, extra_env={"MLFLOW_HTTP_REQUEST_TIMEOUT": "600"})
        upload = None
        try:
            upload = wait_for(lambda: _accepted(artifact_store), proc=proc)
            upload.settimeout(60)
            request = b""
            while b"\r\n" not in request:  # the upload's request line: its answer is what the command waits for
                chunk = upload.recv(65536)
                assert chunk, f"the connection closed before a request line: {request!r}"
                request += chunk
            _, err = signal_and_wait(proc, signal.SIGINT)
        finally:
            stop(proc)
            if upload is not None:
                upload.close()
    [(run_id, status)] = runs(db)
    assert request.startswith(f"PUT /artifacts/{run_id}/artifacts/".encode()), request
    assert metric_count(db, "steps_total") == 1  # the summary was logged before the artifacts
    _assert_clean(err)
    assert proc.returncode == 130 and status == "KILLED", err
    assert f"run {run_id} marked KILLED" in err


@pytest.mark.slow
def test_sigkill_leaves_running_until_the_next_command_marks_it_killed(tmp_path, template, monkeypatch, capsys):
    db = copy_store(template, tmp_path)
    proc = start(tmp_path, *LONG_RUN)
    try:
        wait_for(lambda: [s for _, s in runs(db)] == ["RUNNING"], proc=proc)
        signal_and_wait(proc, signal.SIGKILL)
    finally:
        stop(proc)
    [(orphan, status)] = runs(db)
    assert status == "RUNNING"  # nothing could end it
    # The next command, run in this process (what it does on the store is the point, not its process)
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    assert mcq_main(["run.max_episodes=5", "tracking.figures=false"]) == 0, capsys.readouterr().err
    statuses = dict(runs(db))
    assert statuses[orphan] == "KILLED" and list(statuses.values()).count("FINISHED") == 1
    reason = MlflowClient(f"sqlite:///{db}").get_run(orphan).data.tags[KILLED_REASON_TAG]
    assert f"process {proc.pid} " in reason and "SIGKILL" in reason


@pytest.mark.slow
def test_ctrl_c_while_the_store_is_created_then_two_first_runs_at_once_are_both_logged(tmp_path):
    proc = start(tmp_path, "run.max_episodes=5", "tracking.figures=false")
    try:
        line = proc.stderr.readline()
        while line and "creating the MLflow store" not in line:
            line = proc.stderr.readline()
        assert line, proc.communicate()
        time.sleep(0.2)  # inside MLflow's schema migrations (about 1 s since the store is built unsynced)
        _, err = signal_and_wait(proc, signal.SIGINT)
    finally:
        stop(proc)
    assert proc.returncode == 130, err
    _assert_clean(err)
    assert not (tmp_path / "mlflow.db").exists() and not list(tmp_path.glob(".mlflow.db.creating-*"))

    procs = [start(tmp_path, "run.max_episodes=5", "tracking.figures=false", f"run.seed={seed}") for seed in (0, 1)]
    try:
        outs = [p.communicate(timeout=300) for p in procs]
    finally:
        for p in procs:
            stop(p)
    assert [p.returncode for p in procs] == [0, 0], outs
    # whole in its one file once no command uses it (in WAL mode, the last connection's close folds the log in)
    assert not list(tmp_path.glob("mlflow.db-*")), list(tmp_path.iterdir())
    assert [s for _, s in runs(tmp_path / "mlflow.db")] == ["FINISHED", "FINISHED"]
    said = [err for _, err in outs if "mcq: creating the MLflow store mlflow.db" in err]
    assert len(said) == 1, outs  # the one that created it says so; the other waited for it
    assert _journal_mode(tmp_path / "mlflow.db") == "delete"  # at rest (WAL while commands write)
    shutil.copyfile(tmp_path / "mlflow.db", tmp_path / "copy.db")
    assert len(runs(tmp_path / "copy.db")) == 2


def _journal_mode(db) -> str:
    conn = sqlite3.connect(db)
    try:
        return conn.execute("PRAGMA journal_mode").fetchone()[0]
    finally:
        conn.close()


@pytest.mark.slow  # a real process
def test_a_store_written_by_a_sweep_is_whole_in_its_one_file(tmp_path, template):
    """The two workers of a sweep commit into one SQLite file; it stays in the rollback journal,
    so nothing beside ``mlflow.db`` is needed to copy or read it."""
    db = copy_store(template, tmp_path)
    done = command(tmp_path, "-m", "run.seed=0,1", "run.max_episodes=5", "tracking.figures=false")
    assert done.returncode == 0, done.stderr
    assert [s for _, s in runs(db)] == ["FINISHED", "FINISHED"]
    assert _journal_mode(db) == "delete"
    assert not list(tmp_path.glob("mlflow.db-*"))
