"""Two machines' sweeps against one real ``mlflow server`` on a real PostgreSQL store, read back through the server.

As the README's "Many machines" section sets it up: the server keeps runs in PostgreSQL and
proxies the artifacts (``--artifacts-destination``), the two sweeps run at once from two
folders with ``tracking.uri=http://...``, and every run, with its artifacts, is read back
through the server only. The PostgreSQL server is the studies' test fixture (started by the
test, skipped only where no server binaries exist).
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
import server_support

from mcq.config.masking import masked

pytestmark = pytest.mark.slow


@pytest.fixture
def mlflow_server(tmp_path, postgres_url):  # noqa: F811
    import psycopg2
    from sqlalchemy.engine import make_url

    url = make_url(postgres_url)
    conn = psycopg2.connect(host=url.host, port=url.port, user=url.username, dbname="postgres")
    conn.autocommit = True
    conn.cursor().execute("CREATE DATABASE mlflow_runs")
    conn.close()
    backend = url.set(database="mlflow_runs").render_as_string(hide_password=False)
    server = server_support.start(tmp_path, backend, artifacts=tmp_path / "server-artifacts")
    try:
        yield server.ready()
    finally:
        server.stop()


def test_two_sweeps_at_once_through_one_tracking_server(tmp_path, mlflow_server):
    from mlflow.tracking import MlflowClient

    from mcq.tracking.artifacts import read_episodes

    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    machines = {"a": ("run.seed=0,1", "tracking.figures=false"), "b": ("run.seed=2,3", "tracking.figures=true")}
    procs = []
    for name, (seeds, figures) in machines.items():
        (tmp_path / name).mkdir()
        args = ["-m", seeds, figures, "run.max_episodes=30", "run.snapshot_episodes=[10]"]
        args.append(f"tracking.uri={mlflow_server}")
        procs.append(
            subprocess.Popen(
                [sys.executable, "-m", "mcq", *args],
                cwd=tmp_path / name,
                env=env,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )
        )
    outs = [p.communicate(timeout=240)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    assert not list(tmp_path.glob("*/mlflow.db")) and not list(tmp_path.glob("*/mlruns"))  # nothing stored locally

    client = MlflowClient(mlflow_server)
    runs = client.search_runs([client.get_experiment_by_name("mcq").experiment_id])
    assert sorted(int(r.data.params["run.seed"]) for r in runs) == [0, 1, 2, 3]
    assert {r.info.status for r in runs} == {"FINISHED"}
    for r in runs:
        assert r.info.artifact_uri.startswith("mlflow-artifacts:")  # proxied by the server
        local = client.download_artifacts(r.info.run_id, "episodes.npz", str(tmp_path / r.info.run_id))
        episodes = read_episodes(local)
        assert episodes["reward"].shape == (30,) and np.all(episodes["reward"] <= 0)
        assert r.data.metrics["reward_mean"] == pytest.approx(episodes["reward"].mean())
        figures = {a.path for a in client.list_artifacts(r.info.run_id, "figures")}
        drawn = {f"figures/{n}" for n in ("q_table_evolution.png", "trajectories.png", "reward.png", "epsilon.png")}
        assert drawn <= figures if int(r.data.params["run.seed"]) >= 2 else not figures


SECRET = "S3cretPassw0rd"


def test_a_password_in_the_tracking_uri_is_masked_everywhere_mcq_prints_or_stores_it(tmp_path, postgres_url):
    """A run and a sweep into a PostgreSQL store whose URI carries a password (the server
    trusts its clients, so any password connects), a store that is down, and bad input: the
    password is in no output line, no param, tag or artifact, and no file the commands wrote."""
    import psycopg2
    from mlflow.tracking import MlflowClient
    from sqlalchemy.engine import make_url

    url = make_url(postgres_url)
    conn = psycopg2.connect(host=url.host, port=url.port, user=url.username, dbname="postgres")
    conn.autocommit = True
    conn.cursor().execute("CREATE DATABASE mlflow_secret")
    conn.close()
    uri = f"postgresql+psycopg2://mcq:{SECRET}@{url.host}:{url.port}/mlflow_secret"
    down = f"postgresql+psycopg2://mcq:{SECRET}@127.0.0.1:1/nothing"
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    commands = {
        "run": ["run.max_episodes=5", f"tracking.uri={uri}"],
        "sweep": ["-m", "run.seed=0,1", "run.max_episodes=5", f"tracking.uri={uri}"],
        "down": ["run.max_episodes=5", f"tracking.uri={down}"],
        "bad": ["agent.alpha=7", f"tracking.uri={uri}"],
    }
    outputs = {}
    for name, args in commands.items():
        p = subprocess.run(
            [sys.executable, "-m", "mcq", *args], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300
        )
        outputs[name] = (p.returncode, p.stdout + p.stderr)
    assert [code for code, _ in outputs.values()] == [0, 0, 1, 2], outputs
    for _, text in outputs.values():
        assert SECRET not in text
    assert "mcq:***@" in outputs["run"][1] and "mcq:***@127.0.0.1:1/nothing" in outputs["down"][1]

    client = MlflowClient(uri)
    runs = client.search_runs([client.get_experiment_by_name("mcq").experiment_id])
    assert len(runs) == 3 and {r.info.status for r in runs} == {"FINISHED"}
    for r in runs:
        assert r.data.params["tracking.uri"] == masked(uri)
        assert SECRET not in repr(r.data.params) + repr(r.data.tags)
        config = client.download_artifacts(r.info.run_id, "config.yaml", str(tmp_path / "dl" / r.info.run_id))
        assert SECRET not in open(config).read() and "mcq:***@" in open(config).read()
    written = [f for f in tmp_path.rglob("*") if f.is_file() and "dl" not in f.relative_to(tmp_path).parts]
    assert any(f.name == "multirun.yaml" for f in written)
    assert [f for f in written if SECRET.encode() in f.read_bytes()] == []
