"""A running trial's heartbeat, recorded from a thread while the trial trains.

The worker asks for trials itself (see :mod:`mcq.study.trial_budget`), so it does what
``Study.optimize`` would: record the trial's heartbeat every interval in the storage, and
fail the study's stale trials (``optuna.storages.fail_stale_trials``) before asking for the
next one. A worker that is killed stops beating; after the grace period any other worker,
or the next invocation, marks its trial FAIL.
"""

from __future__ import annotations

import threading
import warnings
from datetime import datetime

__all__ = ["Heartbeat", "fail_stale", "STARTED_ATTR", "COMMAND_ATTR"]


class Heartbeat:
    """Context manager: beats for ``trial_id`` from a daemon thread until the block ends."""

    def __init__(self, storage, trial_id: int):
        self.storage = storage
        self.trial_id = trial_id
        self.interval = storage.get_heartbeat_interval()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> Heartbeat:
        if self.interval:
            self._thread = threading.Thread(target=self._beat, name=f"heartbeat-{self.trial_id}", daemon=True)
            self._thread.start()
        return self

    def _beat(self) -> None:
        while not self._stop.wait(self.interval):
            try:
                self.storage.record_heartbeat(self.trial_id)
            except Exception:  # a storage hiccup must not kill the trial; the next beat retries
                pass

    def __exit__(self, *exc) -> bool:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        return False


STARTED_ATTR = "worker"
"""``host:pid`` of the worker, set on a trial right after its first heartbeat: a trial without
it never started beating."""
COMMAND_ATTR = "command"
"""``host:pid`` of the command whose process logs the trial's child run."""


def fail_stale(study, storage, grace_seconds: int) -> None:
    """Mark the study's stale RUNNING trials FAIL.

    Optuna's heartbeat check only sees trials that recorded a heartbeat; a worker killed
    between asking for a trial and its first beat (a window of milliseconds) would leave one
    RUNNING forever. Such a trial has no :data:`STARTED_ATTR` either, so it is failed too
    once it is older than the grace period.
    """
    import optuna
    from optuna.exceptions import ExperimentalWarning, UpdateFinishedTrialError
    from optuna.trial import TrialState

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)
    now = datetime.now()
    study_id = None
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        if STARTED_ATTR in t.user_attrs or t.datetime_start is None:
            continue
        if (now - t.datetime_start).total_seconds() <= grace_seconds:
            continue
        if study_id is None:
            study_id = storage.get_study_id_from_name(study.study_name)
        trial_id = storage.get_trial_id_from_study_id_trial_number(study_id, t.number)
        try:
            storage.set_trial_user_attr(trial_id, "error", "no heartbeat: its worker died before the trial started")
            storage.set_trial_state_values(trial_id, state=TrialState.FAIL)
        except UpdateFinishedTrialError:  # another worker got there first
            pass
