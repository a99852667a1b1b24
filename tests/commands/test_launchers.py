"""Hydra launchers: mcq's forked one and joblib on this machine's cores (real processes, real signals);
Slurm via submitit, composed (no cluster here)."""

import os
import signal
import subprocess
import sys
import time

import pytest
from hydra import compose, initialize_config_dir
from lifecycle_support import (
    LONG_RUN,
    command,
    copy_store,
    runs,
    session_processes,
    signal_and_wait,
    start,
    stop,
    wait_for,
)
from mlflow.tracking import MlflowClient

from mcq.commands.run import main
from mcq.config.schema import CONF_DIR, register_configs


def _hydra(*overrides):
    register_configs()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=list(overrides), return_hydra_config=True).hydra


def test_joblib_launcher_uses_every_core():
    launcher = _hydra("hydra/launcher=joblib").launcher
    assert launcher._target_ == "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher"
    assert launcher.n_jobs == -1 and launcher.prefer == "processes"


@pytest.mark.parametrize("overrides", [[], ["+experiment=exp1"], ["+experiment=exp3"]])
def test_sweeps_and_the_experiments_launch_on_the_forked_launcher(overrides):
    assert _hydra(*overrides).launcher._target_.endswith("forked_launcher.ForkedLauncher")
    assert _hydra(*overrides, "hydra/launcher=basic").launcher._target_.endswith("BasicLauncher")


def test_slurm_launcher_composes_onto_submitit():
    launcher = _hydra("hydra/launcher=slurm", "hydra.launcher.partition=cpu").launcher
    assert launcher._target_ == "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher"
    assert launcher.partition == "cpu" and launcher.cpus_per_task == 1 and launcher.mem_gb == 2
    assert launcher.timeout_min == 60 and launcher.array_parallelism == 64
    assert launcher.submitit_folder.endswith("/.submitit/%j")


