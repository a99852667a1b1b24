"""MLflow for a study: one parent run per study, one nested child run per trial.

Per trial the cost must stay small next to training (a study's wall time must not be spent
tracking), so a child run is written once, after its trial ended, in three calls: create (with
its tags), one batch (params, per-seed metrics), terminate. The command's own process writes
them (:class:`ChildRuns`, polling the storage while its workers train): the workers never
import MLflow (2 s of CPU each) and never wait on its database. Nothing is written while a
trial trains, so a killed worker leaves no RUNNING child behind; trials that no live command
will log (a killed worker's, a stale one) are logged by :func:`log_missing_trials` when an
invocation ends. The parent run's id is kept in the Optuna study, so every invocation and
every machine that resumes the study logs into the same parent.

Uses ``MlflowClient`` only, as :mod:`mcq.tracking` does: no global active run.
"""

from __future__ import annotations

import hashlib
import os
import re
import socket
import time
import warnings
from datetime import datetime

from mcq.settings import Settings, TrackingSettings, flatten
from mcq.study.definition import StudyDefinition
from mcq.study.search_space import SearchSpace
from mcq.tracking import experiment_id, run_tags

__all__ = [
    "mlflow_name",
    "TrialLogger",
    "ChildRuns",
    "concurrent_sqlite",
    "open_parent",
    "log_missing_trials",
    "finish_parent",
    "study_figures",
]

_PARAM_BATCH = 100
_STATUS = {"COMPLETE": "FINISHED", "PRUNED": "FINISHED", "FAIL": "FAILED"}


def mlflow_name(label: str) -> str:
    """MLflow names allow only word characters and ``./- :``: ``agent.q_init[1]`` -> ``agent.q_init.1``."""
    return re.sub(r"[^\w./\- :]", "_", label.replace("[", ".").replace("]", ""))


def _ms(dt: datetime | None) -> int | None:
    return int(dt.timestamp() * 1000) if dt is not None else None


def _parent_attr(tracking: TrackingSettings) -> str:
    key = hashlib.sha256(f"{tracking.uri}|{tracking.experiment}".encode()).hexdigest()[:12]
    return f"mlflow_parent_run.{key}"


class TrialLogger:
    """Writes a finished trial as a child run; ``seconds`` is the time it has spent doing so."""

    def __init__(self, tracking: TrackingSettings, parent_run_id: str, study_name: str, space: SearchSpace, tags: dict):
        from mlflow.tracking import MlflowClient

        started = time.perf_counter()
        self.client = MlflowClient(tracking_uri=tracking.uri)
        self.experiment = experiment_id(self.client, tracking.experiment, tracking.uri)
        self.parent = parent_run_id
        self.study_name = study_name
        self.space = space
        self.tags = tags
        self.seconds = time.perf_counter() - started

    def log(self, trial) -> None:
        from mlflow.entities import Metric, Param, RunTag

        started = time.perf_counter()
        state = trial.state.name
        tags = {
            **self.tags,
            "mlflow.parentRunId": self.parent,
            "optuna.study": self.study_name,
            "optuna.trial": str(trial.number),
            "optuna.state": state,
        }
        attrs = trial.user_attrs
        if attrs.get("error"):
            tags["error"] = str(attrs["error"])[:5000]
        elif state == "FAIL":
            tags["error"] = "no heartbeat within the grace period: its worker was killed or lost"
        if attrs.get("worker"):
            tags["worker"] = str(attrs["worker"])
        run = self.client.create_run(
            self.experiment,
            start_time=_ms(trial.datetime_start),
            tags=tags,
            run_name=f"{self.study_name}-t{trial.number:04d}",
        )
        run_id = run.info.run_id
        ts = _ms(trial.datetime_complete) or int(time.time() * 1000)
        params = [Param(mlflow_name(k), str(v)) for k, v in self.space.from_optuna(trial.params).items()]
        metrics = []
        seeds = sorted((v for k, v in attrs.items() if k.startswith("seed.")), key=lambda r: r["seed"])
        for r in seeds:
            step = int(r["seed"])
            metrics += [
                Metric("seed_episodes_to_solve", float(r["value"]), ts, step),
                Metric("seed_solved", 1.0 if r["solved"] else 0.0, ts, step),
                Metric("seed_max_win_streak", float(r["max_win_streak"]), ts, step),
                Metric("seed_train_seconds", float(r["train_seconds"]), ts, step),
            ]
        metrics.append(Metric("seeds_done", float(len(seeds)), ts, 0))
        if trial.value is not None:
            metrics.append(Metric("objective", float(trial.value), ts, 0))
        self.client.log_batch(
            run_id, metrics=metrics, params=params, tags=[RunTag("engine", seeds[0]["engine"])] if seeds else []
        )
        self.client.set_terminated(run_id, status=_STATUS.get(state, "FAILED"), end_time=ts)
        self.seconds += time.perf_counter() - started


