"""The plant-identifying history an actor can read (control.drl.StateHistory), by hand."""

import numpy as np
import pytest

from tdcr_twin.control.drl import StateHistory


def state(k: float) -> np.ndarray:
    """An agent state whose tip, error and tensions are known functions of the period k."""
    return np.r_[[k, 2 * k, -k], [0.1 * k, 0, -0.1 * k], 10 + k * np.arange(1, 7)]


def test_history_is_errors_tip_motions_and_tension_changes_over_each_stride_oldest_last():
    h = StateHistory(steps=2, stride=3)
    assert h.size == 2 * 12
    first = h.push(state(0))  # stand-ins for the missing states: no motion, the first error
    assert np.allclose(first, np.tile(np.r_[state(0)[3:6], np.zeros(9)], 2))
    for k in range(1, 8):
        out = h.push(state(k))
    # k = 7: samples 3 and 6 periods back (errors of states 4 and 1), motions over 4->7 and 1->4
    expect = np.r_[state(4)[3:6], [3, 6, -3], 3 * np.arange(1, 7), state(1)[3:6], [3, 6, -3], 3 * np.arange(1, 7)]
    assert np.allclose(out, expect)
    h.reset()
    assert np.allclose(h.push(state(5)), np.tile(np.r_[state(5)[3:6], np.zeros(9)], 2))


def test_history_scale_and_bad_input():
    scale, low, high = StateHistory(1, 1).scale(0.01, 10.0)
    assert np.allclose(scale, np.r_[np.full(6, 100.0), np.full(6, 0.1)]) and np.all(low == -10) and np.all(high == 10)
    for bad in ({"steps": 0, "stride": 1}, {"steps": 1, "stride": 1.5}, {"steps": True, "stride": 1}):
        with pytest.raises(ValueError, match="history"):
            StateHistory(**bad)
    with pytest.raises(ValueError, match="12 entries"):
        StateHistory(1, 1).push(np.zeros(11))
