"""The figures: tracking.png draws each gain group of eq. 14 on an axis of its own range."""

import numpy as np
import pytest
from matplotlib.figure import Figure

from tdcr_twin.plots import GAIN_GROUPS, gain_panels, subplots
from tdcr_twin.tasks.evaluation import TrackingResult, write_outputs


def _result(n: int = 120) -> TrackingResult:
    """A hand-made run with the twin baselines' magnitudes (docs/baselines.md, default arm):
    K_P 1.8-3.4, K_I 14-21 /s, K_D 0.04-0.1 s, each varying a little as a fuzzy tuner's do."""
    t = np.linspace(0.05, 6.0, n)
    wobble = 1 + 0.05 * np.sin(t)[:, None]
    gains = np.array([3.38, 3.38, 1.79, 14.6, 14.6, 20.3, 0.096, 0.096, 0.036]) * wobble
    ref = np.column_stack([0.01 * np.sin(t), np.zeros(n), np.full(n, 0.4)])
    res = TrackingResult(t, ref, ref + 1e-3, np.full((n, 6), 5.0), gains, 1.0, True)
    res.compute_metrics(1.0, 147.0)
    return res


def test_tracking_png_draws_each_gain_group_on_an_axis_that_resolves_it(tmp_path, monkeypatch):
    drawn = []
    save = Figure.savefig
    monkeypatch.setattr(Figure, "savefig", lambda fig, *a, **k: (drawn.append(fig), save(fig, *a, **k))[1])
    res = _result()
    files = write_outputs(res, tmp_path, title="test")
    assert files["png"].exists() and len(drawn) == 1
    for j, group in enumerate(GAIN_GROUPS):
        cols = res.gains[:, 3 * j:3 * j + 3]
        holding = [a for a in drawn[0].axes
                   if any(np.array_equal(line.get_ydata(), cols[:, 0]) for line in a.get_lines())]
        assert len(holding) == 1, group
        ax = holding[0]
        lo, hi = ax.get_ylim()
        assert ax.get_yscale() == "linear" and lo <= cols.min() and cols.max() <= hi
        # the group's spread fills a good part of the axis: on one axis for all nine gains,
        # K_D's 0.06 would be 0.3 % of K_I's 0-21
        assert cols.max() - cols.min() >= 0.25 * (hi - lo), (group, lo, hi)
        ys = [line.get_ydata() for line in ax.get_lines()]
        assert len(ys) == 3 and all(any(np.array_equal(y, c) for y in ys) for c in cols.T)  # its group only
        assert ax.get_ylabel() == group


def test_gain_panels_refuse_gains_of_the_wrong_shape():
    fig, ax = subplots(1, 1)
    with pytest.raises(ValueError, match=r"gains must be \(n, 9\) in eq. 14 order, got shape \(5, 6\)"):
        gain_panels(fig, ax.get_subplotspec(), np.arange(5), np.zeros((5, 6)))
    with pytest.raises(ValueError, match="time_s has 4 samples but gains has 5"):
        gain_panels(fig, ax.get_subplotspec(), np.arange(4), np.zeros((5, 9)))