def concurrent_sqlite(uri: str) -> None:
    """Put a SQLite MLflow store in WAL mode before several worker processes write to it.

    In SQLite's default rollback-journal mode two processes that log child runs at once wait
    for each other's locks and fsyncs: ~170 ms per child run instead of ~20 ms in WAL mode,
    which turned a 100-trial study's wall time into mostly tracking. WAL is a property of the
    database file (it stays on, and MLflow and ``mlflow ui`` work with it unchanged); it needs
    the file on a local disk, which a SQLite store is anyway.
    """
    import sqlite3
    from urllib.parse import urlparse

    if urlparse(uri).scheme != "sqlite":
        return
    path = uri[len("sqlite:///") :]
    if not path or path == ":memory:":
        return
    conn = sqlite3.connect(path, timeout=60)
    try:
        conn.execute("PRAGMA journal_mode=WAL")
    finally:
        conn.close()


def open_parent(
    tracking: TrackingSettings,
    study,
    defn: StudyDefinition,
    raw_study: dict,
    run_cfg: dict,
    settings: Settings,
    storage_shown: str,
) -> tuple[str, bool]:
    """The study's parent run, created or reopened (RUNNING); returns (run id, created).

    Call it under the study lock, so that two invocations starting together share one parent.
    """
    import yaml
    from mlflow.entities import Param
    from mlflow.exceptions import MlflowException
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=tracking.uri)  # creates a new store's tables first
    concurrent_sqlite(tracking.uri)
    attr = _parent_attr(tracking)
    run_id = study.user_attrs.get(attr)
    tags = {
        **run_tags(settings, "study"),
        "mcq.kind": "study",
        "optuna.study": study.study_name,
        "optuna.storage": storage_shown,
        "study.definition": defn.definition,
        "study.sampler": defn.sampler.name,
        "study.pruner": defn.pruner.name,
        "study.n_trials": str(defn.n_trials),
    }
    if run_id:
        try:
            client.get_run(run_id)
        except MlflowException:
            run_id = None
    if run_id:
        client.update_run(run_id, status="RUNNING")
        for k, v in tags.items():
            client.set_tag(run_id, k, v)
        return run_id, False
    exp = experiment_id(client, tracking.experiment, tracking.uri)
    run = client.create_run(exp, run_name=study.study_name, tags=tags)
    run_id = run.info.run_id
    params = {**{f"study.{k}": v for k, v in flatten(_plain_definition(raw_study)).items()}, **flatten(run_cfg)}
    items = [Param(mlflow_name(k), _value(v)[:6000]) for k, v in params.items()]
    for i in range(0, len(items), _PARAM_BATCH):
        client.log_batch(run_id, params=items[i : i + _PARAM_BATCH])
    client.log_text(run_id, yaml.safe_dump(_plain_definition(raw_study), sort_keys=False), "study.yaml")
    client.log_text(run_id, yaml.safe_dump(run_cfg, sort_keys=False), "config.yaml")
    study.set_user_attr(attr, run_id)
    return run_id, True


def _plain_definition(raw: dict) -> dict:
    from mcq.study.definition import DEFINITION_KEYS

    return {k: raw[k] for k in DEFINITION_KEYS if k in raw}


def _value(v) -> str:
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(str(x) for x in v) + "]"
    return str(v)


def _logged_trials(logger: TrialLogger) -> set[int]:
    client = logger.client
    have: set[int] = set()
    token = None
    while True:
        page = client.search_runs(
            [logger.experiment],
            filter_string=f"tags.`mlflow.parentRunId` = '{logger.parent}'",
            max_results=1000,
            page_token=token,
        )
        have.update(int(r.data.tags["optuna.trial"]) for r in page if r.data.tags.get("optuna.trial", "").isdigit())
        token = page.token
        if not token:
            break
    return have


