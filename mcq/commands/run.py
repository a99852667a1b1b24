"""``python -m mcq``: one tracked training run per Hydra job.

A thin shell: check the overrides, let Hydra compose (and sweep), hand the plain config to
:func:`tracked_run`, print a short summary. Bad input ends with one line on stderr and exit
code 2 before any run is logged.
"""

from __future__ import annotations

import sys
import time
from typing import TYPE_CHECKING

from mcq.commands.entry import CONF_DIR, EXIT_BAD_INPUT, App, run
from mcq.tracking import tracking_process

if TYPE_CHECKING:
    from mcq.core.settings import Settings

__all__ = ["main", "tracked_run", "validate", "CONF_DIR", "EXIT_BAD_INPUT"]


def tracked_run(
    cfg,
    show_progress: bool = True,
    echo=print,
    ui_hint: bool = True,
    varying: str = "",
    ids: dict | None = None,
):
    """Train once from :class:`Settings` (or a config to validate), log to MLflow when enabled.

    Returns (result, summary, run_id). ``ui_hint=False`` leaves out the lines with the MLflow UI
    command and the runs link (a multirun prints them once, in its closing summary); ``varying``
    (the job's values of the keys its sweep varies) is named in the summary line; ``ids``, when
    given, receives the run's ``experiment_id`` (for that closing summary's link). The run is
    logged by the command's forked child when it has one (:mod:`mcq.tracking.tracking_process`).
    """
    from mcq.commands.gc_pause import release
    from mcq.config.schema import settings_from_dict
    from mcq.core.settings import Settings
    from mcq.engines.training import train

    settings = cfg if isinstance(cfg, Settings) else settings_from_dict(cfg)
    with _Progress(settings.run.max_episodes, show_progress) as progress:
        if not settings.tracking.enabled:
            started = time.perf_counter()
            result = train(settings, progress)
            release()  # start-up's imports are done (the first run loaded the kernel)
            progress.close()
            from mcq.core.metrics import summary_metrics

            summary = summary_metrics(result.rewards, result.lengths, result.won, settings.run.wins_to_solve)
            summary["wall_seconds"] = time.perf_counter() - started
            _report(result, summary, None, settings, echo, ui_hint, varying)
            return result, summary, None
        from mcq.tracking.run_tracker import run_name, run_tags

        with tracking_process.tracker(
            settings.tracking,
            run_name(settings),
            settings.to_dict(),
            run_tags(settings, str(settings.engine)),
            figures=settings.tracking.figures,
        ) as tracker:

            def report(episode: int) -> None:
                tracker.check()  # a store that failed meanwhile stops the run here
                progress(episode)

            started = time.perf_counter()
            result = train(settings, report)
            release()
            progress.close()
            summary = tracker.log_result(result, wall_seconds=time.perf_counter() - started)
        if ids is not None:
            ids["experiment_id"] = tracker.experiment_id
        _report(result, summary, tracker.run_id, settings, echo, ui_hint, varying, tracker.experiment_id)
        return result, summary, tracker.run_id


class _Progress:
    """Episode progress bar, created on the first report so that set-up time is not counted.

    tqdm's ``delay`` keeps it hidden on runs shorter than a second, and ``disable=None`` when
    stderr is no terminal (a log file or a pipe would get every redraw as text).
    """

    def __init__(self, total: int, show: bool):
        self.total, self.show = total, show
        self.bar = None
        self.done = 0

    def __call__(self, episode: int) -> None:
        if not self.show:
            return
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(
                total=self.total, unit="ep", delay=1.0, leave=False, file=sys.stderr, dynamic_ncols=True, disable=None
            )
        self.bar.update(episode - self.done)
        self.done = episode

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def __enter__(self) -> _Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _report(result, summary, run_id, settings, echo, ui_hint=True, varying="", experiment_id=None) -> None:
    s = settings
    if summary.get("solved"):
        head = f"solved in {int(summary['episodes_to_solve'])} episodes"
    else:
        head = f"not solved in {result.episodes} episodes (best streak {int(summary['max_win_streak'])})"
    echo(
        f"mcq: {s.modality.label}{f' [{varying}]' if varying else ''} seed {s.run.seed}: {head}; reward min/mean/max "
        f"{summary['reward_min']:.0f}/{summary['reward_mean']:.1f}/{summary['reward_max']:.0f}; "
        f"{result.steps_total} steps in {result.train_seconds:.2f} s"
    )
    if run_id:
        echo(f"mcq: MLflow run {run_id} in experiment '{s.tracking.experiment}' at {s.tracking.uri}")
        if ui_hint:
            echo(f"mcq: open the UI with: mlflow ui --backend-store-uri {s.tracking.uri}")
            if experiment_id is not None:  # MLflow 3 opens an experiment on its GenAI page; this is its runs table
                from mcq.tracking.experiment_notes import runs_link

                echo(f"mcq: then the runs: {runs_link(experiment_id)}")


