"""Python's cyclic garbage collector held off while ``python -m mcq`` imports its libraries.

A collection of the oldest generation walks every object the process holds, and importing
Hydra, numba, MLflow with SQLAlchemy and matplotlib creates some 400,000 of them: the
collections the imports themselves set off cost a tracked run about 1.5 CPU s (eight full
collections, the last ones 0.3-0.4 s each; an untracked run 0.4 s). Modules, classes and
functions live as long as the process, so there is nothing among them to collect. The
collector is therefore off from the start of the command to the end of its first training
run, and what exists then is moved to the permanent generation (``gc.freeze``), which later
collections skip; the figures' import, later, is held off and frozen the same way. A worker
forked after that (the forked launcher) shares those pages instead of copying the ones a
collection would touch, as Python's documentation of ``gc.freeze`` recommends. The price:
garbage cycles made during start-up are kept for the life of the process; start-up makes few.

Only the command's own process does this (:func:`hold_for_start_up` is called by its entry
point); code that calls mcq as a library keeps its collector as it was.
"""

from __future__ import annotations

import contextlib
import gc
from collections.abc import Iterator

__all__ = ["hold_for_start_up", "release", "held"]

_state = {"start_up": False, "managed": False}


def hold_for_start_up() -> None:
    """Turn the collector off until :func:`release` (the command's entry point calls this first)."""
    if gc.isenabled():
        gc.disable()
        _state.update(start_up=True, managed=True)


def release() -> None:
    """End the start-up hold: freeze what exists, turn the collector back on (once; later calls do nothing)."""
    if _state["start_up"]:
        _state["start_up"] = False
        gc.freeze()
        gc.enable()


@contextlib.contextmanager
def held() -> Iterator[None]:
    """The collector off for the block (an import), and what the block created frozen after it.

    Does nothing outside a command that called :func:`hold_for_start_up`, or while start-up holds it.
    """
    if not _state["managed"] or not gc.isenabled():
        yield
        return
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        gc.enable()
