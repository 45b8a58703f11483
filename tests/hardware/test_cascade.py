"""hardware/cascade.py, the I/O-free cascade: the servo-derived tendon lengths against their
closed form, and a controller period that is not a whole number of the rig's inner periods refused."""

import numpy as np
import pytest

from hardware.cascade import Cascade
from tdcr_twin.rig.cascade import straight_tendon_lengths
from tdcr_twin.rig.config import TICKS_PER_RAD, RigConfig
from tdcr_twin.control.baselines import baseline_params, make_tuner
from tdcr_twin.robot import preset


def test_servo_derived_lengths_follow_pulley_angle_and_stretch():
    rig = RigConfig.load()
    robot = preset(rig.robot)
    c = Cascade(robot, rig, make_tuner("fixed", robot.name), baseline_params(dt_s=0.05))
    assert c.outer_every == 5  # 50 ms on the rig's 10 ms inner period
    assert Cascade(robot, rig, make_tuner("fixed", robot.name), baseline_params(dt_s=0.01)).outer_every == 1
    straight = straight_tendon_lengths(robot)
    assert np.allclose(straight, [0.254] * 3 + [0.508] * 3)
    ticks = np.array(rig.servos.zero_ticks) + np.array([0, 100, -100, 50, 0, 0])
    T = np.array([0, 3, 0, 6, 0, 0.0])
    L = c.tendon_lengths(ticks, T)
    rho, k = rig.servos.pulley_radius_m, rig.inner.series_stiffness_n_m
    expect = straight - rho * np.array([0, 100, -100, 50, 0, 0]) / TICKS_PER_RAD + T / k
    assert np.allclose(L, expect, atol=1e-12)
    with pytest.raises(ValueError, match="whole number of the rig's inner period"):
        Cascade(robot, rig, make_tuner("fixed", robot.name), baseline_params(dt_s=0.025))
