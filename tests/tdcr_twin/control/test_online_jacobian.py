"""The model-less peer: its estimate on plants whose map is known, its bounds, its guard, its
errors, and its place beside the MTJ controllers (make_controller, build_controller)."""

import json

import numpy as np
import pytest

from tdcr_twin.control import (FixedGains, Gains, MTJController, MTJParams, OnlineJacobianController,
                               OnlineJacobianParams, build_controller)
from tdcr_twin.control import baselines
from tdcr_twin.control.compliance import TaskCompliance
from tdcr_twin.pcc.kinematics import Kinematics
from tdcr_twin.robot import preset

ROBOT = preset("default")
ZERO = Gains.from_vector(np.zeros(9))
# the lengths the controller is told (read only by init="compliance"): both segments bent a little
LENGTHS = Kinematics(ROBOT).lengths_from_config(np.array([[s.length_m, 0.3, 0.1] for s in ROBOT.segments]))


class LinearPlant:
    """x = x0 + J T_f with T_f the tensions through two first-order lags of ``lag_s`` (the
    controller's own plant model), the tip seen ``delay_periods`` periods late."""

    def __init__(self, J, lag_s=0.09, dt_s=0.01, delay_periods=0, x0=(0.0, 0.0, 0.4)):
        self.J, self.x0, self.a = np.asarray(J), np.asarray(x0), 1.0 - np.exp(-dt_s / lag_s)
        self.T1 = self.Tf = np.full(self.J.shape[1], 1.0)
        self.tips = [self.tip_now()] * (delay_periods + 1)

    def tip_now(self):
        return self.x0 + self.J @ self.Tf

    def apply(self, T):
        self.T1 = self.T1 + self.a * (T - self.T1)
        self.Tf = self.Tf + self.a * (self.T1 - self.Tf)
        self.tips = self.tips[1:] + [self.tip_now()]
        return self.tips[0]  # the camera's tip: delay_periods old


def run(controller, plant, steps, reference=None, gains=ZERO, age_s=0.0):
    tip, out = plant.tips[0], []
    for _ in range(steps):
        T = controller.step(tip, LENGTHS, tip if reference is None else reference, np.zeros(3), gains, age_s)
        out.append(T)
        tip = plant.apply(T)
    return np.array(out), tip


def random_map(seed=0):
    return np.random.default_rng(seed).normal(size=(3, 6)) * 1e-3


def test_probing_identifies_a_linear_plant_exactly():
    """The closed-form case: on the plant the estimate assumes, the probing's data give its map."""
    J = random_map()
    c = OnlineJacobianController(ROBOT, OnlineJacobianParams(init="probe", probe_s=4.8, excitation_n=0.01))
    run(c, LinearPlant(J), 480)
    assert c.updates > 300 and c.refused == 0
    np.testing.assert_allclose(c.jacobian, J, rtol=0, atol=1e-9 * np.abs(J).max())


@pytest.mark.parametrize("delay_periods", [3, 7])
def test_a_late_tip_is_paired_with_the_tensions_of_its_time(delay_periods):
    """With the tip's age the estimate is exact again; told the tip is fresh, it is not."""
    J = random_map(1)
    errors = {}
    for told in (True, False):
        c = OnlineJacobianController(ROBOT, OnlineJacobianParams(init="probe", probe_s=4.8, excitation_n=0.01))
        run(c, LinearPlant(J, delay_periods=delay_periods), 480, age_s=delay_periods * 0.01 if told else 0.0)
        errors[told] = np.linalg.norm(c.jacobian - J) / np.linalg.norm(J)
    assert errors[True] < 1e-8
    assert errors[False] > 0.05


def test_the_smith_predictor_sees_through_the_delay_on_a_known_map():
    """x_hat = y(t - a) + J (T_f(t) - T_f(t - a)) is the tip now when J is the plant's."""
    J = -TaskCompliance(ROBOT).tension_map(LENGTHS)
    plant = LinearPlant(J, delay_periods=5)
    c = OnlineJacobianController(ROBOT, OnlineJacobianParams(init="compliance", excitation_n=1e9))  # no updates
    g = Gains.from_vector([1, 1, 1, 5, 5, 5, 0, 0, 0])
    tip = plant.tips[0]
    target = plant.x0 + np.array([0.02, -0.01, 0.0])
    for _ in range(200):
        T = c.step(tip, LENGTHS, target, np.zeros(3), g, 0.05)
        now_before = plant.tip_now()
        x_hat = c.last["error_m"]  # e = r - x_hat
        np.testing.assert_allclose(target - x_hat, now_before, atol=1e-12)
        tip = plant.apply(T)


