"""A figure's fixed part (its axes, ticks, scales, static labels), built once and drawn on run after run.

A sweep's worker draws the same five figures for every run it trains, and with matplotlib the
fixed part is what costs: an Axes is about 6 ms to make, and each of its ticks is five artists,
about 1 ms each, before anything is drawn. Matplotlib's own way to draw the same figure again
with other data is to keep the artists and change what they show (what its animations do), so
a :class:`Layout` keeps the figure, and :meth:`Layout.reset` takes a run's artists off again:

- every artist a run added to a panel or to the figure (lines, images, collections, texts,
  legends) is removed;
- the texts the layout was built with (titles, axis labels) get their built text back;
- each panel's limits, autoscaling, data limits and property cycle are as built, so a run
  that autoscales sees what a new Axes would.

Colour bars own their axes' artists (a ``Colorbar`` replaces its solids itself); their axes
are not panels, and the layout leaves them to the colour bar's mappable.

:func:`reused` hands out one layout per key and process; a test compares every figure drawn
on a reused layout with the same figure drawn on a new one, pixel for pixel.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Hashable, Iterator, Sequence
from typing import Any

from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.transforms import Bbox

__all__ = ["Layout", "reused"]


class Layout:
    """A built figure: ``panels`` are the axes runs draw on; ``parts`` hold what a run updates."""

    def __init__(self, fig: Figure, panels: Sequence[Axes], **parts: Any):
        self.fig, self.panels, self.parts = fig, list(panels), parts
        self._fig_children = set(self._figure_artists())
        self._children = {ax: set(ax.get_children()) for ax in self.panels}
        texts = [t for ax in self.panels for t in (ax.title, ax.xaxis.label, ax.yaxis.label)]
        self._texts = [(t, t.get_text()) for t in [*texts, *fig.texts]]
        self._views = [
            (ax, ax.get_xlim(), ax.get_ylim(), ax.get_autoscalex_on(), ax.get_autoscaley_on()) for ax in self.panels
        ]

    def _figure_artists(self) -> list:
        f = self.fig
        return [*f.texts, *f.legends, *f.lines, *f.patches, *f.images, *f.artists]

    def reset(self) -> None:
        """The layout as built: a run's artists removed, texts, views and colour cycles restored."""
        for artist in self._figure_artists():
            if artist not in self._fig_children:
                artist.remove()
        for ax in self.panels:
            built = self._children[ax]
            for artist in [
                *ax.lines,
                *ax.collections,
                *ax.images,
                *ax.patches,
                *ax.texts,
                *ax.artists,
                ax.get_legend(),
            ]:
                if artist is not None and artist not in built:
                    artist.remove()
        for text, value in self._texts:
            text.set_text(value)
        for ax, xlim, ylim, auto_x, auto_y in self._views:
            ax.set_xlim(xlim)
            ax.set_ylim(ylim)
            ax.set_autoscalex_on(auto_x)
            ax.set_autoscaley_on(auto_y)
            ax.dataLim.set(Bbox.null())
            ax.ignore_existing_data_limits = True
            ax.set_prop_cycle(None)


_LAYOUTS: dict[Hashable, Layout] = {}


@contextlib.contextmanager
def reused(key: Hashable, build: Callable[[], Layout]) -> Iterator[Layout]:
    """The layout of ``key`` in this process (built on first use), reset when the block leaves.

    A layout in use is out of the cache, so a second block asking for the same key at the same
    time (another thread) builds its own. A block that raises leaves its layout half drawn, so
    the layout is dropped and the next use builds a new one.
    """
    layout = _LAYOUTS.pop(key, None) or build()
    yield layout
    layout.reset()
    _LAYOUTS[key] = layout
