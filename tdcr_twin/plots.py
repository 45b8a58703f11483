"""Figures for files, without pyplot: no backend to choose, no global figure list to close
(the package draws for PNG files only, on machines without a screen)."""

from __future__ import annotations

from matplotlib.figure import Figure

__all__ = ["Figure", "subplots"]


def subplots(nrows: int = 1, ncols: int = 1, *, figsize=None, dpi=None, constrained_layout: bool = False, **kwargs):
    """(figure, axes) as ``matplotlib.pyplot.subplots`` returns them, on a ``Figure`` of its
    own that ``savefig`` writes and the garbage collector frees."""
    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained" if constrained_layout else None)
    return fig, fig.subplots(nrows, ncols, **kwargs)