def test_it_reaches_a_reference_on_a_known_map():
    """A tip that tensions within the bounds reach (a target outside that cone is a
    compromise of the least squares, not a miss of the law)."""
    J = -TaskCompliance(ROBOT).tension_map(LENGTHS)
    plant = LinearPlant(J)
    c = OnlineJacobianController(ROBOT, OnlineJacobianParams(init="compliance"))
    target = plant.x0 + J @ np.array([6.0, 1.0, 3.0, 1.5, 2.0, 8.0])
    T, _ = run(c, plant, 1500, reference=target, gains=Gains.from_vector([2, 2, 2, 10, 10, 10, 0, 0, 0]))
    np.testing.assert_allclose(plant.tip_now(), target, atol=1e-5)  # the axial direction is the slow one
    assert T[-1].min() == pytest.approx(1.0)  # the null-space pull took the slack out down to the floor


def test_tensions_stay_within_the_floor_the_limit_and_the_rate_limit():
    rng = np.random.default_rng(3)
    p = OnlineJacobianParams(init="compliance", floor_n=2.0, limit_n=30.0, rate_limit_n_s=200.0)
    c = OnlineJacobianController(ROBOT, p)
    plant = LinearPlant(-TaskCompliance(ROBOT).tension_map(LENGTHS))
    tip, prev = plant.tips[0], np.full(6, 2.0)
    g = Gains.from_vector([5, 5, 5, 20, 20, 20, 0.1, 0.1, 0.1])
    for k in range(400):  # references far out of reach: the bounds bind
        ref = plant.x0 + rng.normal(scale=0.2, size=3)
        T = c.step(tip, LENGTHS, ref, rng.normal(scale=0.5, size=3), g)
        assert np.all(T >= 2.0 - 1e-12) and np.all(T <= 30.0 + 1e-12)
        assert np.all(np.abs(T - prev) <= 200.0 * 0.01 + 1e-9)
        prev = T
        tip = plant.apply(T)
    assert c.saturated or np.any(T > 2.0)


def test_the_guard_refuses_an_estimate_that_friction_shrinks():
    """A stuck arm: tensions change, the tip does not move. Least squares alone shrinks the
    estimate; the guard keeps its scale within the band."""
    s0 = np.linalg.norm(-TaskCompliance(ROBOT).tension_map(LENGTHS), 2)
    tip = np.array([0.0, 0.0, 0.4])
    g = Gains.from_vector([1, 1, 1, 10, 10, 10, 0, 0, 0])
    scale = {}
    for band in (1.25, 1e6):
        c = OnlineJacobianController(ROBOT, OnlineJacobianParams(init="compliance", scale_band=band,
                                                                 excitation_n=0.01, prior_n=0.1))
        for _ in range(300):
            c.step(tip, LENGTHS, tip + [0.03, 0.0, 0.0], np.zeros(3), g)  # the tip never moves
        scale[band] = np.linalg.norm(c.jacobian, 2) / s0
        assert (c.refused > 0) == (band < 10)
    assert scale[1e6] < 0.75
    assert 1 / 1.25 <= scale[1.25] <= 1.25


def test_probing_a_tip_that_never_moves_is_a_clear_error():
    c = OnlineJacobianController(ROBOT, OnlineJacobianParams(init="probe", probe_s=1.0))
    tip = np.array([0.0, 0.0, 0.4])
    with pytest.raises(RuntimeError, match="probing did not identify"):
        for _ in range(100):
            c.step(tip, LENGTHS, tip, np.zeros(3), ZERO)


# a second shape, bent the other way: the map there differs from the one at LENGTHS
LENGTHS_2 = Kinematics(ROBOT).lengths_from_config(np.array([[s.length_m, 0.6, 2.0] for s in ROBOT.segments]))


def test_a_refreshed_prior_is_the_pcc_map_at_the_lengths_measured_now():
    """Model-assisted: the prior follows the lengths every prior_refresh_s; without it the
    first map stays."""
    maps = [-TaskCompliance(ROBOT).tension_map(L) for L in (LENGTHS, LENGTHS_2)]
    assert np.linalg.norm(maps[1] - maps[0]) > 0.2 * np.linalg.norm(maps[0])
    tip = np.array([0.0, 0.0, 0.4])
    for refresh, expected in ((0.05, maps[1]), (0.0, maps[0])):
        c = OnlineJacobianController(ROBOT, OnlineJacobianParams(prior_refresh_s=refresh))
        c.step(tip, LENGTHS, tip, np.zeros(3), ZERO)
        for _ in range(5):  # the fifth period after the start refreshes it
            c.step(tip, LENGTHS_2, tip, np.zeros(3), ZERO)
        np.testing.assert_allclose(c._prior, expected, rtol=1e-12)