def _stale(trial) -> bool:
    """Failed by a heartbeat check, not by its own worker (which records an error)."""
    return trial.state.name == "FAIL" and "error" not in trial.user_attrs


class ChildRuns:
    """Logs each trial that this command's workers finish as a child run, exactly once.

    Only this command's own trials (their ``command`` attribute), and never a stale one: those
    are left to :func:`log_missing_trials`, which runs under the study lock, so that two
    commands (two machines, or two on one machine) never both log one trial.
    """

    def __init__(self, logger: TrialLogger, study):
        self.logger = logger
        self.study = study
        self.logged = _logged_trials(logger)
        self.count = 0
        """Child runs logged by this feed (this invocation)."""
        self.me = f"{socket.gethostname()}:{os.getpid()}"

    def poll(self, pids=None) -> int:
        from optuna.trial import TrialState

        n = 0
        for t in self.study.get_trials(
            deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL)
        ):
            if t.number in self.logged or t.user_attrs.get("command") != self.me or _stale(t):
                continue
            self.logger.log(t)
            self.logged.add(t.number)
            n += 1
        self.count += n
        return n


def _alive_here(command: str, host: str) -> bool:
    """Whether ``host:pid`` names a live process on this machine."""
    try:
        os.kill(int(command.rsplit(":", 1)[1]), 0)
    except (ValueError, ProcessLookupError):
        return False
    except PermissionError:  # exists, another user's
        return True
    return True


def log_missing_trials(logger: TrialLogger, study) -> int:
    """Log the finished trials no live command will log; returns how many. Hold the study lock.

    That is a stale trial, a trial whose worker never started, this command's own, or one whose
    command ran on this machine and is gone (killed or interrupted). A live command's trials,
    and a remote machine's (whose command may still be about to log them), are left to it.
    """
    from optuna.trial import TrialState

    have = _logged_trials(logger)
    host = socket.gethostname()
    me = f"{host}:{os.getpid()}"
    n = 0
    for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL)):
        if t.number in have:
            continue
        command = t.user_attrs.get("command")
        orphan = command is None or command == me or (command.startswith(host + ":") and not _alive_here(command, host))
        if _stale(t) or orphan:
            logger.log(t)
            n += 1
    return n


def study_figures(study) -> dict:
    """Optuna's own matplotlib figures of the study; a figure that cannot be drawn yet is skipped."""
    import matplotlib

    matplotlib.use("Agg")
    import numpy as np
    import optuna.visualization.matplotlib as ovm
    from optuna.exceptions import ExperimentalWarning

    out = {}
    for name, fn in (
        ("optimization_history", ovm.plot_optimization_history),
        ("param_importances", ovm.plot_param_importances),
        ("slice", ovm.plot_slice),
    ):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ExperimentalWarning)
            warnings.simplefilter("ignore", UserWarning)
            try:
                ax = fn(study)
            except Exception as exc:  # e.g. importances need two complete trials
                out[name] = exc
                continue
            fig = np.atleast_1d(ax).flat[0].figure
            if name != "slice":  # the slice plot places its own colour bar; a re-layout would cover a panel
                fig.set_size_inches(max(fig.get_size_inches()[0], 8), max(fig.get_size_inches()[1], 5))
                fig.tight_layout()
        out[name] = fig
    return out


def finish_parent(
    tracking: TrackingSettings,
    run_id: str,
    study,
    metrics: dict[str, float],
    tags: dict[str, str],
    texts: dict[str, str],
    figures: bool,
    status: str,
) -> None:
    """Final numbers, best parameters, tables and Optuna's figures of the parent run; then close it."""
    import matplotlib.pyplot as plt
    from mlflow.entities import Metric, RunTag
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=tracking.uri)
    ts = int(time.time() * 1000)
    client.log_batch(
        run_id,
        metrics=[Metric(k, float(v), ts, 0) for k, v in metrics.items()],
        tags=[RunTag(mlflow_name(k), str(v)[:5000]) for k, v in tags.items()],
    )
    for name, text in texts.items():
        client.log_text(run_id, text, name)
    if figures:
        for name, fig in study_figures(study).items():
            if isinstance(fig, Exception):
                client.set_tag(run_id, f"figure_skipped.{name}", str(fig)[:500])
                continue
            client.log_figure(run_id, fig, f"figures/{name}.png")
            plt.close(fig)
    client.set_terminated(run_id, status=status)
