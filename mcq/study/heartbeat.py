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

__all__ = ["Heartbeat", "fail_stale"]


class Heartbeat:
    """Context manager: beats for ``trial_id`` from a daemon thread until the block ends."""

    def __init__(self, storage, trial_id: int):
        self.storage = storage
        self.trial_id = trial_id
        self.interval = storage.get_heartbeat_interval()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> "Heartbeat":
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


def fail_stale(study) -> None:
    """Mark the study's stale RUNNING trials FAIL (no-op unless the storage has a heartbeat)."""
    import optuna
    from optuna.exceptions import ExperimentalWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)
