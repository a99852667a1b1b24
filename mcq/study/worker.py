"""One worker: claim a trial, train it on its seeds, tell Optuna; repeat.

``study.workers=N`` starts N of these as processes (spawned, so that none inherits another's
database connections); one worker runs in the command's own process. They coordinate only
through the storage: the budget lock hands out trials (:mod:`mcq.study.trial_budget`), the
heartbeat marks a dead worker's trial stale (:mod:`mcq.study.heartbeat`). Workers do not
touch MLflow: the command's process logs their finished trials (:class:`mcq.study.tracking.ChildRuns`).

Ctrl-C (SIGINT) or SIGTERM while a trial trains ends that trial as FAIL with the reason
recorded and stops the worker; arriving anywhere else (asking, telling, logging) it lets that
step finish first, so a signal never leaves a half-told trial. Completed trials are already
in the storage and are never lost.
"""

from __future__ import annotations

import os
import signal
import socket
import time
import traceback
import warnings
from dataclasses import dataclass, field

from optuna.trial import TrialState

from mcq.study.definition import StudyDefinition

__all__ = ["WorkerJob", "WorkerStats", "run_worker", "run_workers"]


@dataclass(frozen=True)
class WorkerJob:
    """Everything a worker process needs (picklable: it crosses a spawn)."""

    study_name: str
    storage_url: str
    heartbeat_seconds: int
    grace_seconds: int
    definition: StudyDefinition
    run_cfg: dict
    trials_before: int


@dataclass
class WorkerStats:
    worker: int
    trials: int = 0
    states: dict = field(default_factory=dict)
    seconds: float = 0.0
    objective_seconds: float = 0.0
    lock_seconds: float = 0.0
    interrupted: bool = False
    error: str | None = None


class _Signals:
    """SIGINT/SIGTERM: raise only while a trial trains; elsewhere just ask the loop to stop."""

    def __init__(self):
        self.stop = False
        self.interruptible = False
        self._old = {}

    def __enter__(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame):
        self.stop = True
        if self.interruptible:
            self.interruptible = False
            raise KeyboardInterrupt(signal.Signals(signum).name)

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        return False


def _quiet():
    import optuna
    from optuna.exceptions import ExperimentalWarning

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    warnings.filterwarnings("ignore", category=ExperimentalWarning)
    warnings.filterwarnings("ignore", message="Heartbeat of storage is supposed")
    warnings.filterwarnings("ignore", message="The ``noload`` loader strategy")


def run_worker(
    job: WorkerJob, index: int, echo=print, handle_signals: bool = True, after_trial=None, in_process: bool = True
) -> WorkerStats:
    """The worker loop; returns its statistics (never raises for a failing trial).

    ``after_trial()`` runs after each trial is told (the in-process worker logs its child run there).
    """
    import optuna

    from mcq.study.heartbeat import COMMAND_ATTR, STARTED_ATTR, Heartbeat, fail_stale
    from mcq.study.objective import trial_objective
    from mcq.study.pruner import build_pruner
    from mcq.study.sampler import build_sampler, worker_seed
    from mcq.study.storage import open_storage
    from mcq.study.trial_budget import StudyLock, claim_trial

    _quiet()
    started = time.perf_counter()
    stats = WorkerStats(worker=index)
    defn = job.definition
    storage = open_storage(job.storage_url, job.heartbeat_seconds, job.grace_seconds)
    sampler = build_sampler(defn, seed=worker_seed(defn, index, job.trials_before))
    study = optuna.load_study(study_name=job.study_name, storage=storage, sampler=sampler, pruner=build_pruner(defn))
    study_id = storage.get_study_id_from_name(job.study_name)
    lock = StudyLock(job.storage_url, job.study_name)
    objective = trial_objective(defn, job.run_cfg)
    worker_id = f"{socket.gethostname()}:{os.getpid()}"
    # The command that logs this worker's trials: the spawning process, or this one in-process.
    command_id = f"{socket.gethostname()}:{os.getpid() if in_process else os.getppid()}"

    def claimed(trial):
        trial_id = storage.get_trial_id_from_study_id_trial_number(study_id, trial.number)
        storage.record_heartbeat(trial_id)
        trial.set_user_attr(COMMAND_ATTR, command_id)
        trial.set_user_attr(STARTED_ATTR, worker_id)  # last, after the beat: see heartbeat.fail_stale
        claimed.trial_id = trial_id

    signals = _Signals() if handle_signals else None
    try:
        if signals:
            signals.__enter__()
        while not (signals and signals.stop):
            fail_stale(study, storage, job.grace_seconds)
            trial = claim_trial(study, lock, defn.n_trials, claimed)
            if trial is None:
                break
            t0 = time.perf_counter()
            value, state = None, TrialState.COMPLETE
            interrupted = False
            with Heartbeat(storage, claimed.trial_id):
                try:
                    if signals:
                        signals.interruptible = True
                        if signals.stop:
                            raise KeyboardInterrupt("stop requested")
                    value = objective(trial)
                except optuna.TrialPruned:
                    state = TrialState.PRUNED
                except KeyboardInterrupt as exc:
                    state, interrupted = TrialState.FAIL, True
                    _record_error(trial, f"interrupted ({exc or 'KeyboardInterrupt'})")
                except Exception as exc:
                    state = TrialState.FAIL
                    _record_error(trial, f"{type(exc).__name__}: {exc}")
                finally:
                    if signals:
                        signals.interruptible = False
            stats.objective_seconds += time.perf_counter() - t0
            frozen = _tell(
                study, storage, claimed.trial_id, trial, value if state == TrialState.COMPLETE else None, state
            )
            stats.trials += 1
            stats.states[frozen.state.name] = stats.states.get(frozen.state.name, 0) + 1
            echo(_line(job.study_name, frozen, time.perf_counter() - t0))
            if after_trial is not None:
                after_trial()
            if interrupted:
                stats.interrupted = True
                break
    except KeyboardInterrupt:
        stats.interrupted = True
    finally:
        if signals:
            signals.__exit__(None, None, None)
            stats.interrupted = stats.interrupted or signals.stop
        lock.close()
        stats.lock_seconds = lock.wait_seconds
        stats.seconds = time.perf_counter() - started
    return stats


