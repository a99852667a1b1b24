"""Q-values seen on the x-v plane, whatever the modality.

Fig. 2 of the paper shows each action's value over the (x, v) grid. With two channels that
is the table itself. With more, each (x, v) cell holds many states (one per combination of
the other channels' bins); the cell shows the mean over the states in it that the agent
visited, since unvisited states still hold their random initial values and would only add
noise. A modality without v (FM4) has a single v row.

Either way the projection says which cells hold a visited state: the table's ``states`` are
the states the agent ever saw (both engines record them alike), so a figure can tell a cell
the agent chose an action in from one still holding its random initial values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mcq.core.q_table import QTableData

__all__ = ["Projection", "project_xv", "xv_channels"]


@dataclass
class Projection:
    values: np.ndarray  # (n_x, n_v, 3), NaN where no visited state projects
    visited: np.ndarray  # bool (n_x, n_v): some visited state projects onto the cell
    axes: tuple[str, str]  # channel names on the two axes ('-' for an absent one)
    extent: tuple[float, float, float, float]  # x_low, x_high, v_low, v_high
    method: str  # how it was projected, for the figure title


def xv_channels(channels) -> tuple[int, int | None]:
    """The channels on the plane's two axes: x (or the first), and v, another one, or none."""
    channels = list(channels)
    ix = channels.index("x") if "x" in channels else 0
    iv = channels.index("v") if "v" in channels else (1 if len(channels) > 1 and ix != 1 else None)
    return ix, iv


def project_xv(table: QTableData, channels, bins, low, high) -> Projection:
    channels = list(channels)
    bins = [int(b) for b in bins]
    ix, iv = xv_channels(channels)
    nx = bins[ix]
    nv = bins[iv] if iv is not None else 1
    ext = (
        float(low[ix]),
        float(high[ix]),
        float(low[iv]) if iv is not None else -1.0,
        float(high[iv]) if iv is not None else 1.0,
    )
    axes = (channels[ix], channels[iv] if iv is not None else "-")
    cells = np.unravel_index(table.states, tuple(bins))
    cx = cells[ix]
    cv = cells[iv] if iv is not None else np.zeros_like(cx)
    flat = cx * nv + cv
    visited = np.zeros(nx * nv, dtype=bool)
    visited[flat] = True
    visited = visited.reshape(nx, nv)
    if len(channels) == 2 and table.full is not None:
        vals = table.full.reshape(bins[0], bins[1], 3)
        if ix == 1:
            vals = vals.transpose(1, 0, 2)
        return Projection(vals.astype(np.float64), visited, axes, ext, "whole table")
    sums = np.zeros((nx * nv, 3))
    counts = np.zeros(nx * nv)
    np.add.at(sums, flat, table.values)
    np.add.at(counts, flat, 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        vals = (sums / counts[:, None]).reshape(nx, nv, 3)
    others = [c for i, c in enumerate(channels) if i not in (ix, iv)]
    method = f"mean over visited states of {', '.join(others)}" if others else "visited states"
    return Projection(vals, visited, axes, ext, method)
