"""A single run's MLflow work done by a child forked at the command's start, beside the training.

A tracked default run is about 1.5 s of Python, Hydra and training and about 2.8 CPU s of
importing MLflow and opening its SQL store (imports and SQLAlchemy's mappers, not
migrations); then the run draws its figures. One after the other that is five seconds, on a
machine with a second core idle. So ``python -m mcq`` forks a child at its start, before any
heavy import, when its command line is one run that may be tracked (:func:`start`). The child
imports MLflow while the command composes its config, trains, draws and writes the run's
files; the run's :class:`ForkedRunTracker` hands it the run's params, then its metrics and
the folder of its files, over a pipe. MLflow offers no such thing: its asynchronous logging
(``synchronous=False``) still imports MLflow and opens the store in the caller, which is
the cost.

The child runs the same :class:`mcq.tracking.run_tracker.RunTracker` as any run: the same store checks,
one-line faults, params in the same step as the run, and the same end. Its lifecycle:

- **Ctrl-C** reaches both processes (one process group). Each ends what it holds, as in one
  process: the child's own ``KeyboardInterrupt`` ends the run KILLED, and the command waits
  for the child to say so before it says "marked KILLED".
- **SIGTERM to the command alone** (``kill``, ``timeout``): the command tells the child how
  the run ended, and the child ends it so.
- **The command killed outright** (SIGKILL, out of memory): the child's pipe closes, and the
  child ends the run KILLED with ``mcq.killed_reason``. Both killed at once leave the run
  RUNNING until the next command on the store ends it (the run records the command's
  process, :func:`mcq.tracking.store.process_tags`).
- **A child never outlives its use.** Until it is handed a run it dies with the command
  (Linux's parent-death signal); a command that ends without a tracked run (bad input, an
  untracked run) ends it at once.
- **A broken store** is one line, as in one process. The child learns of it while the run
  trains; the progress callback asks (:meth:`ForkedRunTracker.check`), so a long run stops
  at its next report instead of training for nothing.

A sweep (``-m``) forks no tracking process: its jobs log in their own processes (the forked
launcher's workers inherit a warm client, :func:`mcq.commands.run.warm_up`). No mcq process listens on
a socket that another local user could reach.
"""

from __future__ import annotations

import os
import signal
import sys
import tempfile
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from mcq.processes import signals
from mcq.processes.parent_death import die_with_parent

__all__ = ["start", "discard", "end", "tracker", "ForkedRunTracker"]

_NOT_ONE_TRACKED_RUN = {
    "-m",
    "--multirun",
    "-h",
    "--help",
    "--hydra-help",
    "--version",
    "-c",
    "--cfg",
    "-i",
    "--info",
    "-sc",
    "--shell-completion",
    "--experimental-rerun",
}
"""Hydra's flags of a command that is not one run: a sweep, or one that only prints."""


@dataclass
class _Child:
    pid: int | None
    """None: a connection to the sweep's tracking server, kept for every run of its process."""
    conn: object
    owner: int
    """The process that forked it (a process forked later, a sweep's worker, must not use it)."""


_children: list[_Child] = []
_SWEEP = {"-m", "--multirun"}


def start(argv: list[str]) -> None:
    """Fork the child when ``argv`` is one run that may be tracked, the sweep's tracking server
    when it is a sweep that may be, and a fork is safe (POSIX, main thread)."""
    if _children or not hasattr(os, "fork") or threading.current_thread() is not threading.main_thread():
        return
    words = {a.split("=", 1)[0] for a in argv if a.startswith("-")}
    if words & (_NOT_ONE_TRACKED_RUN - _SWEEP) or any(
        a.replace(" ", "").lower() == "tracking.enabled=false" for a in argv
    ):
        return
    if words & _SWEEP:  # a sweep's jobs log in their own processes (the forked launcher's workers)
        return
    from multiprocessing import Pipe

    ours, theirs = Pipe()
    for stream in (sys.stdout, sys.stderr):  # else the child would write this process's buffered lines again
        stream.flush()
    parent = os.getpid()
    pid = signals.fork()
    if pid == 0:  # the child: serve, then end without running the parent's exit handlers
        ours.close()
        try:
            _serve(theirs, parent)
        finally:
            os._exit(0)
    theirs.close()
    _children.append(_Child(pid, ours, parent))