@pytest.mark.slow
def test_joblib_sweep_logs_one_finished_run_per_job(tmp_path, mlflow_template):
    uri = f"sqlite:///{copy_store(mlflow_template, tmp_path)}"  # the store exists before two workers open it
    client = MlflowClient(uri)
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    p = subprocess.run(
        [sys.executable, "-m", "mcq", "-m", "hydra/launcher=joblib", "run.seed=range(0,4)", "run.max_episodes=30"]
        + ["tracking.figures=false", f"tracking.uri={uri}"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    runs = client.search_runs([client.get_experiment_by_name("mcq").experiment_id])
    assert sorted(r.data.params["run.seed"] for r in runs) == ["0", "1", "2", "3"]
    assert {r.info.status for r in runs} == {"FINISHED"}
    assert all({"episodes.npz", "config.yaml"} <= {a.path for a in client.list_artifacts(r.info.run_id)} for r in runs)


def _sweep(cwd, uri, launcher, monkeypatch, capsys):
    """A sweep of five seeds run by ``mcq.commands.run.main`` in this process, as ``python -m mcq -m`` runs it
    (the forked launcher forks its workers from here); returns its output and its runs by seed."""
    monkeypatch.chdir(cwd)
    args = ["-m", "run.seed=range(0,5)", f"hydra/launcher={launcher}", "run.max_episodes=40", "tracking.figures=false"]
    assert main([*args, f"tracking.uri={uri}"]) == 0, capsys.readouterr().err
    client = MlflowClient(uri)
    found = client.search_runs([client.get_experiment_by_name("mcq").experiment_id])
    return capsys.readouterr().out, {r.data.params["run.seed"]: r for r in found}


@pytest.mark.slow
def test_a_forked_sweep_logs_what_the_basic_launcher_logs(tmp_path, mlflow_template, monkeypatch, capsys):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    uris = {k: f"sqlite:///{copy_store(mlflow_template, tmp_path / k)}" for k in ("basic", "forked")}
    _, basic = _sweep(tmp_path / "basic", uris["basic"], "basic", monkeypatch, capsys)
    out, forked = _sweep(tmp_path / "forked", uris["forked"], "forked", monkeypatch, capsys)
    assert sorted(forked) == ["0", "1", "2", "3", "4"] and {r.info.status for r in forked.values()} == {"FINISHED"}
    assert len({r.data.tags["mcq.pid"] for r in forked.values()}) == 2  # two workers (the launching process warms them)
    assert {r.data.tags["mcq.pid"] for r in basic.values()} == {str(os.getpid())}

    def untimed(run):
        return {k: v for k, v in run.data.metrics.items() if not k.endswith(("seconds", "per_second"))}

    assert all(untimed(run) == untimed(forked[seed]) for seed, run in basic.items())
    assert "sweep of 5 jobs" in out and "5 FINISHED, 0 FAILED, 0 KILLED" in out


@pytest.mark.slow
@pytest.mark.parametrize("to_group", [True, False], ids=["ctrl-c to the group", "sigterm to the launcher"])
def test_a_signal_ends_every_workers_run_killed_and_leaves_no_worker(tmp_path, mlflow_template, to_group):
    db = copy_store(mlflow_template, tmp_path)
    proc = start(tmp_path, "-m", "hydra/launcher=forked", *LONG_RUN, "run.max_episodes=5,3000000,3000000")
    try:
        wait_for(lambda: sorted(s for _, s in runs(db)) == ["FINISHED", "RUNNING", "RUNNING"], proc=proc)
        time.sleep(1.0)  # into the kernel's chunks
        if to_group:
            _, err = signal_and_wait(proc, signal.SIGINT)
        else:
            os.kill(proc.pid, signal.SIGTERM)  # a scheduler's signal reaches the launching process only
            _, err = proc.communicate(timeout=60)
    finally:
        stop(proc)
    assert proc.returncode == (130 if to_group else 143), err
    assert "Traceback" not in err, err
    statuses = dict(runs(db))
    assert sorted(statuses.values()) == ["FINISHED", "KILLED", "KILLED"]
    killed = [r for r, s in statuses.items() if s == "KILLED"]
    assert all(r in err for r in killed) and "marked KILLED in MLflow" in err
    with pytest.raises(ProcessLookupError):  # no worker outlived the launcher
        os.killpg(proc.pid, 0)


@pytest.mark.parametrize(
    "launcher, head",
    [
        (
            "forked",
            "mcq: error: job 0 (run.seed=0 run.max_episodes=5 tracking.enabled=False) failed: FileNotFoundError",
        ),
        ("basic", "mcq: error: the sweep's launcher failed: FileNotFoundError"),
    ],
)
@pytest.mark.slow  # a real process
def test_a_job_that_fails_by_an_error_stops_the_sweep_with_one_line_naming_it(tmp_path, launcher, head):
    """Not bad input and not a store fault: a job whose output folder cannot be made."""
    done = command(
        tmp_path,
        "-m",
        "run.seed=0,1,2",
        "run.max_episodes=5",
        "tracking.enabled=false",
        "hydra.sweep.subdir=/proc/mcq-${hydra.job.num}",  # no folder can be made in /proc
        f"hydra/launcher={launcher}",
    )
    assert done.returncode == 1, done.stderr
    [line] = done.stderr.strip().splitlines()
    assert line.startswith(head) and line.endswith("No such file or directory: '/proc/mcq-0'")


@pytest.mark.slow
def test_sigterm_to_a_joblib_sweep_ends_its_workers_runs_killed(tmp_path, mlflow_template):
    """joblib kills its workers outright when the command is interrupted; the command then ends
    their runs KILLED itself and names them, and no process outlives it."""
    db = copy_store(mlflow_template, tmp_path)
    proc = start(tmp_path, "-m", "hydra/launcher=joblib", "run.seed=0,1", *LONG_RUN)
    try:
        wait_for(lambda: [s for _, s in runs(db)] == ["RUNNING", "RUNNING"], proc=proc)
        os.kill(proc.pid, signal.SIGTERM)  # the command alone, as kill or a scheduler would
        _, err = proc.communicate(timeout=120)
    finally:
        stop(proc)
    assert proc.returncode == 143, err
    ids = [r for r, _ in runs(db)]
    assert [s for _, s in runs(db)] == ["KILLED", "KILLED"]
    last = err.strip().splitlines()[-1]
    assert last.startswith("mcq: interrupted by SIGTERM; run ") and all(i in last for i in ids)
    wait_for(lambda: session_processes(proc.pid) == [], timeout=60)
