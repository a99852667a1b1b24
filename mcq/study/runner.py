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
    tracking_seconds_main: float
    tracking_seconds_workers: float
    baseline_seconds: float
    parent_run_id: str | None

    @property
    def tracking_share(self) -> float:
        """Share of the wall time spent tracking: the command's own, plus the workers' spread over them."""
        if self.wall_seconds <= 0:
            return 0.0
        return (self.tracking_seconds_main + self.tracking_seconds_workers / self.workers) / self.wall_seconds


def open_study(url: str, options: StudyOptions, defn: StudyDefinition, settings: Settings, run_cfg: dict, raw_study: dict):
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
            study_name=name, storage=storage, direction="minimize", load_if_exists=True,
            sampler=build_sampler(defn), pruner=build_pruner(defn),
        )
        found = study.user_attrs.get("mcq.fingerprint")
        if found is None:
            study.set_user_attr("mcq.fingerprint", fingerprint)
            study.set_user_attr("mcq.definition", defn.definition)
            study.set_user_attr("mcq.modality", settings.modality.label)
            study.set_user_attr("mcq.run_config", json.loads(json.dumps(run_cfg, default=str)))
            study.set_user_attr("mcq.objective", defn.describe_objective(settings))
        elif found != fingerprint:
            raise ConfigError(
                "study.name", name,
                f"a study of that name in {shown_url(url)} measures another run config, space, seeds or objective "
                f"(fingerprint {found}, this command {fingerprint}); resume it with its own config or choose another study.name",
            )
    return study, storage, lock


def run_study(
    run_cfg: dict, raw_study: dict, defn: StudyDefinition, options: StudyOptions, settings: Settings, echo=print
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
    fail_stale(study)
    before = counted_trials(study)
    finished_before = sum(n for k, n in state_counts(study).items() if k in ("COMPLETE", "PRUNED", "FAIL"))
    tracking = settings.tracking if settings.tracking.enabled else None

    track_main = 0.0
    parent = None
    if tracking is not None:
        from mcq.study.tracking import open_parent

        t0 = time.perf_counter()
        with lock.hold():
            parent, created = open_parent(tracking, study, defn, raw_study, run_cfg, settings, shown_url(url))
        track_main += time.perf_counter() - t0
    todo = max(0, defn.n_trials - before)
    echo(
        f"mcq.study: {study.study_name}: {before} of {defn.n_trials} trials already in {shown_url(url)}; "
        f"running up to {todo} more with {options.workers} worker(s)"
        + (f"; MLflow parent run {parent} in experiment '{tracking.experiment}'" if parent else "")
    )

    child_tags = {k: v for k, v in run_tags(settings, settings.engine).items() if k != "engine"}
    job = WorkerJob(
        study_name=study.study_name,
        storage_url=url,
        heartbeat_seconds=options.heartbeat_seconds,
        grace_seconds=options.grace_seconds,
        definition=defn,
        run_cfg=run_cfg,
        tracking=tracking,
        parent_run_id=parent,
        child_tags=child_tags,
        trials_before=before,
    )
    stats = []
    interrupted = False
    try:
        if todo:
            stats = run_workers(job, options.workers, echo)
        interrupted = any(s.interrupted for s in stats)
        errors = [s.error for s in stats if s.error]
        for e in errors:
            echo(f"mcq.study: a worker stopped: {e.strip().splitlines()[0]}")
        if not interrupted:
            _wait_for_running(study, options, echo)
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
    track_workers = sum(s.tracking_seconds for s in stats)
    # A worker that died is reported, but the others carried the study to n_trials: success.
    code = EXIT_INTERRUPTED if interrupted else (EXIT_FAILED if finished < defn.n_trials else 0)
    if tracking is not None and parent:
        from mcq.study.tracking import TrialLogger, finish_parent, log_missing_trials

        t0 = time.perf_counter()
        logger = TrialLogger(tracking, parent, study.study_name, defn.space, child_tags)
        log_missing_trials(logger, study)
        wall = time.perf_counter() - started
        best = best_trial(study)
        metrics = {
            "n_complete": counts["COMPLETE"], "n_pruned": counts["PRUNED"], "n_failed": counts["FAIL"],
            "n_trials": finished, "wall_seconds": wall, "trials_run": trials_run,
            "trials_per_second": trials_run / wall if wall > 0 else 0.0,
            "tracking_seconds_workers": track_workers, "worker_seconds": worker_seconds,
            "baseline_seconds": baseline_seconds,
        }
        tags = {}
        if best is not None:
            metrics["best_value"] = best.value
            tags["best_trial"] = best.number
            tags.update({f"best.{k}": v for k, v in defn.space.from_optuna(best.params).items()})
        if baseline is not None:
            metrics["paper_value"] = baseline.value
        texts = {"summary.txt": table + "\n", "best.json": json.dumps(_best_dict(study, defn, baseline), indent=2, default=str)}
        status = "KILLED" if interrupted else ("FAILED" if code else "FINISHED")
        track_main += time.perf_counter() - t0
        metrics["tracking_seconds_main"] = track_main
        t0 = time.perf_counter()
        finish_parent(tracking, parent, study, metrics, tags, texts, figures=not interrupted, status=status)
        track_main += time.perf_counter() - t0

    wall = time.perf_counter() - started
    run = StudyRun(study.study_name, code, options.workers, trials_run, wall, worker_seconds, track_main, track_workers, baseline_seconds, parent)
    per_s = trials_run / wall if wall > 0 else 0.0
    echo(
        f"mcq.study: {trials_run} trials in {wall:.1f} s ({per_s:.2f} trials/s) with {options.workers} worker(s); "
        f"tracking {track_main:.1f} s in the command + {track_workers:.1f} s in the workers "
        f"(~{100 * run.tracking_share:.1f}% of the wall time); paper baseline {baseline_seconds:.1f} s"
    )
    if interrupted:
        echo("mcq.study: interrupted; completed trials are kept: re-run the same command to resume")
    elif code == 0 and parent:
        echo(f"mcq.study: open the UI with: mlflow ui --backend-store-uri {tracking.uri}")
    lock.close()
    return run


def _wait_for_running(study, options: StudyOptions, echo) -> None:
    """Wait for trials still running elsewhere; a dead worker's becomes stale after the grace period."""
    from optuna.trial import TrialState

    from mcq.study.heartbeat import fail_stale

    said = False
    while True:
        fail_stale(study)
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
            "trial": best.number, "value": best.value, "params": defn.space.from_optuna(best.params),
            "seeds": [best.user_attrs.get(f"seed.{s}") for s in defn.seeds],
        }
    if baseline is not None:
        out["paper"] = baseline.to_attr()
    return out
