"""One invocation of a study: create or resume it, run its workers, end with its table.

Re-running the same command resumes: the study is found by name in the storage
(``load_if_exists``), ``n_trials`` counts all of its trials, and the MLflow parent run is the
one the study recorded. A resumed study must measure the same thing it measured before
(same run config, space, seeds, objective: its fingerprint), else the command refuses, since
mixing two measurements in one study would make its best trial meaningless.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass

from mcq.settings import ConfigError, Settings
from mcq.study.definition import StudyDefinition, study_name
from mcq.study.options import StudyOptions

__all__ = ["StudyRun", "open_study", "run_study"]

EXIT_FAILED = 1
EXIT_INTERRUPTED = 130


@dataclass
class StudyRun:
    """What one invocation did, with the figures the speed note needs."""

    study_name: str
    exit_code: int
    workers: int
    trials_run: int
    wall_seconds: float
    worker_seconds: float
    tracking_seconds_serial: float
    """Tracking that the study waited for: final metrics and figures, missing child runs, and
    with one (in-process) worker also the parent run and every child run."""
    tracking_seconds_overlapped: float
    """Tracking done in this process while worker processes trained: opening the parent run
    during their start-up, then the child runs (it costs them CPU, not waiting)."""
    baseline_seconds: float
    parent_run_id: str | None

    @property
    def tracking_share(self) -> float:
        """Share of the wall time the study waited for tracking."""
        return self.tracking_seconds_serial / self.wall_seconds if self.wall_seconds > 0 else 0.0


def open_study(
    url: str, options: StudyOptions, defn: StudyDefinition, settings: Settings, run_cfg: dict, raw_study: dict
):
    """The Optuna study, created or loaded; refuses one that measures something else."""
    import optuna

    from mcq.study.pruner import build_pruner
    from mcq.study.sampler import build_sampler
    from mcq.study.storage import open_storage, shown_url
    from mcq.study.trial_budget import StudyLock

    storage = open_storage(url, options.heartbeat_seconds, options.grace_seconds)
    name = options.name or study_name(defn.definition, settings)
    lock = StudyLock(url, name)
    fingerprint = defn.fingerprint(run_cfg, raw_study)
    with lock.hold():
        study = optuna.create_study(
            study_name=name,
            storage=storage,
            direction="minimize",
            load_if_exists=True,
            sampler=build_sampler(defn),
            pruner=build_pruner(defn),
        )
        found = study.user_attrs.get("mcq.fingerprint")
        if found is None:
            study.set_user_attr("mcq.fingerprint", fingerprint)
            study.set_user_attr("mcq.definition", defn.definition)
            study.set_user_attr("mcq.modality", settings.modality.label)
            study.set_user_attr("mcq.run_config", json.loads(json.dumps(run_cfg, default=str)))
            study.set_user_attr("mcq.objective", defn.describe_objective(settings))
            study.set_user_attr("mcq.seeds", list(defn.seeds))
        elif found != fingerprint:
            raise ConfigError(
                "study.name",
                name,
                f"a study of that name in {shown_url(url)} measures another run config, space, seeds or objective "
                f"(fingerprint {found}, this command {fingerprint}); "
                "resume it with its own config or choose another study.name",
            )
    return study, storage, lock


def _say(line: str) -> None:
    print(line, flush=True)  # progress lines must show while workers run, also through a pipe


def run_study(
    run_cfg: dict, raw_study: dict, defn: StudyDefinition, options: StudyOptions, settings: Settings, echo=_say
) -> StudyRun:
    from mcq.study.baseline import evaluate_baseline
    from mcq.study.heartbeat import fail_stale
    from mcq.study.storage import resolve_url, shown_url
    from mcq.study.summary import best_trial, state_counts, summary_table
    from mcq.study.trial_budget import counted_trials
    from mcq.study.worker import WorkerJob, _quiet, run_workers
    from mcq.tracking import run_tags

    _quiet()
    started = time.perf_counter()
    url = resolve_url(options.storage)
    study, storage, lock = open_study(url, options, defn, settings, run_cfg, raw_study)
    fail_stale(study, storage, options.grace_seconds)
    before = counted_trials(study)
    finished_before = sum(n for k, n in state_counts(study).items() if k in ("COMPLETE", "PRUNED", "FAIL"))
    tracking = settings.tracking if settings.tracking.enabled else None

    todo = max(0, defn.n_trials - before)
    echo(
        f"mcq.study: {study.study_name}: {before} of {defn.n_trials} trials already in {shown_url(url)}; "
        f"running up to {todo} more with {options.workers} worker(s)"
    )
    job = WorkerJob(
        study_name=study.study_name,
        storage_url=url,
        heartbeat_seconds=options.heartbeat_seconds,
        grace_seconds=options.grace_seconds,
        definition=defn,
        run_cfg=run_cfg,
        trials_before=before,
    )
    child_tags = {k: v for k, v in run_tags(settings, settings.engine).items() if k != "engine"}
    tr = _Tracking(tracking, study, defn, raw_study, run_cfg, settings, shown_url(url), child_tags, url, echo)
    stats = []
    interrupted = False
    try:
        if todo:
            stats = run_workers(job, options.workers, echo, tick=tr.tick, on_start=tr.start)
        else:
            tr.start()
        interrupted = any(s.interrupted for s in stats)
        errors = [s.error for s in stats if s.error]
        for e in errors:
            echo(f"mcq.study: a worker stopped: {e.strip().splitlines()[0]}")
        if not interrupted:
            _wait_for_running(study, storage, options, echo)
    except KeyboardInterrupt:
        interrupted, errors = True, []

    baseline, baseline_seconds = None, 0.0
    if options.evaluate_baseline and not interrupted:
        t0 = time.perf_counter()
        echo("mcq.study: evaluating the paper's parameters on the same seeds (stored in the study once done)")
        try:
            with lock.hold():
                baseline = evaluate_baseline(study, defn, run_cfg)
        except KeyboardInterrupt:
            interrupted = True
        baseline_seconds = time.perf_counter() - t0

    counts = state_counts(study)
    finished = counts["COMPLETE"] + counts["PRUNED"] + counts["FAIL"]
    table = summary_table(study, defn, settings, baseline)
    echo(table)

    trials_run = finished - finished_before  # includes a killed worker's trials, which it cannot report
    worker_seconds = sum(s.seconds for s in stats)
    # Child runs are logged by this process while the workers train (in-process: between trials).
    track_children = tr.children_seconds()
    parts, parent, feed = tr.parts, tr.parent, tr.feed
    # A worker that died is reported, but the others carried the study to n_trials: success.
    code = EXIT_INTERRUPTED if interrupted else (EXIT_FAILED if finished < defn.n_trials else 0)
    if tracking is not None and parent:
        from mcq.study.tracking import finish_parent, log_missing_trials

        t0 = time.perf_counter()
        with lock.hold():  # two commands ending together must not both log a missing trial
            log_missing_trials(feed.logger, study)
        parts["sync"] = time.perf_counter() - t0
        wall = time.perf_counter() - started
        best = best_trial(study)
        metrics = {
            "n_complete": counts["COMPLETE"],
            "n_pruned": counts["PRUNED"],
            "n_failed": counts["FAIL"],
            "n_trials": finished,
            "wall_seconds": wall,
            "trials_run": trials_run,
            "trials_per_second": trials_run / wall if wall > 0 else 0.0,
            "tracking_seconds_children": track_children,
            "tracking_seconds_parent": parts["open"],
            "worker_seconds": worker_seconds,
            "baseline_seconds": baseline_seconds,
        }
        tags = {}
        if best is not None:
            metrics["best_value"] = best.value
            tags["best_trial"] = best.number
            tags.update({f"best.{k}": v for k, v in defn.space.from_optuna(best.params).items()})
        if baseline is not None:
            metrics["paper_value"] = baseline.value
        texts = {
            "summary.txt": table + "\n",
            "best.json": json.dumps(_best_dict(study, defn, baseline), indent=2, default=str),
        }
        status = "KILLED" if interrupted else ("FAILED" if code else "FINISHED")
        t1 = time.perf_counter()
        figures = not interrupted and getattr(tracking, "figures", True)  # tracking.figures=false skips them
        try:
            finish_parent(tracking, parent, study, metrics, tags, texts, figures=figures, status=status)
        except KeyboardInterrupt:  # never leave the parent RUNNING
            from mlflow.tracking import MlflowClient

            MlflowClient(tracking_uri=tracking.uri).set_terminated(parent, status="KILLED")
            raise
        parts["final"] = time.perf_counter() - t1 + (t1 - t0 - parts["sync"])

    in_process = options.workers == 1
    serial = parts["sync"] + parts["final"] + ((parts["open"] + track_children) if in_process else 0.0)
    overlapped = 0.0 if in_process else parts["open"] + track_children

    wall = time.perf_counter() - started
    run = StudyRun(
        study.study_name,
        code,
        options.workers,
        trials_run,
        wall,
        worker_seconds,
        serial,
        overlapped,
        baseline_seconds,
        parent,
    )
    per_s = trials_run / wall if wall > 0 else 0.0
    echo(
        f"mcq.study: {trials_run} trials in {wall:.1f} s ({per_s:.2f} trials/s) with {options.workers} worker(s); "
        f"paper baseline {baseline_seconds:.1f} s"
    )
    if parent:
        echo(
            f"mcq.study: tracking: parent run {parts['open']:.1f} s, {feed.count} child runs {track_children:.1f} s, "
            f"missing child runs {parts['sync']:.1f} s, final metrics and figures {parts['final']:.1f} s; "
            f"the study waited {serial:.1f} s for it ({100 * run.tracking_share:.1f}% of the wall time)"
            + (f", the rest ({overlapped:.1f} s) ran beside the workers" if overlapped else "")
        )
    if interrupted:
        echo("mcq.study: interrupted; completed trials are kept: re-run the same command to resume")
    elif code == 0 and parent:
        echo(f"mcq.study: open the UI with: mlflow ui --backend-store-uri {tracking.uri}")
    lock.close()
    return run


class _Tracking:
    """The command's MLflow side: the parent run (opened while the workers start) and the child-run feed."""

    def __init__(self, tracking, study, defn, raw_study, run_cfg, settings, storage_shown, child_tags, url, echo):
        self.tracking, self.study, self.defn = tracking, study, defn
        self.raw_study, self.run_cfg, self.settings = raw_study, run_cfg, settings
        self.storage_shown, self.child_tags, self.url, self.echo = storage_shown, child_tags, url, echo
        self.parts = {"open": 0.0, "sync": 0.0, "final": 0.0}  # the command's tracking, for the speed note
        self.parent = None
        self.feed = None
        self._feed_init = 0.0

    def start(self) -> None:
        if self.tracking is None:
            return
        from mcq.study.tracking import ChildRuns, TrialLogger, open_parent
        from mcq.study.trial_budget import StudyLock

        t0 = time.perf_counter()
        # Its own lock: two commands starting together share one parent, and workers claiming
        # trials under the study lock meanwhile are not held up.
        lock = StudyLock(self.url, self.study.study_name + "/mlflow-parent")
        try:
            with lock.hold():
                self.parent, _ = open_parent(
                    self.tracking,
                    self.study,
                    self.defn,
                    self.raw_study,
                    self.run_cfg,
                    self.settings,
                    self.storage_shown,
                )
        finally:
            lock.close()
        logger = TrialLogger(self.tracking, self.parent, self.study.study_name, self.defn.space, self.child_tags)
        self.feed = ChildRuns(logger, self.study)
        self._feed_init = logger.seconds
        self.parts["open"] = time.perf_counter() - t0
        self.echo(
            f"mcq.study: MLflow parent run {self.parent} in experiment '{self.tracking.experiment}' "
            f"at {self.tracking.uri}"
        )

    def tick(self, pids) -> None:
        if self.feed is not None:
            self.feed.poll(pids)

    def children_seconds(self) -> float:
        return self.feed.logger.seconds - self._feed_init if self.feed else 0.0


def _wait_for_running(study, storage, options: StudyOptions, echo) -> None:
    """Wait for trials still running elsewhere; a dead worker's becomes stale after the grace period."""
    from optuna.trial import TrialState

    from mcq.study.heartbeat import fail_stale

    said = False
    while True:
        fail_stale(study, storage, options.grace_seconds)
        running = study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
        if not running:
            return
        if not said:
            echo(
                f"mcq.study: waiting for {len(running)} trial(s) still running (on other workers, or stale ones "
                f"that fail after study.grace_seconds={options.grace_seconds})"
            )
            said = True
        time.sleep(min(1.0, options.heartbeat_seconds))


def _best_dict(study, defn: StudyDefinition, baseline) -> dict:
    from mcq.study.summary import best_trial

    best = best_trial(study)
    out = {"study": study.study_name}
    if best is not None:
        out["best"] = {
            "trial": best.number,
            "value": best.value,
            "params": defn.space.from_optuna(best.params),
            "seeds": [best.user_attrs.get(f"seed.{s}") for s in defn.seeds],
        }
    if baseline is not None:
        out["paper"] = baseline.to_attr()
    return out
