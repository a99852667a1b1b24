"""One worker process: load the study and run Optuna's own loop, ``study.optimize``, until the budget.

``study.workers=N`` starts N of these (spawned, so that none inherits another's database
connections); with one, it runs in the command's own process. Workers share only the
storage. Optuna does the rest: the heartbeat thread per trial, failing stale trials before
each new one (its ``RetryHeartbeatStaleTrialCallback`` queues their parameters again),
WAITING trials (the grid, re-runs) before sampling, and ``MaxTrialsCallback`` to stop once
COMPLETE + PRUNED trials reach ``n_trials``. Each worker stops at its next trial boundary,
so a study ends with at most ``workers - 1`` more trials than ``n_trials``.

What Optuna cannot do is written here, each piece small:

- the sampler's seed per process (:func:`process_seed`), recorded in the study;
- a worker that was stopped (SIGSTOP, a suspended laptop) past the grace period finds its
  trial failed and re-queued by another worker; Optuna's ``tell`` then raises. The worker
  drops the stale result with one warning and goes on with the next trial;
- Ctrl-C or SIGTERM ends the running trial as FAIL ("interrupted") and queues its
  parameters again, as a stale trial's are, so that a grid loses no point;
- a study whose trials all fail by their own error would never reach its budget: the
  worker stops once :data:`FAILURES_PER_TRIAL` x ``n_trials`` trials have failed so.
"""

from __future__ import annotations

import os
import signal
import socket
import sys
import time
import zlib
from dataclasses import dataclass

import numpy as np

from mcq.study.definition import StudyDefinition
from mcq.study.objective import ERROR_ATTR, SEEDS_ATTR, TrialObjective

__all__ = ["WorkerJob", "process_seed", "run_worker", "run_workers", "counted"]

FAILURES_PER_TRIAL = 10
"""A study gives up after this many trials per ``n_trials`` failed by their own error (a bad space)."""


@dataclass(frozen=True)
class WorkerJob:
    """Everything a worker process needs (picklable: it crosses a spawn)."""

    study_name: str
    storage_url: str
    heartbeat_seconds: int
    grace_seconds: int
    definition: StudyDefinition
    run_cfg: dict
    creator: bool
    """Whether this command created the study: its workers take the seeds of a fresh study."""


def process_seed(job: WorkerJob, index: int) -> tuple[int, list[int]]:
    """The sampler seed of worker ``index`` of this command, and the values it came from.

    Two processes with one seed propose the same points. The command that created the study
    (Optuna lets exactly one create it) gives its workers the values 0, 1, ...: a fresh
    one-process study is reproducible. Any other process (a resume, a second command started
    at the same moment, another machine) adds its host, process id and start time, which no
    other process shares.
    """
    unique = [index] if job.creator else [index, zlib.crc32(socket.gethostname().encode()), os.getpid(), time.time_ns()]
    seed = int(np.random.SeedSequence([job.definition.sampler.seed, *unique]).generate_state(1)[0])
    return seed, unique


def counted(study) -> int:
    """Trials that count towards ``n_trials``."""
    from optuna.trial import TrialState

    return len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED)))


def _own_errors(study) -> int:
    from optuna.trial import TrialState

    failed = study.get_trials(deepcopy=False, states=(TrialState.FAIL,))
    return sum(1 for t in failed if t.user_attrs.get(ERROR_ATTR) and not t.user_attrs[ERROR_ATTR].startswith("interr"))


def _line(study_name: str, t) -> str:
    seconds = (t.datetime_complete - t.datetime_start).total_seconds() if t.datetime_complete else 0.0
    if t.state.name == "COMPLETE":
        what = f"complete, objective {t.value:g}"
    elif t.state.name == "PRUNED":
        what = f"pruned after {len(t.user_attrs.get(SEEDS_ATTR) or [])} seed(s)"
    else:
        what = f"FAILED: {t.user_attrs.get(ERROR_ATTR) or 'unknown error'}"
    return f"mcq.study: {study_name} trial {t.number}: {what} ({seconds:.1f} s)"


