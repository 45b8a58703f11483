"""hardware/safety.py: every trip condition of the safety monitor on hand-made samples, and
its clamps of the desired tensions."""

import numpy as np
import pytest

from hardware.bus.loadcells import LoadCellSample
from tdcr_twin.rig.config import SafetyLimits
from hardware.safety import SafetyMonitor, Trip


def sample(T, seq=1, **flags):
    z = np.zeros(6, bool)
    T = np.asarray(T, float)
    kw = dict(stale=False, saturated=False, over_limit=False, watchdog=False, saturated_cells=z,
              over_limit_cells=z)
    kw.update(flags)
    return LoadCellSample(sequence=seq, timestamp_us=0, tensions_n=T, board_tensions_n=T,
                          raw_counts=np.zeros(6, int), host_time_s=0.0, **kw)


@pytest.fixture
def monitor():
    return SafetyMonitor(SafetyLimits(min_pretension_n=1.0, soft_limit_n=40.0, trip_limit_n=60.0,
                                      loadcell_stall_cycles=3, tip_lost_s=0.5, stuck_s=0.5))


def test_desired_tensions_are_clamped_and_nan_trips(monitor):
    out = monitor.desired([0.0, 0.5, 5.0, 39.0, 41.0, 500.0], 0.0)
    assert np.array_equal(out, [1.0, 1.0, 5.0, 39.0, 40.0, 40.0]) and "clamped" in monitor.flags
    with pytest.raises(Trip, match="finite"):
        monitor.desired([1, 2, np.nan, 4, 5, 6], 1.0)
    assert monitor.trips[-1] == (1.0, monitor.trips[-1][1])


@pytest.mark.parametrize("s, reason", [
    (sample([1, 1, 1, 61, 1, 1]), "tendon 4 at 61.0 N, above the trip limit"),
    (sample([1, -3, 1, 1, 1, 1]), "load cell 2 reads -3.0 N"),
    (sample([1] * 6, stale=True), "stale"),
    (sample([1] * 6, saturated=True, saturated_cells=np.eye(6, dtype=bool)[5]), r"load cell\(s\) \[6\] saturated"),
    (sample([1] * 6, over_limit=True, over_limit_cells=np.eye(6, dtype=bool)[0]), r"cell\(s\) \[1\] over"),
    (sample([1, 1, np.nan, 1, 1, 1]), "non-finite"),
])
def test_each_load_cell_condition_trips_with_its_reason(monitor, s, reason):
    with pytest.raises(Trip, match=reason):
        monitor.check_loadcells(s, 2.0)
    assert monitor.trips and monitor.trips[0][0] == 2.0


def test_noise_below_zero_and_the_watchdog_bit_do_not_trip(monitor):
    monitor.check_loadcells(sample([0.0, -1.5, 1, 1, 1, 1]), 0.0)  # 1.5 N under: within the 2 N margin
    monitor.check_loadcells(sample([1] * 6, seq=2, watchdog=True), 0.01)
    assert "board_watchdog" in monitor.flags and not monitor.trips


def test_a_stuck_sequence_trips_after_the_configured_cycles(monitor):
    monitor.check_loadcells(sample([1] * 6, seq=7), 0.0)
    for k in range(2):  # the same sample twice more: 2 stalled cycles, the limit is 3
        monitor.check_loadcells(sample([1] * 6, seq=7), 0.01 * (k + 1))
    with pytest.raises(Trip, match="stuck at 7 for 3 cycles"):
        monitor.check_loadcells(sample([1] * 6, seq=7), 0.03)


def test_tip_lost_longer_than_allowed_trips_and_a_valid_tip_resets(monitor):
    monitor.check_tip(False, "marker not found", 0.0)
    monitor.check_tip(False, "marker not found", 0.4)
    monitor.check_tip(True, "", 0.45)
    monitor.check_tip(False, "marker not found", 0.5)
    monitor.check_tip(False, "marker not found", 0.9)
    with pytest.raises(Trip, match="camera tip invalid for 0.60 s .*marker not found"):
        monitor.check_tip(False, "marker not found", 1.1)


def test_a_tension_loop_stuck_at_its_angle_limit_trips(monitor):
    at = np.eye(6, dtype=bool)[2]
    monitor.check_tension_loop(at, np.full(6, 5.0), 0.0)
    monitor.check_tension_loop(at, np.full(6, 0.5), 0.3)  # within 1 N: not stuck, the clock restarts
    monitor.check_tension_loop(at, np.full(6, 5.0), 0.4)
    monitor.check_tension_loop(at, np.full(6, 5.0), 0.8)
    with pytest.raises(Trip, match="tendon 3: its servo has been at its angle limit"):
        monitor.check_tension_loop(at, np.full(6, 5.0), 1.0)
