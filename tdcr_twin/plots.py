"""Figures for files, without pyplot: no backend to choose, no global figure list to close
(the package draws for PNG files only, on machines without a screen)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

__all__ = ["Figure", "GAIN_GROUPS", "gain_panels", "subplots"]


def subplots(nrows: int = 1, ncols: int = 1, *, figsize=None, dpi=None, constrained_layout: bool = False, **kwargs):
    """(figure, axes) as ``matplotlib.pyplot.subplots`` returns them, on a ``Figure`` of its
    own that ``savefig`` writes and the garbage collector frees."""
    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained" if constrained_layout else None)
    return fig, fig.subplots(nrows, ncols, **kwargs)


GAIN_GROUPS = ("K_P", "K_I", "K_D")  # eq. 14's gains, in its order: three of each, for x, y, z


def gain_panels(fig: Figure, spec, time_s, gains) -> list:
    """Draw the MTJ gains over time as three small stacked panels in ``spec`` (a
    ``SubplotSpec`` of ``fig``), one per gain group of eq. 14 (K_P, K_I, K_D; a line each for
    x, y, z), each on its own y range: on one shared axis K_D (about 0.1 s) lies flat at zero
    under K_I (15-20 /s).

    time_s: (n,) [s]; gains: (n, 9) in eq. 14 order (K_Px, K_Py, K_Pz, K_Ix, ..., K_Dz), in
    the units of the law that ran (compliance law: K_P [-], K_I [1/s], K_D [s]). Returns the
    three axes, K_P's first; they share the time axis, labelled on the bottom one."""
    gains = np.asarray(gains, dtype=float)
    if gains.ndim != 2 or gains.shape[1] != 3 * len(GAIN_GROUPS):
        raise ValueError(f"gains must be (n, 9) in eq. 14 order, got shape {gains.shape}")
    if len(time_s) != len(gains):
        raise ValueError(f"time_s has {len(time_s)} samples but gains has {len(gains)}")
    grid = spec.subgridspec(len(GAIN_GROUPS), 1)
    axes = []
    for j, group in enumerate(GAIN_GROUPS):
        a = fig.add_subplot(grid[j], sharex=axes[0] if axes else None)
        for i, axis in enumerate("xyz"):
            a.plot(time_s, gains[:, 3 * j + i], lw=1, label=axis)
        a.set_ylabel(group)
        a.grid(alpha=0.3)
        if j < len(GAIN_GROUPS) - 1:
            a.tick_params(labelbottom=False)
        axes.append(a)
    axes[0].set_title("gains")
    axes[0].legend(fontsize=7, ncol=3)
    axes[-1].set_xlabel("t [s]")
    return axes