def run_worker(job: WorkerJob, index: int, echo=print) -> None:
    """Optimise until the study has ``n_trials``; raises KeyboardInterrupt when interrupted."""
    import optuna
    from optuna.study import MaxTrialsCallback
    from optuna.trial import TrialState

    from mcq.study.storage import open_storage

    # The line per trial below replaces Optuna's own (a failed trial's would add a traceback).
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    defn = job.definition
    storage = open_storage(job.storage_url, job.heartbeat_seconds, job.grace_seconds)
    seed, unique = process_seed(job, index)
    study = optuna.load_study(
        study_name=job.study_name, storage=storage, sampler=defn.make_sampler(seed), pruner=defn.make_pruner()
    )
    worker = f"{socket.gethostname()}:{os.getpid()}"
    study.set_user_attr(f"mcq.sampler_seed.{worker}", {"seed": seed, "from": [defn.sampler.seed, *unique]})
    objective = TrialObjective(defn, job.run_cfg, storage)

    most_errors = FAILURES_PER_TRIAL * defn.n_trials

    def stop_on_own_errors(study, trial) -> None:
        if trial.state == TrialState.FAIL and _own_errors(study) >= most_errors:
            echo(f"mcq.study: {job.study_name}: {most_errors} trials failed by their own error; stopping")
            study.stop()

    def grid_done(study) -> bool:  # every point was queued at creation: nothing left to sample
        return defn.is_grid and not study.get_trials(deepcopy=False, states=(TrialState.WAITING,))

    def stop_at_end_of_grid(study, trial) -> None:
        if grid_done(study):
            study.stop()

    callbacks = [
        MaxTrialsCallback(defn.n_trials, states=(TrialState.COMPLETE, TrialState.PRUNED)),
        stop_at_end_of_grid,
        stop_on_own_errors,
        lambda study, trial: echo(_line(job.study_name, trial)),
    ]
    while counted(study) < defn.n_trials and _own_errors(study) < most_errors and not grid_done(study):
        try:
            study.optimize(objective, catch=(Exception,), callbacks=callbacks)
            return
        except KeyboardInterrupt:
            _requeue_interrupted(study, storage, objective.trial_id)
            raise
        except Exception:
            trial = storage.get_trial(objective.trial_id) if objective.trial_id is not None else None
            if trial is None or trial.state != TrialState.FAIL or trial.user_attrs.get(ERROR_ATTR):
                raise
            echo(
                f"mcq.study: warning: {job.study_name} trial {trial.number} went stale while this worker was "
                f"stopped (no heartbeat for study.grace_seconds={job.grace_seconds}); its result is dropped, "
                "a new trial re-runs its parameters"
            )
            objective.trial_id = None


def _requeue_interrupted(study, storage, trial_id: int | None) -> None:
    """Queue an interrupted trial's parameters again, with the callback that re-runs stale ones."""
    if trial_id is None:
        return
    trial = storage.get_trial(trial_id)
    if trial.state.name == "FAIL" and str(trial.user_attrs.get(ERROR_ATTR, "")).startswith("interrupted"):
        storage.get_heartbeat_stale_trial_callback()(study, trial)  # Optuna's re-run, as for a stale trial


def _process_main(job: WorkerJob, index: int) -> None:
    """Entry point of a spawned worker: exit 0 done, 130 or 143 interrupted, 1 failed (one line)."""
    from mcq import signals

    signals.install()
    try:
        run_worker(job, index, echo=lambda s: print(s, flush=True))
    except KeyboardInterrupt as exc:
        sys.exit(signals.exit_code(exc))
    except Exception as exc:
        print(f"mcq.study: worker {index} stopped: {type(exc).__name__}: {exc}".splitlines()[0], flush=True)
        sys.exit(1)


def run_workers(job: WorkerJob, n: int, echo=print, on_start=None, tick=None) -> list[str]:
    """Run ``n`` workers (in this process for one) and wait for all; returns what went wrong with any.

    ``on_start()`` runs once the worker processes are starting (or before the in-process
    worker), so that this process's own set-up overlaps their start-up; ``tick()`` runs every
    heartbeat while worker processes run. SIGINT reaches the
    workers from the terminal itself; SIGTERM sent to this command alone is passed on to them.
    Either way this raises KeyboardInterrupt once every worker has ended.
    """
    from mcq import signals

    if n == 1:
        if on_start is not None:
            on_start()
        run_worker(job, 0, echo)
        return []
    import multiprocessing as mp

    stop: list[int] = []
    old = {s: signal.getsignal(s) for s in signals.HANDLED}

    ctx = mp.get_context("spawn")
    procs = [ctx.Process(target=_process_main, args=(job, i), name=f"mcq-study-worker-{i}") for i in range(n)]

    def on_signal(signum, frame):
        stop.append(signum)
        if signum == signal.SIGTERM:
            for p in procs:
                if p.pid and p.exitcode is None:
                    os.kill(p.pid, signal.SIGTERM)

    for s in old:
        signal.signal(s, on_signal)
    try:
        for p in procs:
            p.start()
        try:
            if on_start is not None:
                on_start()
        except BaseException:
            for p in procs:
                p.terminate()  # SIGTERM: each ends its trial as interrupted
                p.join()
            raise
        for p in procs:
            while p.exitcode is None:
                p.join(job.heartbeat_seconds)
                if tick is not None and p.exitcode is None:
                    tick()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    problems = []
    for i, p in enumerate(procs):
        if p.exitcode in signals.EXIT_CODES:
            stop.append(p.exitcode - 128)
        elif p.exitcode:
            how = f"was killed ({signal.Signals(-p.exitcode).name})" if p.exitcode < 0 else f"exited {p.exitcode}"
            problems.append(f"worker {i} {how}")
    if stop:
        raise signals.Terminated() if stop[0] == signal.SIGTERM else KeyboardInterrupt(signals.signal_name(stop[0]))
    return problems
