"""One training run as a plain function: settings in, :class:`RunResult` out.

Tracking, figures and the command line sit on top of this; studies and experiments call it
directly, many times per process.
"""

from __future__ import annotations

from collections.abc import Callable

from mcq.core.result import Progress, RunResult
from mcq.core.settings import Engine, Settings

__all__ = ["train"]


def train(settings: Settings, progress: Callable[[Progress], None] | None = None) -> RunResult:
    """Run the engine ``settings.engine`` names; ``progress(Progress)`` reports advance (raise there to stop).

    Both engines give the same result, bit for bit; ``result.engine`` says which one ran.
    """
    if settings.engine == Engine.fast:
        from mcq.engines.fast_engine import run_fast

        return run_fast(settings, progress)
    from mcq.engines.gym_engine import run_gym

    return run_gym(settings, progress)
