"""One seeding block: every random stream of a run derives from ``run.seed`` here.

Three independent streams: the environment's (Gymnasium seeds its own generator from the
seed on the first reset, and the fast engine builds the same generator), the agent's
exploration stream, and the key that hashes initial Q-values. Spawn keys keep them
independent and give the same streams in every process and on every engine.
"""

from __future__ import annotations

import numpy as np

__all__ = ["env_rng", "agent_rng", "q_init_key"]

_AGENT_STREAM = 1
_Q_INIT_STREAM = 2


def env_rng(seed: int) -> np.random.Generator:
    """The generator Gymnasium's ``reset(seed=seed)`` installs (``PCG64(SeedSequence(seed))``)."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))


def agent_rng(seed: int) -> np.random.Generator:
    """Exploration stream: the epsilon test and the random action."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(_AGENT_STREAM,))))


def q_init_key(seed: int) -> np.uint64:
    """Key of the hash that gives each (state, action) its initial value."""
    return np.random.SeedSequence(seed, spawn_key=(_Q_INIT_STREAM,)).generate_state(1, dtype=np.uint64)[0]
