"""How long a sweep's up-front check takes: the price of refusing a bad combination before any job.

``python -m mcq -m ...`` validates every combination of a sweep before the first job runs
(:func:`mcq.config.check.check_command_line`), so the check is paid by every multirun and must
stay small beside it: 10,000 combinations are meant to check in under 2 s. These are wall times
of the check itself, in this process, as the CLI calls it, with its CPU time beside them
(medians; the first call, which imports Hydra and initializes its config loader, is left out).
"""

from __future__ import annotations

import statistics
import time

from mcq.config.check import JOB_CHECK_LIMIT, check_command_line
from mcq.config.schema import CONF_DIR, settings_from_config

__all__ = ["SWEEPS", "config_check_section"]

SWEEPS = (
    (
        "10,000 combinations (4 keys x 10 values)",
        [
            "agent.alpha=" + ",".join(f"0.{i}" for i in range(1, 10)) + ",0.95",
            "agent.gamma=" + ",".join(f"0.9{i}" for i in range(10)),
            "agent.epsilon=" + ",".join(f"0.{i}5" for i in range(10)),
            "run.seed=range(0,10)",
        ],
    ),
    ("exp3: 240 combinations (6 modalities x 2 bins x 20 seeds)", ["+experiment=exp3"]),
)
"""The sweeps timed: the issue's size, and the largest paper experiment."""


def _time(overrides: list[str], repeats: int) -> tuple[float, float, int]:
    """(median wall seconds, median CPU seconds of this process, combinations checked)."""
    walls, cpus, checked = [], [], 0
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        checked = check_command_line(CONF_DIR, "config", overrides, settings_from_config, True, ("experiment",))
        walls.append(time.perf_counter() - wall)
        cpus.append(time.process_time() - cpu)
    return statistics.median(walls), statistics.median(cpus), checked


def config_check_section(repeats: int, quick: bool = False) -> None:
    """Print the check time of each sweep in :data:`SWEEPS`."""
    print(f"sweep check before the first job (medians of {repeats}; above {JOB_CHECK_LIMIT:,} it samples):")
    _time(["run.seed=0,1"], 1)  # imports and Hydra's first initialization, not timed
    for label, overrides in SWEEPS[1:] if quick else SWEEPS:
        wall, cpu, checked = _time(overrides, repeats)
        print(f"  {label}: {checked:,} checked in {wall:.2f} s ({cpu:.2f} s of CPU)")