def test_a_refreshed_prior_brings_the_estimate_to_a_map_that_moved():
    """The arm bends to where the map is the one at LENGTHS_2 (the plant's) while the estimate
    starts from the map at LENGTHS: moving along a small circle, the estimate with the
    refreshed prior ends nearer the plant's map than with the first map as its prior."""
    J = -TaskCompliance(ROBOT).tension_map(LENGTHS_2)
    errors = []
    for refresh in (0.1, 0.0):
        c = OnlineJacobianController(ROBOT, OnlineJacobianParams(prior_refresh_s=refresh, prior_n=10.0))
        plant = LinearPlant(J)
        tip, gains = plant.tips[0], Gains.from_vector([0.5] * 3 + [5] * 3 + [0] * 3)
        c.step(tip, LENGTHS, tip, np.zeros(3), gains)
        centre = tip.copy()
        for k in range(300):
            w = 2 * np.pi * k * 0.01
            ref = centre + 0.005 * np.array([np.cos(w) - 1, np.sin(w), 0.0])
            tip = plant.apply(c.step(tip, LENGTHS_2, ref, 0.005 * 2 * np.pi * np.array([-np.sin(w), np.cos(w), 0]),
                                     gains))
        errors.append(np.linalg.norm(c.jacobian - J) / np.linalg.norm(J))
    assert errors[0] < 0.5 * errors[1], errors


def test_bad_input_is_refused():
    c = OnlineJacobianController(ROBOT, OnlineJacobianParams())
    with pytest.raises(ValueError, match="tip_m must be 3 finite numbers"):
        c.step([np.nan, 0, 0.4], LENGTHS, [0, 0, 0.4], np.zeros(3), ZERO)
    with pytest.raises(ValueError, match="tip_age_s"):
        c.step([0, 0, 0.4], LENGTHS, [0, 0, 0.4], np.zeros(3), ZERO, -0.1)
    with pytest.raises(ValueError, match="tendon_lengths_m must be 6 finite lengths"):  # read by the compliance init
        c.step([0, 0, 0.4], np.full(6, np.nan), [0, 0, 0.4], np.zeros(3), ZERO)
    for bad, match in (({"init": "guess"}, "init must be one of"), ({"forgetting": 0.0}, "forgetting"),
                       ({"window_s": 0.005}, "at least one period"), ({"scale_band": 1.0}, "scale_band"),
                       ({"limit_n": 0.5}, "limit_n"), ({"rate_limit_n_s": -1.0}, "rate_limit_n_s"),
                       ({"prior_n": float("nan")}, "prior_n"), ({"prior_refresh_s": -0.1}, "prior_refresh_s"),
                       ({"init": "probe", "prior_refresh_s": 0.1}, "needs init 'compliance'")):
        with pytest.raises(ValueError, match=match):
            OnlineJacobianParams(**bad)


def test_same_inputs_same_tensions():
    J = random_map(2)
    runs = [run(OnlineJacobianController(ROBOT, OnlineJacobianParams(init="probe", probe_s=2.4)), LinearPlant(J), 400,
                reference=np.array([0.01, 0.0, 0.4]), gains=Gains.from_vector([1] * 3 + [5] * 3 + [0] * 3))[0]
            for _ in range(2)]
    np.testing.assert_array_equal(runs[0], runs[1])


def test_build_controller_takes_the_params_kind():
    assert isinstance(build_controller(ROBOT, MTJParams()), MTJController)
    assert isinstance(build_controller(ROBOT, OnlineJacobianParams()), OnlineJacobianController)
    with pytest.raises(TypeError, match="no controller takes dict"):
        build_controller(ROBOT, {})


def test_make_controller_reads_its_entry_and_refuses_the_mtj_options(tmp_path, monkeypatch):
    entry = {"gains": [1, 1, 2, 3, 3, 4, 0.1, 0.1, 0.0], "params": {"dt_s": 0.01, "init": "probe", "prior_n": 7.0}}
    file = tmp_path / "oj.json"
    file.write_text(json.dumps({"default": {"twin": entry}}))
    monkeypatch.setattr(baselines, "ONLINE_JACOBIAN_FILE", file)
    tuner, params = baselines.make_controller("online-jacobian", "default", "twin")
    assert isinstance(tuner, FixedGains) and isinstance(params, OnlineJacobianParams)
    np.testing.assert_array_equal(tuner.gains(None, None).as_vector(), entry["gains"])
    assert (params.init, params.prior_n, params.dt_s, params.law) == ("probe", 7.0, 0.01, "online-jacobian")
    assert baselines.make_controller("online-jacobian", "default", "twin", dt_s=0.02)[1].dt_s == 0.02
    with pytest.raises(ValueError, match="has its own law"):
        baselines.make_controller("online-jacobian", "default", "twin", law="compliance")
    with pytest.raises(ValueError, match="unknown MTJ controller"):
        baselines.make_tuner("online-jacobian", "default")
    with pytest.raises(ValueError, match="no online-Jacobian controller tuned for the pcc plant"):
        baselines.make_controller("online-jacobian", "default", "pcc")
