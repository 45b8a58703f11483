"""The inner tension PI of the cascade: closed-loop behaviour on a tendon modelled as a
spring on a pulley (T = k rho (theta - theta_0)), limits and anti-windup."""

import numpy as np
import pytest

from tdcr_twin.control import TensionPI, TensionPIParams

K, RHO, DT = 3000.0, 0.015, 0.01


def params(**kw):
    base = dict(bandwidth_hz=2.0, rate_limit_rad_s=6.0, angle_min_rad=0.0, angle_max_rad=4.0, dt_s=DT)
    return TensionPIParams.from_stiffness(K, RHO, **{**base, **kw})


def spring(theta, theta0):
    return np.maximum(K * RHO * (theta - theta0), 0.0)


def test_tracks_a_tension_step_without_overshoot_at_the_designed_speed():
    pi = TensionPI(6, params())
    theta0 = np.linspace(0.5, 1.0, 6)  # where each tendon becomes taut
    pi.reset(theta0)
    target = np.array([5.0, 10.0, 2.0, 8.0, 1.0, 12.0])
    T = spring(theta0, theta0)
    history = []
    for _ in range(300):
        T = spring(pi.step(target, T), theta0)
        history.append(T.copy())
    history = np.array(history)
    assert np.allclose(T, target, atol=1e-3)
    assert np.all(history <= target * 1.02 + 1e-9)  # PI on an integrating-free spring: no overshoot
    # first-order with corner 2 Hz: 63 % after about 1 / (2 pi 2) s = 8 steps (a little more:
    # the proportional term adds a zero); 95 % well within 50 steps
    assert np.all(history[49] > 0.95 * target)


def test_rate_limit_and_range_hold_the_angle_and_the_integral_does_not_wind_up():
    p = params(rate_limit_rad_s=1.0, angle_max_rad=1.2)
    pi = TensionPI(6, p)
    pi.reset(np.zeros(6))
    theta0 = np.zeros(6)
    T = spring(np.zeros(6), theta0)
    prev = np.zeros(6)
    for _ in range(400):  # 200 N cannot be reached inside the range (k rho 1.2 = 54 N)
        a = pi.step(np.full(6, 200.0), T)
        assert np.all(np.abs(a - prev) <= 1.0 * DT + 1e-12)
        assert np.all(a <= 1.2 + 1e-12)
        prev, T = a, spring(a, theta0)
    assert np.all(pi.integral <= 1.2 + 1e-12)
    # asked for less, it comes off the limit at once (no wound-up integral to unwind)
    a = pi.step(np.full(6, 10.0), T)
    assert np.all(a < 1.2)


def test_reset_is_bumpless_and_bad_inputs_are_refused():
    pi = TensionPI(6, params())
    start = np.array([0.3, 0.4, 0.5, 0.6, 0.7, 0.8])
    pi.reset(start)
    T = np.full(6, 3.0)
    assert np.allclose(pi.step(T, T), start)  # zero error: the angles stay where they are
    with pytest.raises(ValueError, match="finite"):
        pi.step(np.full(6, np.nan), T)
    with pytest.raises(ValueError, match="6 finite"):
        pi.step(np.ones(5), np.ones(5))
    with pytest.raises(ValueError, match="angle range"):
        params(angle_min_rad=2.0, angle_max_rad=1.0)
    with pytest.raises(ValueError, match="rate_limit"):
        params(rate_limit_rad_s=0.0)
