"""Hydra's basic sweeper, with each job's config composed from a cache, and its failures said in one line.

Hydra's basic sweeper composes every job twice, to check its batch and to launch it; this one
hands it :class:`mcq.config.composition.CachedSweepConfigLoader`, which composes once per
choice of config groups and applies each job's values with Hydra's own function, so every
job gets the config Hydra would compose. Everything else is the basic sweeper's
(``hydra.sweeper.params``, batches, the check), and the cache serves every launcher that
composes in the launching process (basic, forked, joblib, submitit).

Around the launcher it masks passwords in the ``multirun.yaml`` Hydra saved, and ends the
sweep with one line at the first job that failed by an error (bad input and store faults stop
it in their own words, :class:`mcq.config.errors.JobFailure`).

No ``from __future__ import annotations``: Hydra executes plugin modules outside
``sys.modules``, where dataclasses cannot resolve string annotations.
"""

from pathlib import Path
from typing import Any

from hydra._internal.core_plugins import basic_sweeper
from hydra.plugins.sweeper import Sweeper
from hydra.types import HydraContext, TaskFunction
from omegaconf import DictConfig

from mcq.config.composition import CachedSweepConfigLoader


class CachedSweeper(Sweeper):
    """Hydra's :class:`BasicSweeper`, whose batch check and launcher compose through
    :class:`CachedSweepConfigLoader`.

    It holds a basic sweeper rather than deriving from one: Hydra's plugin scan executes its
    core plugin modules again (a scan runs whenever its plugin registry is built anew), which
    replaces the ``BasicSweeper`` class whose ``__init__`` names itself, so a subclass defined
    before a scan fails to construct after it. The module's current class is used instead.
    """

    def __init__(self, max_batch_size: int | None = None, params: dict[str, str] | None = None) -> None:
        self.basic = basic_sweeper.BasicSweeper(max_batch_size=max_batch_size, params=params)

    def setup(self, *, hydra_context: HydraContext, task_function: TaskFunction, config: DictConfig) -> None:
        loader = CachedSweepConfigLoader(hydra_context.config_loader.get_search_path())
        context = HydraContext(config_loader=loader, callbacks=hydra_context.callbacks)
        self.basic.setup(hydra_context=context, task_function=task_function, config=config)
        launch, saved = self.basic.launcher.launch, Path(str(config.hydra.sweep.dir)) / "multirun.yaml"

        def launch_checked(*args, **kwargs):
            _mask_file(saved)  # written by the basic sweeper just before its first launch
            try:
                results = launch(*args, **kwargs)
            except Exception as exc:  # the launcher's own work (a job's output folder, its pool)
                _stop(f"the sweep's launcher failed: {type(exc).__name__}: {exc}")
            _stop_at_a_failed_job(results, kwargs.get("initial_job_idx", args[1] if len(args) > 1 else 0))
            return results

        self.basic.launcher.launch = launch_checked

    def sweep(self, arguments: list[str]) -> Any:
        return self.basic.sweep(arguments)


def _stop_at_a_failed_job(results, first: int) -> None:
    """A job that failed by an error (not bad input or a store fault, which stop the sweep in
    their own words) ends the sweep with one line naming the job and the error, exit code 1.

    Hydra's basic sweeper would re-raise the job's error with a traceback instead.
    """
    for i, ret in enumerate(results):
        if ret is not None and ret.status.name == "FAILED":
            exc = ret._return_value  # Hydra's return_value raises it
            _stop(f"job {first + i} ({' '.join(ret.overrides or [])}) failed: {type(exc).__name__}: {exc}")


def _stop(what: str) -> None:
    from mcq.config.errors import EXIT_FAILED, JobFailure
    from mcq.config.masking import masked

    raise JobFailure(EXIT_FAILED, masked("mcq: error: " + " ".join(what.split())))


def _mask_file(path: Path) -> None:
    """Passwords in the URIs of a file Hydra wrote (the sweep's ``multirun.yaml``) masked."""
    from mcq.config.masking import masked

    if path.exists():
        text = path.read_text()
        if masked(text) != text:
            path.write_text(masked(text))
