"""A forked child that never outlives the process that forked it.

Linux sends a chosen signal to a child when its parent ends, however it ends (SIGKILL
included), once the child asks with ``prctl(PR_SET_PDEATHSIG)``; elsewhere the child learns of
it when its pipe to the parent closes. The forked launcher's workers ask for SIGTERM (they
end their run KILLED); the tracking process (:mod:`mcq.tracking.tracking_process`) for SIGKILL until
it is handed a run (it holds nothing worth ending), then for nothing (0), to end that run.
"""

from __future__ import annotations

import ctypes
import os

__all__ = ["die_with_parent"]

_PR_SET_PDEATHSIG = 1


def die_with_parent(parent: int, signum: int) -> bool:
    """Ask for ``signum`` (0: none) when process ``parent`` ends; False when it has already ended."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signum)
    except (OSError, AttributeError):  # not Linux
        pass
    return os.getppid() == parent  # else it ended before the request
