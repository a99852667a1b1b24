"""Ctrl-C and SIGTERM as exceptions that a run's lifecycle can see, and exit codes for them.

Python turns SIGINT into :class:`KeyboardInterrupt` but lets SIGTERM (``timeout``, a job
scheduler, ``kill``) end the process on the spot, so nothing could mark its run. After
:func:`install`, SIGTERM raises :class:`Terminated`, a ``KeyboardInterrupt`` subclass: every
``except KeyboardInterrupt`` (ours, Hydra's, Optuna's) treats both alike, and
:func:`exit_code` still tells them apart (130 and 143, the shell's 128 + signal number).

Some places must not be cut short, and :func:`deferred` holds the signals there: creating a
run together with its params, ending it, and a study worker's Optuna loop outside training
(:func:`allowed` lets them through in the part that may be cut). A signal that arrives
meanwhile is delivered right after.

A tracked run trains on a worker thread (:func:`mcq.tracking.tracked_run.train_interruptibly`),
so that the main thread takes a signal at once, even while numba compiles.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Iterator

__all__ = [
    "Terminated",
    "install",
    "exit_code",
    "signal_name",
    "interrupted",
    "exit_now",
    "EXIT_CODES",
    "deferred",
    "allowed",
    "start",
    "take_held",
]


HANDLED = (signal.SIGINT, signal.SIGTERM)
"""The signals that end a run as KILLED."""

EXIT_CODES = tuple(128 + s for s in HANDLED)
"""The exit codes of a command ended by one of them (130, 143)."""

JOIN_POLL_SECONDS = 0.05
"""How often the main thread wakes while it waits for a worker (a signal wakes it anyway)."""

CANCEL_WAIT_SECONDS = 0.2
"""How long an interrupted caller waits for its worker to stop at the next chunk boundary (a
chunk takes tens of milliseconds; a compilation cannot be stopped and is left to the daemon)."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the main thread is, like ``KeyboardInterrupt`` for SIGINT."""

    def __init__(self, signum: int = signal.SIGTERM):
        super().__init__(signal_name(signum))
        self.signum = signum


def _raise_terminated(signum, frame) -> None:
    raise Terminated(signum)


def install() -> None:
    """Make SIGTERM raise :class:`Terminated` and SIGINT ``KeyboardInterrupt`` (main thread only).

    Also hooks :func:`sys.unraisablehook`: a signal that lands while a finalizer runs (a
    ``__del__``, a weakref callback during garbage collection) raises there, where Python can
    only print "Exception ignored" with a traceback and drop it, so the command would go on.
    The hook delivers such a signal again instead, to be raised in the code that was running.
    """
    if threading.current_thread() is not threading.main_thread():
        return
    signal.signal(signal.SIGTERM, _raise_terminated)
    if signal.getsignal(signal.SIGINT) is signal.SIG_DFL:  # a parent reset it; ignored (nohup) stays so
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if sys.unraisablehook is not _redeliver:
        _previous_hook.append(sys.unraisablehook)
        sys.unraisablehook = _redeliver


_previous_hook: list = []
_redelivered: list[int] = []

REDELIVER_SECONDS = 0.01
"""Delay before a signal dropped in a finalizer is raised again."""


def _raise_redelivered(signum, frame) -> None:
    if _redelivered:
        signal.raise_signal(_redelivered.pop())  # the handler of the original signal raises here


def _redeliver(unraisable) -> None:
    if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt):
        # Raised again by SIGALRM 10 ms from now, once the main thread is back in its own code:
        # any Python call from here (raise_signal, os.kill, a thread) would run the handler
        # at once, inside this hook, where it would be dropped again.
        _redelivered.append(signal_number(unraisable.exc_value))
        signal.signal(signal.SIGALRM, _raise_redelivered)
        signal.setitimer(signal.ITIMER_REAL, REDELIVER_SECONDS)
        return
    (_previous_hook[-1] if _previous_hook else sys.__unraisablehook__)(unraisable)


def signal_number(exc: BaseException) -> int:
    return getattr(exc, "signum", signal.SIGINT)


