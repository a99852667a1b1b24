"""Say so while numba compiles the kernel, which is silent and takes 10-20 s on a machine's first run.

numba compiles on the first call and caches the machine code on disk (``cache=True``); a
later process loads it in well under a second. Whether a call will compile is not part of
numba's public API, so the notice relies on two signs: no cache index on disk (the first run
after an install, or after an edit dropped the cache: say it at once), or a first call that
has used :data:`AFTER_SECONDS` of CPU time and still runs (a cached kernel of another
signature, e.g. the first sparse table: say it then). CPU time, the calling thread's own:
on a busy machine (a test suite, a sweep on every core) a load from the cache can take
seconds of wall time, but never seconds of CPU.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from contextlib import contextmanager

from mcq.core.kernel import cache_index

__all__ = ["AFTER_SECONDS", "MESSAGE", "compile_notice"]

AFTER_SECONDS = 2.0
"""CPU seconds after which a first call still running is compiling (loading takes about 0.4)."""
POLL_SECONDS = 0.25
"""How often the watcher reads the calling thread's CPU clock."""
MESSAGE = (
    "mcq: compiling the training kernel (the first run after an install or an edit: 10-20 s; "
    "later runs load it from numba's cache)"
)


def _cached(dispatcher) -> bool:
    index = cache_index(dispatcher)
    return index is None or os.path.exists(index)  # not knowable: leave it to the timer


@contextmanager
def compile_notice(dispatcher, stream=None):
    """Around the first call of ``dispatcher`` in a process: print :data:`MESSAGE` if it compiles."""
    stream = stream or sys.stderr
    if dispatcher.overloads:  # compiled or loaded in this process already
        yield
        return
    said = threading.Event()

    def say() -> None:
        if not said.is_set():
            said.set()
            print(MESSAGE, file=stream, flush=True)

    if not _cached(dispatcher):
        say()
    clock = _thread_clock()
    begun = clock()
    done = threading.Event()

    def watch() -> None:
        while not done.wait(POLL_SECONDS):
            if clock() - begun >= AFTER_SECONDS:
                say()
                return

    watcher = threading.Thread(target=watch, name="mcq-compile-notice", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        done.set()


def _thread_clock():
    """The calling thread's CPU clock, readable from another thread (POSIX); else the wall clock."""
    try:
        cpu = time.pthread_getcpuclockid(threading.get_ident())
    except (AttributeError, OSError):
        return time.monotonic
    return lambda: time.clock_gettime(cpu)
