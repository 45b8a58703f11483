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


def test_a_rate_limited_step_does_not_wind_up_the_integral():
    """Under a slow rate limit the angle crawls for about a second; an integral that kept
    integrating meanwhile would carry the tension far past its target (about 50 % here, the
    naive loop below); conditional integration stops it."""
    p = params(rate_limit_rad_s=0.5)
    theta0 = np.zeros(6)
    target = np.full(6, 20.0)  # 0.44 rad of winding: 0.9 s at 0.5 rad/s

    def peak(step):
        T, a, top = spring(np.zeros(6), theta0), np.zeros(6), 0.0
        for _ in range(400):
            a = step(a, T)
            T = spring(a, theta0)
            top = max(top, float(T.max()))
        return top, T

    pi = TensionPI(6, p)
    pi.reset(np.zeros(6))
    prev = [np.zeros(6)]

    def conditional(a, T):
        out = pi.step(target, T)
        assert np.all(np.abs(out - prev[0]) <= 0.5 * DT + 1e-12)  # the rate limit holds
        prev[0] = out
        return out

    top, T = peak(conditional)
    assert top <= 20.0 * 1.02 and np.allclose(T, target, atol=1e-3)

    naive = {"i": np.zeros(6)}

    def plain(a, T):  # the same PI, integrating always (only the range clips it)
        e = target - T
        naive["i"] = np.clip(naive["i"] + p.ki_rad_per_n_s * e * DT, p.angle_min_rad, p.angle_max_rad)
        cmd = np.clip(naive["i"] + p.kp_rad_per_n * e, p.angle_min_rad, p.angle_max_rad)
        return a + np.clip(cmd - a, -0.5 * DT, 0.5 * DT)

    assert peak(plain)[0] > 20.0 * 1.3


def test_the_range_limit_holds_and_flags_the_tendon():
    p = params(angle_max_rad=1.2)
    pi = TensionPI(6, p)
    pi.reset(np.zeros(6))
    T = spring(np.zeros(6), np.zeros(6))
    for _ in range(400):  # 200 N cannot be reached inside the range (k rho 1.2 = 54 N)
        a = pi.step(np.full(6, 200.0), T)
        T = spring(a, np.zeros(6))
    assert np.all(a == 1.2) and np.all(pi.at_limit)
    a = pi.step(np.full(6, 10.0), T)  # asked for less, it comes off the limit
    assert np.all(a < 1.2) and not np.any(pi.at_limit)


def test_measured_dt_scales_the_step_within_bounds():
    p = params(rate_limit_rad_s=100.0)
    a, b, c = (TensionPI(1, TensionPIParams(**{**p.__dict__})) for _ in range(3))
    for pi in (a, b, c):
        pi.reset(np.zeros(1))
    da = a.step([10.0], [0.0])
    db = b.step([10.0], [0.0], dt_s=2 * DT)
    dc = c.step([10.0], [0.0], dt_s=100 * DT)  # a clock glitch: clipped to 3 periods
    ki_part = p.ki_rad_per_n_s * 10.0 * DT
    assert np.isclose(db - da, ki_part) and np.isclose(dc - da, 2 * ki_part)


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