def validate(cfg) -> Settings:
    """A composed config as checked :class:`Settings`, refused when the run cannot fit in memory."""
    from mcq.config.memory import preflight
    from mcq.config.schema import settings_from_config

    settings = settings_from_config(cfg)
    preflight(settings)
    return settings


def warm_up(cfg) -> None:
    """What a sweep's forked workers would each load again, loaded once before they fork.

    The compiled kernels (a one-episode run of the first job's settings, evaluated: about
    0.5 s a process), matplotlib and the figures when the jobs draw them (about 0.4 s a
    process), and MLflow with the store, which every worker's runs log to.
    """
    from mcq.config.schema import settings_from_dict
    from mcq.engines.training import train

    settings = validate(cfg)
    config = settings.to_dict()
    run = {**config["run"], "max_episodes": 1, "solve_rule": "none"}
    train(
        settings_from_dict(
            {**config, "run": run, "eval": {**config["eval"], "every": 1}, "tracking": {"enabled": False}}
        )
    )
    if settings.tracking.enabled and settings.tracking.figures:
        from mcq.commands.gc_pause import held

        with held():  # as the jobs would import it (mcq.tracking.run_tracker.record)
            import mcq.plots.run_figures  # noqa: F401
    if settings.tracking.enabled:  # MLflow's modules, not a store: a connection must not cross a fork
        import mlflow.store.tracking.sqlalchemy_store  # noqa: F401

        import mcq.tracking.run_tracker  # noqa: F401


def _job(settings: Settings) -> dict:
    """One job; returns what :class:`mcq.commands.sweep_summary.SweepSummary` sums up over a multirun."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    from mcq.commands.sweep_summary import swept_overrides

    multirun = HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN
    # Jobs side by side (every launcher but basic) would draw their bars over each other on one
    # terminal line; their one-line summaries and the sweep's closing summary say what finished.
    bar = not multirun or HydraConfig.get().runtime.choices.get("hydra/launcher") == "basic"
    ids: dict = {}
    _, summary, run_id = tracked_run(
        settings, show_progress=bar, ui_hint=not multirun, varying=swept_overrides(), ids=ids
    )
    solved = bool(summary.get("solved"))
    return {
        "status": "FINISHED",
        "solved": solved,
        "episodes_to_solve": int(summary["episodes_to_solve"]) if solved else None,
        "run_id": run_id,
        "tracking_uri": settings.tracking.uri,
        "experiment_id": ids.get("experiment_id"),
    }


APP = App(
    prog="mcq",
    config_name="config",
    validate=validate,
    job=_job,
    multirun=True,
    overlays=("experiment",),
    at_end=tracking_process.end,
)


def main(argv: list[str] | None = None) -> int:
    if argv is None:  # the process's own command: no garbage collection while it imports (mcq.commands.gc_pause)
        from mcq.commands.gc_pause import hold_for_start_up

        hold_for_start_up()
        tracking_process.start(sys.argv[1:])  # MLflow imported by a child meanwhile (ended by APP.at_end)
    return run(APP, argv)
