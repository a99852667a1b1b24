"""One training run as a plain function: settings in, :class:`RunResult` out.

Tracking, figures and the command line sit on top of this; studies and experiments call it
directly, many times per process.
"""

from __future__ import annotations

from collections.abc import Callable

from mcq.result import RunResult
from mcq.settings import Settings, fast_engine_unsupported

__all__ = ["engine_for", "train"]


def engine_for(settings: Settings) -> str:
    """The engine that will run ``settings``: 'auto' resolves to 'fast' when it can, else 'gym'."""
    if settings.engine == "auto":
        return "gym" if fast_engine_unsupported(settings) else "fast"
    return settings.engine


def train(settings: Settings, progress: Callable[[int], None] | None = None) -> RunResult:
    """Run the engine :func:`engine_for` names; ``progress(episode)`` reports advance.

    ``result.engine`` says which engine ran.
    """
    engine = engine_for(settings)
    if engine == "fast":
        from mcq.fast_engine import run_fast

        return run_fast(settings, progress)
    if engine == "gym":
        from mcq.gym_engine import run_gym

        return run_gym(settings, progress)
    raise ValueError(f"engine={settings.engine!r} is not allowed")
