"""``python -m mcq``: one tracked training run per Hydra job.

A thin shell: check the overrides, let Hydra compose (and sweep), hand the plain config to
:func:`tracked_run`, print a short summary. Bad input ends with one line on stderr and exit
code 2 before any run is logged.
"""

from __future__ import annotations

import gc
import sys
import time
from pathlib import Path

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"
EXIT_BAD_INPUT = 2

__all__ = ["main", "tracked_run", "CONF_DIR"]


def tracked_run(cfg: dict, show_progress: bool = True, echo=print):
    """Validate ``cfg``, train once, log to MLflow when enabled; returns (result, summary, run_id)."""
    from mcq.settings import settings_from_dict
    from mcq.training import engine_for, train

    settings = settings_from_dict(cfg)
    with _Progress(settings.run.max_episodes, show_progress) as progress:
        if not settings.tracking.enabled:
            started = time.perf_counter()
            result = train(settings, progress)
            progress.close()
            from mcq.metrics import summary_metrics

            summary = summary_metrics(result.rewards, result.lengths, result.won, settings.run.wins_to_solve)
            summary["wall_seconds"] = time.perf_counter() - started
            _report(result, summary, None, settings, echo)
            return result, summary, None
        from mcq.tracking import RunTracker, run_name, run_tags

        engine = engine_for(settings)  # 'auto' resolved: the tag names the engine that runs
        with RunTracker(
            settings.tracking,
            run_name(settings),
            settings.to_dict(),
            run_tags(settings, engine),
            figures=settings.tracking.figures,
        ) as tracker:
            started = time.perf_counter()
            result = train(settings, progress)
            progress.close()
            summary = tracker.log_result(result, wall_seconds=time.perf_counter() - started)
        _report(result, summary, tracker.run_id, settings, echo)
        return result, summary, tracker.run_id


class _Progress:
    """Episode progress bar, created on the first report so that set-up time is not counted.

    tqdm's ``delay`` keeps it hidden on runs shorter than a second.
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

            self.bar = tqdm(total=self.total, unit="ep", delay=1.0, leave=False, file=sys.stderr, dynamic_ncols=True)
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


def _report(result, summary, run_id, settings, echo) -> None:
    s = settings
    if summary.get("solved"):
        head = f"solved in {int(summary['episodes_to_solve'])} episodes"
    else:
        head = f"not solved in {result.episodes} episodes (best streak {int(summary['max_win_streak'])})"
    echo(
        f"mcq: {s.modality.label} seed {s.run.seed}: {head}; reward min/mean/max "
        f"{summary['reward_min']:.0f}/{summary['reward_mean']:.1f}/{summary['reward_max']:.0f}; "
        f"{result.steps_total} steps in {result.train_seconds:.2f} s"
    )
    if run_id:
        echo(f"mcq: MLflow run {run_id} in experiment '{s.tracking.experiment}' at {s.tracking.uri}")
        echo(f"mcq: open the UI with: mlflow ui --backend-store-uri {s.tracking.uri}")


def _hydra_entry(argv: list[str]) -> None:
    import hydra
    from omegaconf import OmegaConf

    from mcq.settings import ConfigError
    from mcq.store import StoreError

    @hydra.main(config_path=str(CONF_DIR), config_name="config", version_base="1.3")
    def _job(cfg) -> float | None:
        try:
            _, summary, _ = tracked_run(OmegaConf.to_container(cfg, resolve=True))
        except ConfigError as exc:
            print(f"mcq: error: {exc}", file=sys.stderr)
            sys.exit(EXIT_BAD_INPUT)
        except StoreError as exc:
            print(f"mcq: error: {exc}", file=sys.stderr)
            sys.exit(exc.exit_code)
        return summary.get("episodes_to_solve")

    sys.argv = [sys.argv[0], *argv]
    _job()


def main(argv: list[str] | None = None) -> int:
    entry_point = argv is None  # called as the process's command, which ends right after
    argv = list(sys.argv[1:] if argv is None else argv)
    from mcq import signals

    signals.install()
    try:
        return _main(argv, entry_point)
    except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM, also while Hydra is imported
        return signals.interrupted(exc, "mcq")


def _main(argv: list[str], entry_point: bool) -> int:
    from hydra._internal.utils import get_args_parser

    from mcq.config_check import check_overrides
    from mcq.settings import ConfigError, settings_from_dict

    try:
        args = get_args_parser().parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    informational = args.help or args.hydra_help or args.info or args.cfg or args.shell_completion
    if not informational:
        try:
            check_overrides(CONF_DIR, "config", list(args.overrides), settings_from_dict)
        except ConfigError as exc:
            print(f"mcq: error: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
    try:
        _hydra_entry(argv)
    finally:
        if entry_point:
            # Spare the interpreter's final garbage collection a walk over MLflow's and
            # matplotlib's objects (about a second of every run); the process exits next.
            gc.freeze()
    return 0
