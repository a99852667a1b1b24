"""Feedback channels: what the agent is allowed to observe of MountainCar.

Six channels exist, in this fixed order: ``x``, ``v`` (the environment's position and
velocity), ``x_prev``, ``v_prev`` (the previous step's) and the deltas ``dx = x - x_prev``,
``dv = v - v_prev``. On the first step of an episode the previous values equal the current
ones. A modality is a subset of channels (Table II of the paper).

The channel values are computed in float64 from the environment's float32 observation by
one compiled function, :func:`channel_values`, which both engines call, so the arithmetic
cannot drift between them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mcq.core.mountain_car import FORCE, GRAVITY, MAX_POSITION, MAX_SPEED, MIN_POSITION

__all__ = [
    "CHANNELS",
    "MODALITIES",
    "PRESETS_WITH_BOUNDS",
    "BOUNDS_MODES",
    "UNITS",
    "channel_ids",
    "channel_bounds",
    "channel_values",
    "modality_label",
]

CHANNELS: tuple[str, ...] = ("x", "v", "x_prev", "v_prev", "dx", "dv")

#: Table II of the paper, with FM4 done right (position only): FM0 the environment's own
#: observation; FM1 adds the previous step's position and velocity; FM2 the change since the
#: previous step; FM3 all six channels; FM4 withholds velocity (the paper's code still passed
#: it; this does not).
MODALITIES: dict[str, tuple[str, ...]] = {
    "fm0": ("x", "v"),
    "fm1": ("x", "v", "x_prev", "v_prev"),
    "fm2": ("x", "v", "dx", "dv"),
    "fm3": ("x", "v", "x_prev", "v_prev", "dx", "dv"),
    "fm4": ("x",),
}

#: Presets beyond Table II, as (channels, per-channel bounds). ``fm4_paper`` is the paper
#: code's FM4 channel defect: it passed (x, v) and broadcast x's bounds over both, so velocity
#: was still seen, squeezed into a few of x's bins; set beside fm4 (x only). It reproduces
#: that defect only: the agent keeps mcq's goal step (target ``agent.goal_reward``, no
#: bootstrap; the paper code bootstrapped from max Q(s') there) and mcq's clipped bins (the
#: paper code did not clip; it matters only at x = 0.6, past the goal).
PRESETS_WITH_BOUNDS: dict[str, tuple[tuple[str, ...], dict[str, list[float]]]] = {
    "fm4_paper": (("x", "v"), {"v": [MIN_POSITION, MAX_POSITION]}),
}

# Bounds per channel. "physical" uses the environment's bounds for the state channels
# and the tightest bounds one ordinary step allows for the deltas: |dx| <= max_speed
# because position moves by the (clipped) velocity, and |dv| <= force + gravity because
# that is the largest change one step's acceleration makes. The one exception, the
# left-wall stop that zeroes a negative velocity, lands in dv's top bin by clipping.
# "paper" reproduces the paper code's doubled bounds for the deltas.
_PHYSICAL = {
    "x": (MIN_POSITION, MAX_POSITION),
    "v": (-MAX_SPEED, MAX_SPEED),
    "x_prev": (MIN_POSITION, MAX_POSITION),
    "v_prev": (-MAX_SPEED, MAX_SPEED),
    "dx": (-MAX_SPEED, MAX_SPEED),
    "dv": (-(FORCE + GRAVITY), FORCE + GRAVITY),
}
_PAPER = {
    **_PHYSICAL,
    "dx": (2 * MIN_POSITION, 2 * MAX_POSITION),
    "dv": (-2 * MAX_SPEED, 2 * MAX_SPEED),
}
BOUNDS_MODES: dict[str, dict[str, tuple[float, float]]] = {"physical": _PHYSICAL, "paper": _PAPER}

#: Each channel's unit, for axis labels. MountainCar measures position in a unit of its own
#: and time in steps: a velocity, and one step's change of position, is position units per
#: step; one step's change of velocity is position units per step squared.
UNITS: dict[str, str] = {
    "x": "position units",
    "v": "position units / step",
    "x_prev": "position units",
    "v_prev": "position units / step",
    "dx": "position units / step",
    "dv": "position units / step²",
}


def channel_ids(channels) -> np.ndarray:
    """Map channel names to their positions in :data:`CHANNELS` (raises on unknown names)."""
    ids = []
    for name in channels:
        if name not in CHANNELS:
            raise ValueError(f"unknown channel {name!r}; allowed: {', '.join(CHANNELS)}")
        ids.append(CHANNELS.index(name))
    return np.asarray(ids, dtype=np.int64)


def channel_bounds(channels, mode: str = "physical", overrides=None) -> tuple[np.ndarray, np.ndarray]:
    """Low and high bound of each named channel: the bounds mode, then per-channel ``overrides``.

    ``overrides`` maps a channel to its ``[low, high]`` (a modality's ``bounds``, such as the
    paper code's FM4 that squeezed velocity into position's bounds). This is the one place
    channel bounds are decided: the grid, the observation wrapper's space and the figures' axes
    all come from here.
    """
    if mode not in BOUNDS_MODES:
        raise ValueError(f"unknown bounds mode {mode!r}; allowed: {', '.join(BOUNDS_MODES)}")
    channels = list(channels)
    table = BOUNDS_MODES[mode]
    low = np.array([table[c][0] for c in channels], dtype=np.float64)
    high = np.array([table[c][1] for c in channels], dtype=np.float64)
    for name, (lo, hi) in (overrides or {}).items():
        i = channels.index(name)
        low[i], high[i] = lo, hi
    return low, high


def modality_label(name: str, channels) -> str:
    """The modality's name when its channels are that preset's, else the channels joined by '+'.

    A user may override ``modality.channels`` while the group still says ``fm0``; labelling
    such a run ``fm0`` would mislead every table built from the tags.
    """
    channels = tuple(channels)
    if MODALITIES.get(name) == channels:
        return name
    return "+".join(channels)


@njit(cache=True, nogil=True)
def channel_values(x, v, x_prev, v_prev, ids, out):
    """Write the selected channels of one step into ``out`` (float64)."""
    x = np.float64(x)
    v = np.float64(v)
    x_prev = np.float64(x_prev)
    v_prev = np.float64(v_prev)
    for k in range(ids.shape[0]):
        c = ids[k]
        if c == 0:
            out[k] = x
        elif c == 1:
            out[k] = v
        elif c == 2:
            out[k] = x_prev
        elif c == 3:
            out[k] = v_prev
        elif c == 4:
            out[k] = x - x_prev
        else:
            out[k] = v - v_prev