def _take() -> _Child | None:
    if not _children or _children[0].owner != os.getpid():
        return None
    return _children.pop()


def discard() -> None:
    """End a child that no run has taken (the command ran no tracked run, or runs a sweep)."""
    child = _take()
    if child is not None:
        _reap(child, kill=True)


def end() -> None:
    """At the command's end: no child, server or connection of this process outlives it."""
    discard()


def _reap(child: _Child, kill: bool) -> None:
    if kill:
        try:
            os.kill(child.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    if child.conn is not None:
        child.conn.close()
    try:
        os.waitpid(child.pid, 0)
    except ChildProcessError:
        pass


def tracker(tracking, name: str, params: dict, tags: dict[str, str], figures: bool = True):
    """A :class:`ForkedRunTracker` on the command's child when it has one, else a ``RunTracker``."""
    child = _take()
    if child is None:
        from mcq.tracking.run_tracker import RunTracker

        return RunTracker(tracking, name, params, tags, figures=figures)
    return ForkedRunTracker(child, tracking, name, params, tags, figures)


class ForkedRunTracker:
    """The command's side of a run tracked by the child: :class:`~mcq.tracking.run_tracker.RunTracker`'s
    ``with`` block, ``log_result``, ``run_id`` and ``experiment_id``, with no MLflow here."""

    def __init__(self, child: _Child, tracking, name: str, params: dict, tags: dict[str, str], figures: bool):
        from mcq.tracking.store import process_tags

        self.child, self.uri, self.figures = child, tracking.uri, figures
        self.run_id: str | None = None
        self.experiment_id: str | None = None
        self.status: str | None = None
        self.gone = False
        # the run starts now, as it would in this process, not when the child has imported MLflow
        self._send("open", (tracking, name, params, {**process_tags(), **tags}, int(time.time() * 1000)))

    def __enter__(self) -> ForkedRunTracker:
        return self

    def _send(self, kind: str, payload) -> bool:
        """Whether the child got the message (False: it has ended; what it said is in the pipe)."""
        from mcq.processes.signals import deferred

        with deferred():  # a message cut in half would leave the pipe unreadable
            try:
                self.child.conn.send((kind, payload))
            except OSError:
                return False
        return True

    def _note(self, kind: str, payload) -> None:
        from mcq.tracking.store import StoreError

        if kind == "opened":
            self.run_id, self.experiment_id = payload
        elif kind == "ended":
            self.run_id, self.experiment_id, self.status = payload
        elif kind == "failed":
            raise StoreError(*payload)
        elif kind == "error":
            raise RuntimeError(f"the tracking process failed:\n{payload}")

    def _read(self, until: str) -> None:
        while True:
            try:
                kind, payload = self.child.conn.recv()
            except (EOFError, OSError):
                self._gone()
                raise RuntimeError(f"the tracking process ended before '{until}'") from None
            self._note(kind, payload)
            if kind == until:
                return

    def _gone(self) -> None:
        self.gone = True

    def check(self) -> None:
        """Raise the store's fault if the child has met one (called between training chunks)."""
        if self.gone:
            return
        try:
            while self.child.conn.poll():
                self._note(*self.child.conn.recv())
        except (EOFError, OSError):
            self._gone()  # said when the run is logged

    def log_result(self, result, wall_seconds: float) -> dict[str, float]:
        """Build the run's record and files here (no MLflow needed), have the child log them."""
        from mcq.tracking.run_tracker import result_record

        with tempfile.TemporaryDirectory() as tmp:  # kept until the child has logged its files
            record = result_record(result, wall_seconds, Path(tmp), self.figures)
            # a child that has ended said why (a store that failed): _read raises it
            self._read("logged" if self._send("log", (record, tmp)) else "the run's files")
        return record.summary

    def __exit__(self, exc_type, exc, tb) -> bool:
        from mcq.processes.signals import deferred
        from mcq.tracking.run_tracker import run_outcome
        from mcq.tracking.store import StoreError

        status, tag = run_outcome(exc_type, exc)
        with deferred():  # the child's answer is the run's end: a second Ctrl-C waits for it
            self._send("end", (status, tag, isinstance(exc, StoreError)))  # else ended already, said so
            try:
                self._read("ended")
            except (StoreError, RuntimeError):
                if exc_type is None:
                    raise  # a run that could not be FINISHED, as in one process
            finally:
                _reap(self.child, kill=False)
        if self.status == "KILLED" and exc_type is not None and issubclass(exc_type, KeyboardInterrupt):
            exc.killed_runs = [*getattr(exc, "killed_runs", []), self.run_id]
        return False


def _serve(conn, parent: int) -> None:
    """The child: import MLflow, then track the one run the command hands over."""
    try:
        signals.install()  # Ctrl-C and SIGTERM end the run here as in any run
        signals.take_held()  # held since the fork (signals.fork)
        if not die_with_parent(parent, signal.SIGKILL):
            return
        import mlflow  # noqa: F401
        import mlflow.store.tracking.sqlalchemy_store  # noqa: F401

        import mcq.tracking.run_tracker  # noqa: F401

        kind, payload = conn.recv()
        die_with_parent(parent, 0)  # handed a run: outlive the command to end it
        _track(conn, parent, *payload)
    except BaseException:  # a Ctrl-C before any run, the command gone: nothing to end
        pass
    finally:
        for s in signals.HANDLED:
            signal.signal(s, signal.SIG_IGN)
        conn.close()
        from mcq.tracking.store import release

        release()  # the process ends by os._exit, without exit handlers


def _track(conn, parent: int, tracking, name: str, params: dict, tags: dict[str, str], start_time: int) -> None:
    from mcq.processes.signals import deferred
    from mcq.tracking.run_tracker import RunTracker, run_outcome
    from mcq.tracking.store import KILLED_REASON_TAG, StoreError, killed_reason

    def fields(exc: StoreError) -> tuple:
        return exc.uri, exc.problem, exc.remedy, exc.exit_code

    try:
        run = RunTracker(tracking, name, params, tags, start_time=start_time)
    except StoreError as exc:
        _tell(conn, "failed", fields(exc))
        return
    except KeyboardInterrupt as exc:  # the run, if it was created, is ended KILLED
        killed = getattr(exc, "killed_runs", [None])
        _tell(conn, "ended", (killed[0], None, "KILLED" if killed[0] else None))
        return
    except BaseException:
        _tell(conn, "error", traceback.format_exc())
        return
    try:
        _tell(conn, "opened", (run.run_id, run.experiment_id))
        while True:
            try:
                kind, payload = conn.recv()
            except (EOFError, OSError):  # closed, or reset when the command died with our answer unread
                raise _CommandGone from None
            if kind == "end":
                outcome = payload
                break
            record, folder = payload
            try:
                run.log_record(record, folder)
            except StoreError as exc:
                _tell(conn, "failed", fields(exc))
                raise
            _tell(conn, "logged", None)
    except _CommandGone:  # killed outright
        outcome = ("KILLED", (KILLED_REASON_TAG, killed_reason(parent)), False)
    except BaseException as exc:  # its own Ctrl-C or SIGTERM, a store fault, a bug
        outcome = (*run_outcome(type(exc), exc), isinstance(exc, StoreError))
        if not isinstance(exc, (KeyboardInterrupt, StoreError)):
            _tell(conn, "error", traceback.format_exc())
    with deferred():  # the end and the answer that says it, held against a signal
        try:
            ended = run.end(*outcome)
        except StoreError as exc:  # FINISHED refused
            _tell(conn, "failed", fields(exc))
            ended = False
        _tell(conn, "ended", (run.run_id, run.experiment_id, outcome[0] if ended else None))


class _CommandGone(Exception):
    """The command's end of the pipe has closed."""


def _tell(conn, kind: str, payload) -> None:
    """Send to the command, which may be gone (then the next read says so: the run ends KILLED)."""
    try:
        conn.send((kind, payload))
    except OSError:
        pass
