"""tdcr_twin/rig/config.py: the winding-angle and tick mapping of the rig's servos, and rig files
that cannot describe a rig refused with the key at fault."""

from dataclasses import replace

import numpy as np
import pytest

from tdcr_twin.rig.config import TICKS_PER_RAD, RigConfig, RigConfigError


def test_winding_angles_map_to_ticks_within_the_limits():
    s = RigConfig.load().servos
    assert np.array_equal(s.ticks(s.winding_rad(np.array([500, 600, 50, 1000, 700, 123]))),
                          [500, 600, 50, 1000, 700, 123])
    assert np.all(s.ticks(np.full(6, 100.0)) == s.max_ticks) and np.all(s.ticks(np.full(6, -100.0)) == s.min_ticks)
    flipped = replace(s, direction=-1)
    assert np.allclose(flipped.winding_rad(flipped.ticks(np.full(6, 0.5))), 0.5, atol=1 / TICKS_PER_RAD)


@pytest.mark.parametrize("table, message", [
    ({"safety": {"soft_limit_n": 70.0}}, "min_pretension_n < soft_limit_n < trip_limit_n"),
    ({"servos": {"zero_ticks": [1, 2, 3]}}, "6 entries"),
    ({"servos": {"pulley_radius": 0.01}}, "unknown key 'pulley_radius'"),
    ({"board_id": 3}, "not a servo ID"),
    ({"inner": {"period_s": "fast"}}, "period_s must be float"),
    ({"robots": "long"}, "unknown key 'robots'"),
])
def test_bad_rig_files_are_refused_with_the_key(table, message):
    with pytest.raises(RigConfigError, match=message):
        RigConfig.from_dict(table, source="test.toml")