def exit_code(exc: BaseException) -> int:
    """The shell's convention for a process ended by a signal: 128 + its number."""
    return 128 + signal_number(exc)


def signal_name(signum: int) -> str:
    return signal.Signals(signum).name


def interrupted(exc: BaseException, prog: str) -> int:
    """Say on stderr what an interrupt ended (the runs marked KILLED, if any); the exit code."""
    runs = getattr(exc, "killed_runs", [])
    what = f"run {', '.join(runs)} marked KILLED in MLflow" if runs else "no run was in progress"
    print(f"{prog}: interrupted by {signal_name(signal_number(exc))}; {what}", file=sys.stderr, flush=True)
    return exit_code(exc)


def exit_now(code: int) -> None:
    """End the process at once with ``code`` (``os._exit``), once the logs and streams are flushed.

    For a command ended by a signal: its runs are already ended, and the interpreter's
    shutdown would otherwise join threads (a compiled worker finishing its chunk), run the
    libraries' exit handlers and restore the default SIGINT action, where a second Ctrl-C
    would print a traceback or end the process by the signal instead of with its exit code.
    """
    import logging
    import os

    with deferred():
        logging.shutdown()
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)


def start(process) -> None:
    """``process.start()`` of a forking :mod:`multiprocessing` process, SIGINT and SIGTERM held
    across the fork; its target calls :func:`take_held` inside its ``try``.

    A signal that reached a child while Python ran its after-fork hooks raised inside them,
    before the child's own ``try`` could take it: "Exception ignored ... KeyboardInterrupt" on
    the terminal. Held, it is taken as the parent returns, and by the child in its ``try``.
    """
    before = signal.pthread_sigmask(signal.SIG_BLOCK, HANDLED)
    try:
        process.start()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


def take_held() -> None:
    """In a child of :func:`start`: take SIGINT and SIGTERM again (one that came meanwhile, now)."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, HANDLED)


_depth = 0
_pending: list[int] = []
_held: list[dict] = []
"""The handlers the outermost :func:`deferred` block replaced (one entry while it runs)."""


def _install(handlers: dict) -> None:
    """Put back handlers read by ``signal.getsignal`` (None: one not installed from Python)."""
    for s, handler in handlers.items():
        if handler is not None:
            signal.signal(s, handler)


def _deliver_pending() -> None:
    if _pending:
        signum = _pending[0]
        _pending.clear()
        signal.raise_signal(signum)  # runs the handler in place now, which raises here


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM for the block; one that arrived is delivered when it ends.

    Nested blocks defer to the outermost; :func:`allowed` lets them through again inside it.
    Outside the main thread signals never interrupt Python code, so there is nothing to hold.
    """
    global _depth
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if _depth:
        _depth += 1
        try:
            yield
        finally:
            _depth -= 1
        return
    previous = {s: signal.getsignal(s) for s in HANDLED}
    for s in HANDLED:
        if previous[s] not in (signal.SIG_IGN, None):
            signal.signal(s, lambda signum, frame: _pending.append(signum))
    _depth = 1
    _held.append(previous)
    try:
        yield
    finally:
        _depth = 0
        _held.pop()
        _install(previous)
        _deliver_pending()


@contextlib.contextmanager
def allowed() -> Iterator[None]:
    """Inside a :func:`deferred` block, let SIGINT and SIGTERM through for this block, then hold them again.

    For code that holds signals through its bookkeeping and takes them only in its long,
    harmless part: a study worker holds them through Optuna's loop (asking, telling, heartbeat
    threads, stale checks: a signal in any of them left a trial RUNNING with a heartbeat thread
    that kept the process alive, or failed without its re-run) and lets them through while a
    trial trains. One that arrived while they were held is raised as this block starts. Outside
    a deferred block (or the main thread) it changes nothing.
    """
    global _depth
    if not _depth or threading.current_thread() is not threading.main_thread():
        yield
        return
    depth, holding = _depth, {s: signal.getsignal(s) for s in HANDLED}
    _install(_held[-1])
    _depth = 0
    try:
        _deliver_pending()
        yield
    finally:
        _depth = depth
        _install(holding)
