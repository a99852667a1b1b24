"""Hydra's basic sweeper without its second composition of every job.

Before launching a batch, Hydra's :class:`BasicSweeper` composes every job's config once
(``validate_batch_is_legal``) only to find composition errors early; the launcher then
composes each job again to run it. mcq has already composed and validated every job of the
sweep before Hydra started (:func:`mcq.config_check.check_command_line`, one composition per
distinct choice of config groups), so the sweeper's own pass only repeats work: it was about
40% of an untracked 20-seed sweep. Everything else is the basic sweeper's, so sweeps mean
exactly what they mean in Hydra. (No ``from __future__ import annotations``: Hydra executes
plugin modules outside ``sys.modules``, where dataclasses cannot resolve string annotations.)
"""

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.config_store import ConfigStore


class CheckedSweeper(BasicSweeper):
    """:class:`BasicSweeper` whose jobs were checked by mcq before Hydra started."""

    def validate_batch_is_legal(self, batch: Sequence[Sequence[str]]) -> None:
        """Nothing left to check: mcq validated every job (the command line and the overlays' sweeps)."""


@dataclass
class CheckedSweeperConf:
    _target_: str = "hydra_plugins.mcq_sweeper.checked_sweeper.CheckedSweeper"
    max_batch_size: int | None = None
    params: dict[str, Any] | None = field(default=None)


ConfigStore.instance().store(group="hydra/sweeper", name="checked", node=CheckedSweeperConf, provider="mcq")