def _tell(study, storage, trial_id: int, trial, value, state):
    """``study.tell``, also when the sampler asks the study to stop.

    The grid sampler calls ``study.stop()`` once the last grid point is told, which Optuna only
    allows inside ``optimize``; the trial is stored before that (``tell`` stores it in a
    ``finally``), and the trial budget ends the study anyway, so the refusal is dropped.
    """
    try:
        return study.tell(trial, value, state=state)
    except RuntimeError as exc:
        if "Study.stop" not in str(exc):
            raise
        return storage.get_trial(trial_id)


def _record_error(trial, message: str) -> None:
    try:
        trial.set_user_attr("error", message[:2000])
    except Exception:  # the storage itself may be what failed; Optuna still records FAIL
        pass


def _line(study_name: str, t, seconds: float) -> str:
    seeds = sum(1 for k in t.user_attrs if k.startswith("seed."))
    if t.state == TrialState.COMPLETE:
        what = f"complete, objective {t.value:g}"
    elif t.state == TrialState.PRUNED:
        what = f"pruned after {seeds} seed(s) at {t.value:g}" if t.value is not None else "pruned"
    else:
        what = f"FAILED: {t.user_attrs.get('error', 'unknown error')}"
    return f"mcq.study: {study_name} trial {t.number}: {what} ({seconds:.1f} s)"


def _process_main(job: WorkerJob, index: int, queue) -> None:
    """Entry point of a spawned worker process: run the loop, hand the statistics back."""
    try:
        stats = run_worker(job, index, echo=lambda s: print(s, flush=True), in_process=False)
    except BaseException as exc:  # report instead of dying silently; the parent decides
        stats = WorkerStats(worker=index, error=f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")
    queue.put(stats)


def run_workers(job: WorkerJob, n: int, echo=print, tick=None, on_start=None) -> list[WorkerStats]:
    """Run ``n`` workers: in this process for one, else as spawned processes; wait for all.

    ``on_start()`` runs once the worker processes are starting (so that this process's own
    set-up, such as opening the MLflow parent run, overlaps their start-up), or before the
    in-process worker. ``tick(pids)`` is called after each in-process trial, or about twice a
    second while spawned workers run and once after they ended, with the workers' process ids.
    """
    if n == 1:
        if on_start is not None:
            on_start()
        after = (lambda: tick({os.getpid()})) if tick is not None else None
        return [run_worker(job, 0, echo, after_trial=after)]
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    procs = [ctx.Process(target=_process_main, args=(job, i, queue), name=f"mcq-study-worker-{i}") for i in range(n)]
    forwarded = {"stop": False}

    def forward(signum, frame):  # a signal sent to the command alone still stops its workers
        forwarded["stop"] = True
        for p in procs:
            if p.is_alive() and p.pid:
                try:
                    os.kill(p.pid, signum)
                except ProcessLookupError:
                    pass

    old = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        for p in procs:
            p.start()
        pids = {p.pid for p in procs}
        if on_start is not None:
            try:
                on_start()
            except BaseException:
                for p in procs:
                    p.terminate()  # SIGTERM: each ends its current trial as FAIL, like Ctrl-C
                for p in procs:
                    p.join()
                raise
        results: dict[int, WorkerStats] = {}
        while len(results) < n:
            if tick is not None:
                tick(pids)
            try:
                s = queue.get(timeout=0.5)
                results[s.worker] = s
            except Exception:  # queue.Empty: check for workers that died without a word
                for i, p in enumerate(procs):
                    if i not in results and not p.is_alive() and p.exitcode is not None:
                        try:
                            s = queue.get(timeout=1.0)
                            results[s.worker] = s
                        except Exception:
                            results[i] = WorkerStats(worker=i, error=f"worker process exited with code {p.exitcode}")
        for p in procs:
            p.join()
        if tick is not None:
            tick(pids)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    out = [results[i] for i in range(n)]
    if forwarded["stop"]:
        for s in out:
            s.interrupted = True
    return out
