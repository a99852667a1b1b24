"""One training run as a plain function: settings in, :class:`RunResult` out.

Tracking, figures and the command line sit on top of this; studies and experiments call it
directly, many times per process.
"""

from __future__ import annotations

from collections.abc import Callable

from mcq.result import RunResult
from mcq.settings import Settings

__all__ = ["train"]


def train(settings: Settings, progress: Callable[[int], None] | None = None) -> RunResult:
    """Run the engine named by ``settings.engine``; ``progress(episode)`` reports advance."""
    if settings.engine == "gym":
        from mcq.gym_engine import run_gym

        return run_gym(settings, progress)
    raise ValueError(f"engine={settings.engine!r} is not allowed")
