"""Hydra launchers: joblib on this machine's cores (real processes); Slurm via submitit, composed (no cluster here)."""

import os
import subprocess
import sys

import pytest
from hydra import compose, initialize_config_dir
from mlflow.tracking import MlflowClient

from mcq.entry import CONF_DIR
from mcq.settings import register_configs


def _hydra(*overrides):
    register_configs()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=list(overrides), return_hydra_config=True).hydra


def test_joblib_launcher_uses_every_core():
    launcher = _hydra("hydra/launcher=joblib").launcher
    assert launcher._target_ == "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher"
    assert launcher.n_jobs == -1 and launcher.prefer == "processes"


def test_slurm_launcher_composes_onto_submitit():
    launcher = _hydra("hydra/launcher=slurm", "hydra.launcher.partition=cpu").launcher
    assert launcher._target_ == "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher"
    assert launcher.partition == "cpu" and launcher.cpus_per_task == 1 and launcher.mem_gb == 2
    assert launcher.timeout_min == 60 and launcher.array_parallelism == 64
    assert launcher.submitit_folder.endswith("/.submitit/%j")


@pytest.mark.slow
def test_joblib_sweep_logs_one_finished_run_per_job(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    client = MlflowClient(uri)
    client.search_experiments()  # the store exists before two workers open it (its creation lock is issue 9's)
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
