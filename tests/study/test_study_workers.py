"""Studies in real processes on real storage: two commands at once, killed, stalled and interrupted workers.

Trials use the gym engine with small runs so that each takes a fraction of a second: long
enough to be caught mid-trial by a signal, short enough to keep the suite fast. After every
fault one more invocation of the same command must end with the budget held: at least
``n_trials`` COMPLETE + PRUNED, at most ``workers - 1`` more, nothing RUNNING, and exactly one
MLflow child run per finished trial.
"""

from __future__ import annotations

import os
import re
import sqlite3
import time

import pytest
from test_study_support import (
    children,
    load,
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

pytestmark = [pytest.mark.slow, pytest.mark.usefixtures("mlflow_uri")]  # tmp_path/mlflow.db: a copy of a whole store

SLOW = ["engine=gym", "run.max_episodes=30", "study.heartbeat_seconds=1", "study.grace_seconds=3"]


def check_budget(url, mlflow_uri, n, workers, name="tuned-fm0"):
    """The budget as the README states it, and one child run per finished trial."""
    ts = trials(url, name)
    counts = states(ts)
    assert counts.get("RUNNING", 0) == 0, counts
    counted = counts.get("COMPLETE", 0) + counts.get("PRUNED", 0)
    assert n <= counted <= n + workers - 1, counts
    parents, kids = children(mlflow_uri)
    assert len(parents) == 1 and parents[0].info.status in ("FINISHED", "KILLED"), parents
    numbers = sorted(int(r.data.tags["optuna.trial"]) for r in kids)
    assert numbers == sorted(t.number for t in ts if t.state.name != "WAITING")  # once each
    return ts


def distinct(ts) -> bool:
    points = [tuple(sorted(t.params.items())) for t in ts if t.state.name in ("COMPLETE", "PRUNED")]
    return len(set(points)) == len(points)


def start_two_at_once(tmp_path, args):
    """The same command twice at the same instant, into the test's store (made before: the
    ``mlflow_uri`` fixture's copy)."""
    procs = [start_command(tmp_path, args, f"cmd{i}.log") for i in range(2)]
    try:
        codes = [p.wait(timeout=240) for p in procs]
    finally:
        for p in procs:
            signal_group(p, signal.SIGKILL)
    logs = [(tmp_path / f"cmd{i}.log").read_text() for i in range(2)]
    # the logs' own lines, not a list's repr (which pytest cuts short), say why a command failed
    assert codes == [0, 0], "\n".join(
        f"--- command {i}, exit {c}:\n{log[-3000:]}" for i, (c, log) in enumerate(zip(codes, logs))
    )
    return logs


def test_two_commands_started_together_on_sqlite_never_repeat_a_point(tmp_path):
    url = f"sqlite:///{tmp_path / 'optuna.db'}"
    start_two_at_once(tmp_path, study_args(tmp_path, "study.n_trials=12", "engine=gym", "run.max_episodes=30"))
    ts = check_budget(url, f"sqlite:///{tmp_path / 'mlflow.db'}", 12, workers=2)
    assert distinct(ts)
    assert len({t.user_attrs["worker"] for t in ts}) == 2  # both commands took trials
    recorded = [v for k, v in load(url).user_attrs.items() if k.startswith("mcq.sampler_seed.")]
    assert len({v["seed"] for v in recorded}) == len(recorded) == 2  # one seed per process, recorded


def _worker_pids(url) -> set[int]:
    return {
        int(t.user_attrs["worker"].rsplit(":", 1)[1])
        for t in trials(url)
        if t.state.name == "RUNNING" and "worker" in t.user_attrs
    }


def _training(url, pid) -> bool:
    return any(
        t.state.name == "RUNNING" and t.user_attrs.get("worker", "").endswith(f":{pid}") and t.user_attrs.get("seeds")
        for t in trials(url)
    )


def _busy_worker(url, command_pid):
    pids = _worker_pids(url) - {command_pid}
    return next(iter(pids), None)


def test_a_killed_worker_then_a_resume(tmp_path):
    url, mlflow_uri = f"sqlite:///{tmp_path / 'optuna.db'}", f"sqlite:///{tmp_path / 'mlflow.db'}"
    # seeds long enough (80 episodes) that a worker seen in its trial's second seed is still in it
    # a moment later, when it is killed: one killed between two trials would leave nothing stale;
    # and trials enough that the study is far from done when the test acts (4 could end first)
    args = study_args(tmp_path, "study.workers=2", "study.n_trials=10", *SLOW, "run.max_episodes=80")
    proc = start_command(tmp_path, args, "first.log")
    try:
        victim = wait_for(
            lambda: states(trials(url)).get("COMPLETE", 0) >= 1 and _busy_worker(url, proc.pid),
            120,
            "a worker busy with a trial",
            proc,
        )
        stop_mid_trial(url, victim, tmp_path / "optuna.db", proc)
        os.kill(victim, signal.SIGKILL)
        assert proc.wait(timeout=120) == 0, (tmp_path / "first.log").read_text()  # the other worker finished it
    finally:
        signal_group(proc, signal.SIGKILL)
    log = (tmp_path / "first.log").read_text()
    assert "was killed (SIGKILL)" in log
    killed = [
        t for t in trials(url) if t.state.name == "FAIL" and t.user_attrs.get("worker", "").endswith(f":{victim}")
    ]
    assert killed and all("error" not in t.user_attrs for t in killed)  # failed stale, by the heartbeat
    # Then the whole command killed at once (SIGKILL to the group): its trials stay RUNNING...
    done = states(trials(url)).get("COMPLETE", 0)
    proc = start_command(tmp_path, [*args, "study.n_trials=14"], "second.log")
    try:
        wait_for(
            lambda: (n := states(trials(url))).get("COMPLETE", 0) > done and n.get("RUNNING"),
            120,
            "a new complete trial and a running one",
            proc,
        )
    finally:
        signal_group(proc, signal.SIGKILL)
        proc.wait(timeout=30)
    assert states(trials(url)).get("RUNNING")
    # ...until one more invocation of the same command fails them as stale and holds the budget.
    args = [*args, "study.n_trials=14"]
    p = run_command(tmp_path, args)
    assert p.returncode == 0, p.stdout + p.stderr
    ts = check_budget(url, mlflow_uri, 14, workers=2)
    assert distinct(ts)
    retried = [t for t in ts if t.system_attrs.get("failed_trial") in {k.number for k in killed}]
    # A re-run keeps every value its original had; one killed while it was still suggesting
    # them had only some, and its re-run samples the rest.
    assert retried and all(
        next(k for k in killed if k.number == r.system_attrs["failed_trial"]).params.items() <= r.params.items()
        for r in retried
    )


def stop_outside_a_write(pid: int, db, attempts: int = 20) -> None:
    """SIGSTOP ``pid`` at a moment it holds no SQLite write lock.

    Its heartbeat thread writes every second, so a stop may land inside that write; the one
    write lock of the file would then stall every other worker (another fault than the one
    tested). A write transaction opened here proves the lock free, else the process runs on
    briefly and is stopped again.
    """
    for _ in range(attempts):
        os.kill(pid, signal.SIGSTOP)
        conn = sqlite3.connect(db, timeout=1.0, isolation_level=None)
        try:
            conn.execute("BEGIN IMMEDIATE")
            conn.execute("ROLLBACK")
            return
        except sqlite3.OperationalError:
            os.kill(pid, signal.SIGCONT)
            time.sleep(0.1)
        finally:
            conn.close()
    raise AssertionError(f"process {pid} held the write lock of {db} at each of {attempts} stops")


def stop_mid_trial(url, pid: int, db, proc, attempts: int = 10) -> None:
    """SIGSTOP ``pid`` in its trial's second seed, holding no write lock, with the trial RUNNING.

    Seen in its second seed, a worker may still finish that trial before the stop lands (the
    stop waits for the write lock to be free): stopped between two trials, it leaves nothing
    stale, and the fault under test never happens (CI saw that once). So the trial is read
    again while the worker is stopped, and the worker is let go and stopped again until it is
    caught mid-trial.
    """
    for _ in range(attempts):
        wait_for(lambda: _training(url, pid), 60, "the worker in its trial's second seed", proc)
        time.sleep(0.4)  # past the writes that follow a seed, into the next seed's training
        stop_outside_a_write(pid, db)
        if _training(url, pid):  # it cannot move on while stopped
            return
        os.kill(pid, signal.SIGCONT)
    raise AssertionError(f"process {pid} was between two trials at each of {attempts} stops")


def test_a_worker_stopped_past_the_grace_period_drops_its_result_and_goes_on(tmp_path):
    url, mlflow_uri = f"sqlite:///{tmp_path / 'optuna.db'}", f"sqlite:///{tmp_path / 'mlflow.db'}"
    args = study_args(tmp_path, "study.workers=2", "study.n_trials=4", *SLOW, "run.max_episodes=150")
    proc = start_command(tmp_path, args, "run.log")
    try:
        victim = wait_for(
            lambda: states(trials(url)).get("COMPLETE", 0) >= 1 and _busy_worker(url, proc.pid),
            120,
            "a worker busy with a trial",
            proc,
        )
        stop_mid_trial(url, victim, tmp_path / "optuna.db", proc)
        wait_for(lambda: any(t.state.name == "FAIL" for t in trials(url)), 60, "the other worker failing it as stale")
        time.sleep(1)
        os.kill(victim, signal.SIGCONT)
        assert proc.wait(timeout=180) == 0, (tmp_path / "run.log").read_text()
    finally:
        signal_group(proc, signal.SIGCONT)
        signal_group(proc, signal.SIGKILL)
    log = (tmp_path / "run.log").read_text()
    assert log.count("went stale while this worker was stopped") == 1, log
    assert "Traceback" not in log and "stopped:" not in log and "was killed" not in log
    check_budget(url, mlflow_uri, 4, workers=2)


def test_ctrl_c_of_the_group_then_a_resume_holds_the_budget(tmp_path):
    url, mlflow_uri = f"sqlite:///{tmp_path / 'optuna.db'}", f"sqlite:///{tmp_path / 'mlflow.db'}"
    args = study_args(tmp_path, "study.workers=2", "study.n_trials=8", *SLOW)
    proc = start_command(tmp_path, args, "first.log")
    try:
        wait_for(
            lambda: (n := states(trials(url))).get("COMPLETE", 0) >= 2 and n.get("RUNNING"),
            120,
            "two complete trials and a running one",
            proc,
        )
        signal_group(proc, signal.SIGINT)
        assert proc.wait(timeout=60) == 130, (tmp_path / "first.log").read_text()
    finally:
        signal_group(proc, signal.SIGKILL)
    after = trials(url)
    interrupted = [t for t in after if t.state.name == "FAIL"]
    # ended by the signal ("interrupted"), or, where it landed between two trials, failed as stale
    assert interrupted and all((t.user_attrs.get("error") or "interrupted").startswith("interr") for t in interrupted)
    # each queued again (Optuna's retry_history lists every trial of a chain of re-runs): one that
    # went stale earlier in the run, a worker's heartbeat late on a loaded machine, was re-run then
    queued_again = {n for t in after for n in t.system_attrs.get("retry_history", [])}
    assert all(t.number in queued_again for t in interrupted), [(t.number, t.user_attrs) for t in interrupted]
    assert any(t.state.name == "WAITING" for t in after)
    parents, kids = children(mlflow_uri)
    assert parents[0].info.status == "KILLED" and len(kids) == len([t for t in after if t.state.is_finished()])
    # Then SIGTERM to the command alone: it passes it on to its workers and ends the same way.
    done = states(trials(url)).get("COMPLETE", 0)
    proc = start_command(tmp_path, args, "second.log")
    try:
        wait_for(
            lambda: (n := states(trials(url))).get("COMPLETE", 0) > done and n.get("RUNNING"),
            120,
            "a new complete trial and a running one",
            proc,
        )
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 143, (tmp_path / "second.log").read_text()
    finally:
        signal_group(proc, signal.SIGKILL)
    # (a signal that lands while a worker asks or tells may leave that trial RUNNING: it goes stale)
    p = run_command(tmp_path, args)
    assert p.returncode == 0, p.stdout + p.stderr
    check_budget(url, mlflow_uri, 8, workers=2)


def test_a_killed_group_then_a_resume_runs_each_queued_trial_in_one_worker(tmp_path):
    # A grid on SQLite, killed once every point is taken: the resume finds none WAITING, its two
    # workers wait for the killed trials to go stale, and both take the re-queued ones at one moment.
    url, mlflow_uri = f"sqlite:///{tmp_path / 'optuna.db'}", f"sqlite:///{tmp_path / 'mlflow.db'}"
    # seeds long enough (80 episodes) that the last trials run for a while
    args = study_args(tmp_path, "study=paper_grid", "study.workers=2", *SLOW, "run.max_episodes=80")
    proc = start_command(tmp_path, args, "first.log")
    try:
        wait_for(
            lambda: (
                children(mlflow_uri)[0]
                and (n := states(trials(url, "paper_grid-fm0"))).get("RUNNING", 0) >= 2
                and not n.get("WAITING")
            ),
            180,
            "every point taken, two running",
            proc,
        )
    finally:
        signal_group(proc, signal.SIGKILL)
        proc.wait(timeout=30)
    assert states(trials(url, "paper_grid-fm0")).get("RUNNING")
    p = run_command(tmp_path, args)
    assert p.returncode == 0 and own_lines(p.stderr) == [], p.stdout + p.stderr
    assert "Traceback" not in p.stdout + p.stderr and "stopped:" not in p.stdout
    told = re.findall(r"paper_grid-fm0 trial (\d+): ", p.stdout)
    assert told and len(told) == len(set(told)), p.stdout  # no trial run by both workers
    ts = check_budget(url, mlflow_uri, 24, workers=2, name="paper_grid-fm0")
    points = [tuple(sorted(t.params.items())) for t in ts if t.state.name == "COMPLETE"]
    assert len(points) == len(set(points)) == 24  # every point once
    (parent,), _ = children(mlflow_uri)
    assert parent.info.status == "FINISHED"


def _take_a_queued_trial(url, barrier, out) -> None:
    import optuna

    from mcq.study.storage import open_storage

    study = optuna.load_study(study_name="queue", storage=open_storage(url, 1, 3))
    barrier.wait()  # both ask at one instant
    out.put(study._pop_waiting_trial_id())  # what study.ask() does first (Optuna's own method)


def test_two_workers_asking_at_one_instant_on_sqlite_take_distinct_queued_trials(tmp_path):
    import multiprocessing as mp

    import optuna

    from mcq.study.storage import open_storage

    context = mp.get_context("fork")
    for attempt in range(10):  # unserialised, two processes took one trial in about 4 of 10
        url = f"sqlite:///{tmp_path / f'queue{attempt}.db'}"
        storage = open_storage(url, 1, 3)
        study = optuna.create_study(study_name="queue", storage=storage)
        for x in range(3):
            study.enqueue_trial({"x": x})
        storage.engine.dispose()  # no connection crosses the fork
        barrier, out = context.Barrier(2), context.Queue()
        procs = [context.Process(target=_take_a_queued_trial, args=(url, barrier, out)) for _ in range(2)]
        for p in procs:
            p.start()
        taken = [out.get(timeout=60) for _ in procs]
        for p in procs:
            p.join(timeout=60)
        assert [p.exitcode for p in procs] == [0, 0]
        assert None not in taken and len(set(taken)) == 2, (attempt, taken)
