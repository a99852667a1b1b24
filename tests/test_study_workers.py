"""Studies in real worker processes: parallel workers, Ctrl-C, a killed command, resume.

Trials use the gym engine with small runs so that each takes a fraction of a second: long
enough to be caught mid-trial by a signal, short enough to keep the suite fast.
"""

from __future__ import annotations

import pytest
from test_study_support import (
    children,
    run_command,
    signal,
    signal_group,
    start_command,
    states,
    study_args,
    trials,
    wait_for,
)

SLOW = ["engine=gym", "run.max_episodes=40", "study.heartbeat_seconds=1", "study.grace_seconds=2"]


def _check_whole(url, mlflow_uri, n):
    ts = trials(url)
    counts = states(ts)
    assert counts.get("RUNNING", 0) == 0 and counts.get("WAITING", 0) == 0, counts
    assert sum(counts.values()) == n, counts  # complete + pruned + failed == n_trials
    assert sorted(t.number for t in ts) == list(range(n))
    parents, kids = children(mlflow_uri)
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    numbers = [r.data.tags["optuna.trial"] for r in kids]
    assert sorted(numbers, key=int) == [str(i) for i in range(n)]  # one child per trial, none twice
    return ts


@pytest.mark.slow
def test_two_workers_through_ctrl_c_and_a_killed_command_lose_no_trial_and_reach_n_trials(tmp_path):
    url = f"sqlite:///{tmp_path / 'optuna.db'}"
    mlflow_uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    # The interrupted invocations do not track (it is the same study: tracking is not part of
    # what it measures); the last one logs their trials as child runs too.
    args = study_args(tmp_path, "study.workers=2", "study.n_trials=12", *SLOW, tracking=False)

    # Ctrl-C (SIGINT to the command and its workers, as a terminal sends it).
    proc = start_command(tmp_path, args, "first.log")
    try:

        def two_workers_busy():
            ts = trials(url)
            workers = {t.user_attrs.get("worker") for t in ts} - {None}
            return states(ts).get("COMPLETE", 0) >= 2 and states(ts).get("RUNNING") and len(workers) == 2

        wait_for(two_workers_busy, 120, "two complete trials from two worker processes", proc)
        signal_group(proc, signal.SIGINT)
        assert proc.wait(timeout=60) == 130, (tmp_path / "first.log").read_text()
    finally:
        signal_group(proc, signal.SIGKILL)
    after_ctrl_c = trials(url)
    counts = states(after_ctrl_c)
    assert counts.get("RUNNING", 0) == 0 and counts["COMPLETE"] >= 2, counts
    interrupted = [t for t in after_ctrl_c if t.state.name == "FAIL"]
    assert all("interrupted" in t.user_attrs.get("error", "") for t in interrupted)
    done_before = {t.number: t.value for t in after_ctrl_c if t.state.name == "COMPLETE"}

    # A command killed outright (SIGKILL to all its processes): its running trials stay RUNNING...
    proc = start_command(tmp_path, args, "second.log")
    try:
        wait_for(
            lambda: states(trials(url)).get("COMPLETE", 0) > len(done_before) and states(trials(url)).get("RUNNING"),
            120,
            "a new complete trial and a running one",
            proc,
        )
    finally:
        signal_group(proc, signal.SIGKILL)
        proc.wait(timeout=30)
    killed = [t.number for t in trials(url) if t.state.name == "RUNNING"]
    assert killed

    # ...until the same command resumes: stale trials fail, the study reaches n_trials exactly.
    p = run_command(tmp_path, study_args(tmp_path, "study.workers=2", "study.n_trials=12", *SLOW))
    assert p.returncode == 0, p.stdout + p.stderr
    assert "trials/s" in p.stdout and "tracking" in p.stdout
    ts = _check_whole(url, mlflow_uri, 12)
    by_number = {t.number: t for t in ts}
    assert all(by_number[n].value == v for n, v in done_before.items())  # completed trials are kept as they were
    assert all(by_number[n].state.name == "FAIL" for n in killed)
    _, kids = children(mlflow_uri)
    stale = [r for r in kids if int(r.data.tags["optuna.trial"]) in killed]
    assert all(r.info.status == "FAILED" and "heartbeat" in r.data.tags["error"] for r in stale)
