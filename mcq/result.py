"""What one training run returns: per-episode arrays, tables, trajectories. No I/O here."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mcq.q_table import QTableData
from mcq.settings import Settings

__all__ = ["Trajectories", "RunResult"]


@dataclass
class Trajectories:
    """The (x, v) path and actions of the recorded episodes, concatenated.

    Episode ``episodes[i]`` occupies rows ``offsets[i]:offsets[i + 1]``: its T + 1 states,
    start to end, with the action taken in each; the final state's action is -1.
    """

    episodes: np.ndarray  # int64 (k,), 1-based episode numbers
    offsets: np.ndarray  # int64 (k + 1,)
    x: np.ndarray  # float32 (rows,)
    v: np.ndarray  # float32 (rows,)
    action: np.ndarray  # int8 (rows,)

    def episode(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        a, b = self.offsets[i], self.offsets[i + 1]
        return self.x[a:b], self.v[a:b], self.action[a:b]

    def equals(self, other: Trajectories) -> bool:
        return all(
            np.array_equal(getattr(self, n), getattr(other, n)) for n in ("episodes", "offsets", "x", "v", "action")
        )


@dataclass
class RunResult:
    """One training run, complete enough to recompute every metric and figure from it."""

    settings: Settings
    engine: str
    rewards: np.ndarray  # float64 (episodes,)
    lengths: np.ndarray  # int64 (episodes,)
    won: np.ndarray  # bool (episodes,)
    epsilons: np.ndarray  # float64 (episodes,), the epsilon used in each episode
    q_table: QTableData
    snapshots: dict[int, QTableData] = field(default_factory=dict)
    trajectories: Trajectories | None = None
    train_seconds: float = 0.0
    q_table_bytes: int = 0

    @classmethod
    def from_buffers(cls, settings, engine, n, episodes, table, snapshots, trajectories, seconds) -> RunResult:
        """The result of an engine that filled per-episode buffers sized for ``max_episodes``.

        ``episodes`` is (rewards, lengths, won, epsilons); only the ``n`` episodes run are
        kept, and ``table`` (a :class:`mcq.q_table.QTable`) is exported storage-free.
        """
        rewards, lengths, won, epsilons = (a[:n] for a in episodes)
        return cls(
            settings=settings,
            engine=engine,
            rewards=rewards,
            lengths=lengths,
            won=won,
            epsilons=epsilons,
            q_table=table.data(),
            snapshots=snapshots,
            trajectories=trajectories,
            train_seconds=seconds,
            q_table_bytes=table.nbytes,
        )

    @property
    def episodes(self) -> int:
        return int(self.rewards.size)

    @property
    def states_visited(self) -> int:
        return int(self.q_table.states.size)

    @property
    def steps_total(self) -> int:
        return int(self.lengths.sum())
