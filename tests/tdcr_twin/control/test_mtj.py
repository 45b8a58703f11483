"""MTJ law and slack handling: the exact, deterministic properties (issue 4, first part)."""

import numpy as np
import pytest

from tdcr_twin.control import FixedGains, Gains, MTJController, MTJParams, SlackHandler
from tdcr_twin.pcc.kinematics import Kinematics
from tdcr_twin.tasks.plants import PCCPlant
from tdcr_twin.robot import preset
from tdcr_twin.pcc.statics import PCCStatics


def test_gains_vector_round_trip_and_validation():
    g = Gains.from_vector(np.arange(9.0))
    np.testing.assert_array_equal(g.kp, [0, 1, 2])
    np.testing.assert_array_equal(g.kd, [6, 7, 8])
    np.testing.assert_array_equal(g.as_vector(), np.arange(9.0))
    with pytest.raises(ValueError, match="expected 9 gains"):
        Gains.from_vector(np.ones(8))
    with pytest.raises(ValueError, match="gains.ki must be >= 0"):
        Gains([1, 1, 1], [1, -1, 1], [0, 0, 0])
    assert FixedGains(g).gains(None, None) is g


@pytest.mark.parametrize("use_h", [False, True])
def test_proportional_only_output_is_minus_j_transpose_kp_e(use_h):
    """T = -J^T K_P e on tendon lengths (eq. 6 with e = X_d - X); h is 0 on the first step."""
    robot = preset("default")
    ctl = MTJController(robot, MTJParams(use_h=use_h))
    kin = Kinematics(robot)
    L = kin.lengths_from_config(np.array([[0.2, 0.3, -0.2], [0.2, -0.4, 0.5]]))
    tip = kin.tip(L)
    ref = tip + np.array([0.01, -0.02, 0.005])
    g = Gains([30, 40, 50], [0, 0, 0], [0, 0, 0])
    ctl.step(tip, L, ref, np.zeros(3), g)
    J = kin.bending_jacobian(L)
    np.testing.assert_allclose(ctl.last["raw_tensions_n"], -J.T @ (g.kp * (ref - tip)), rtol=1e-12, atol=1e-12)


def test_estimation_weights_follow_eq_11_at_their_limits():
    w = MTJController.estimation_weights
    np.testing.assert_array_equal(w(np.zeros(3), np.zeros(3), np.ones(3), np.ones(3)), np.ones(3))
    assert np.all(w(np.full(3, 50.0), np.zeros(3), np.ones(3), np.ones(3)) < 1e-20)
    assert w(np.array([0.01, 0, 0]), np.array([0, 0.05, 0]), np.full(3, 0.01), np.full(3, 0.05))[0] == pytest.approx(np.exp(-1))


def test_bending_jacobian_ignores_common_mode_and_matches_the_full_one_in_bending():
    kin = Kinematics(preset("default"))
    rng = np.random.default_rng(0)
    for _ in range(20):
        L = kin.lengths_from_config(np.column_stack([[0.2, 0.2], rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)]))
        Jb = kin.bending_jacobian(L)
        for seg in (slice(0, 3), slice(3, 6)):
            common = np.zeros(6)
            common[seg] = 1.0
            np.testing.assert_allclose(Jb @ common, 0, atol=1e-12)
        # A pure bending change of the lengths moves the tip alike in both.
        dq = np.zeros((2, 3))
        dq[:, 1:] = rng.normal(size=(2, 2))
        dL = kin.lengths_from_config(dq)
        np.testing.assert_allclose(Jb @ dL, kin.jacobian(L) @ dL, atol=1e-12)


@pytest.mark.parametrize("strategy", ["segment", "all", "uniform", "nullspace"])
def test_every_slack_strategy_stays_within_floor_and_limit(strategy):
    robot = preset("default")
    kin = Kinematics(robot)
    slack = SlackHandler(robot.tendon_segment, 2.0, 147.0, strategy, uniform_pretension_n=30.0)
    rng = np.random.default_rng(1)
    for _ in range(200):
        raw = rng.normal(0, 60, 6)
        L = kin.lengths_from_config(np.column_stack([[0.2, 0.2], rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)]))
        T = slack.apply(raw, kin.jacobian(L))
        assert np.all(T >= 2.0) and np.all(T <= 147.0)


def test_segment_strategy_lifts_each_segment_by_its_worst_tension():
    slack = SlackHandler(np.array([0, 0, 0, 1, 1, 1]), 1.0, 100.0, "segment")
    T = slack.apply(np.array([-5.0, 2.0, 3.0, 4.0, -1.0, 0.0]))
    np.testing.assert_allclose(T, [1.0, 8.0, 9.0, 6.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="slack strategy must be one of"):
        SlackHandler(np.zeros(6), 1.0, 10.0, "magic")
    with pytest.raises(ValueError, match="raw tensions must be finite"):
        slack.apply(np.array([np.nan, 0, 0, 0, 0, 0]))


def tip_shift_per_newton(robot, base, tendons):
    solver = PCCStatics(robot)
    a = solver.solve(base)
    T = np.array(base, dtype=float)
    T[tendons] += 5.0
    b = solver.solve(T, warm_start=a)
    return np.linalg.norm(b.tip_m - a.tip_m) / 5.0


def test_equal_tension_in_a_segment_barely_moves_the_tip():
    """The paper's argument for the slack strategies, on the PCC model of a bent arm. The
    proximal segment's common mode leaves the tip in place; the distal one's, whose tendons
    run through the bent proximal disks, moves it slightly."""
    robot = preset("rao2021")
    base = [3.0, 0.5, 0.5, 0.5, 2.0, 0.5]  # both segments bent
    proximal = tip_shift_per_newton(robot, base, slice(0, 3))
    distal = tip_shift_per_newton(robot, base, slice(3, 6))
    assert proximal < 1e-5  # 0.01 mm per newton
    assert distal < 5e-4  # 0.5 mm per newton
    assert distal > proximal


@pytest.mark.parametrize("tensions", [[10, 0, 0, 0, 5, 0], [0, 0, 12, 6, 0, 0]])
def test_transpose_jacobian_loop_reaches_a_static_target(tensions):
    """Plain transpose Jacobian with integral action (h off; the MTJ term is not tuned yet):
    a reachable target (the PCC tip of a tension set) within 1 mm on the PCC plant and within
    2 mm on the twin, 10 s after starting from the straight arm."""
    from tdcr_twin.tasks.plants import TwinPlant

    robot = preset("default")
    target = PCCStatics(robot).solve(tensions).tip_m
    gains = Gains([2, 2, 2], [20, 20, 20], [0, 0, 0])
    for plant, tol in ((PCCPlant(robot), 1e-3), (TwinPlant(robot), 2e-3)):
        ctl = MTJController(robot, MTJParams(dt_s=0.05, use_h=False))
        m = plant.reset()
        for _ in range(200):
            T = ctl.step(m.tip_m, m.tendon_lengths_m, target, np.zeros(3), gains)
            assert np.all(T >= ctl.slack.floor_n) and np.all(T <= robot.tendons.working_limit_n)
            m = plant.apply(T)
        assert np.linalg.norm(plant.true_tip_m - target) < tol


def test_fuzzy_gains_stay_in_range_and_change_monotonically_with_the_error():
    from tdcr_twin.control.fuzzy import FuzzyGainTuner, memberships

    np.testing.assert_allclose(memberships(np.linspace(0, 1, 11)).sum(axis=1), 1.0)
    ranges = {"kp": (1.0, 5.0), "ki": (0.0, 30.0), "kd": ([0.0, 0.1, 0.2], 1.0)}
    tuner = FuzzyGainTuner(ranges, e_scale_m=0.02, edot_scale_m_s=0.1)
    rng = np.random.default_rng(0)
    for _ in range(300):
        state = np.concatenate([rng.normal(size=3), rng.normal(0, 0.05, 3), rng.uniform(0, 50, 6)])
        g = tuner.gains(state, rng.normal(0, 0.2, 3))
        assert np.all((g.kp >= 1.0) & (g.kp <= 5.0)) and np.all((g.ki >= 0.0) & (g.ki <= 30.0))
        assert np.all((g.kd >= [0.0, 0.1, 0.2]) & (g.kd <= 1.0))
    errors = np.linspace(0, 0.04, 41)
    for rate in (0.0, 0.05, 0.2):
        gs = [tuner.gains(np.concatenate([np.zeros(3), [e, -e, e], np.zeros(6)]), np.full(3, rate)) for e in errors]
        kp = np.array([g.kp for g in gs])
        ki = np.array([g.ki for g in gs])
        kd = np.array([g.kd for g in gs])
        assert np.all(np.diff(kp, axis=0) >= 0) and kp[-1, 0] > kp[0, 0]
        assert np.all(np.diff(ki, axis=0) <= 0) and ki[-1, 0] < ki[0, 0]
        assert np.all(np.diff(kd, axis=0) <= 0) and kd[-1, 0] < kd[0, 0]
    # At zero error and rate the rule (S, S) alone fires.
    g0 = tuner.gains(np.zeros(12), np.zeros(3))
    np.testing.assert_allclose(g0.kp, 1.0 + 0.2 * 4.0)
    with pytest.raises(ValueError, match="missing"):
        FuzzyGainTuner({"kp": (0, 1)})


def test_scaled_gains_multiply_every_gain_of_a_state_dependent_tuner_and_pass_reset_on():
    from tdcr_twin.control import ScaledGains
    from tdcr_twin.control.fuzzy import FuzzyGainTuner

    inner = FuzzyGainTuner({"kp": (1.0, 5.0), "ki": (2.0, 30.0), "kd": (0.05, 1.0)}, e_scale_m=0.02, edot_scale_m_s=0.1)
    tuner = ScaledGains(inner, 1.5)
    rng = np.random.default_rng(3)
    for _ in range(20):
        state, rate = np.r_[rng.normal(size=3), rng.normal(0, 0.05, 3), rng.uniform(0, 50, 6)], rng.normal(0, 0.2, 3)
        np.testing.assert_allclose(tuner.gains(state, rate).as_vector(), 1.5 * inner.gains(state, rate).as_vector())
    calls = []
    inner.reset = lambda: calls.append(1)
    tuner.reset()
    assert calls == [1]
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="gain factor"):
            ScaledGains(inner, bad)


def test_mtj_term_is_the_weighted_previous_task_force():
    """Eq. 9-11: h(t) = K F(t - dt), k_i = exp(-(|e_i|/e_max,i + |edot_i|/edot_max,i))."""
    robot = preset("default")
    params = MTJParams(use_h=True, e_max_m=[0.01, 0.02, 0.03], edot_max_m_s=[0.05, 0.1, 0.2])
    ctl = MTJController(robot, params)
    kin = Kinematics(robot)
    L = kin.lengths_from_config(np.array([[0.2, 0.2, 0.1], [0.2, -0.1, 0.3]]))
    tip = kin.tip(L)
    g = Gains([3, 4, 5], [1, 1, 1], [0.5, 0.5, 0.5])
    ctl.step(tip, L, tip + [0.004, -0.003, 0.002], np.zeros(3), g)
    F1 = ctl.last["force_n"].copy()
    ctl.step(tip + 0.001, L, tip + [0.005, -0.002, 0.001], np.array([0.01, 0, 0]), g)
    e, edot = ctl.last["error_m"], ctl.last["error_rate_m_s"]
    k = MTJController.estimation_weights(e, edot, params.e_max_m, params.edot_max_m_s)
    np.testing.assert_allclose(ctl.last["h"], k * F1, rtol=1e-12)
    F2 = g.kp * e + g.ki * ctl.integral + g.kd * edot + k * F1
    np.testing.assert_allclose(ctl.last["force_n"], F2, rtol=1e-12)


def test_bumpless_integral_equals_the_paper_form_for_fixed_gains_and_does_not_jump_when_ki_changes():
    robot = preset("default")
    kin = Kinematics(robot)
    L = kin.lengths_from_config(np.array([[0.2, 0.2, 0.1], [0.2, -0.1, 0.3]]))
    tip = kin.tip(L)
    g = Gains([1, 2, 3], [10, 20, 30], [0, 0, 0])
    a = MTJController(robot, MTJParams(use_h=False, bumpless=True))
    b = MTJController(robot, MTJParams(use_h=False, bumpless=False))
    for k in range(5):
        ref = tip + 0.002 * np.array([1, -1, 0.5]) * (k + 1)
        np.testing.assert_allclose(a.step(tip, L, ref, np.zeros(3), g), b.step(tip, L, ref, np.zeros(3), g), rtol=1e-12)
    # Zero error, K_I doubled: the bumpless task force stays, the paper's form doubles its integral part.
    g2 = Gains([1, 2, 3], [20, 40, 60], [0, 0, 0])
    Fa, Fb = a.last["force_n"].copy(), b.last["force_n"].copy()
    a.step(tip, L, tip, np.zeros(3), g2)
    b.step(tip, L, tip, np.zeros(3), g2)
    np.testing.assert_allclose(a.last["force_n"], Fa - g.kp * (ref - tip), rtol=1e-12)
    np.testing.assert_allclose(b.last["force_n"], 2 * (Fb - g.kp * (ref - tip)), rtol=1e-12)


def test_predicted_tip_is_the_camera_tip_plus_the_kinematic_motion_over_its_age():
    """Smith prediction (module docstring, "Tip prediction"): X_cam + FK(L_now) - FK(L(t - a)),
    with FK(L(t - a)) interpolated between the periods kept; age 0 returns the camera's tip; an
    age beyond the history uses the oldest lengths kept; a missing tip is returned as it is and
    its lengths still enter the history."""
    robot = preset("default")
    kin = Kinematics(robot)
    ctl = MTJController(robot, MTJParams(dt_s=0.05, predict_tip=True, tip_history_s=0.1))
    # three sets of lengths: the arm bending step by step in the first segment's plane
    base = np.asarray(_rest_lengths(robot))
    Ls = [base - np.array([1, -0.5, -0.5, 0, 0, 0]) * 1e-3 * k for k in range(4)]
    fk = [kin.tip(L) for L in Ls]
    cam = np.array([0.01, 0.02, 0.3])
    assert np.allclose(ctl.predicted_tip(cam, Ls[0], 0.0), cam)
    assert np.allclose(ctl.predicted_tip(cam, Ls[1], 0.05), cam + fk[1] - fk[0])
    assert np.allclose(ctl.predicted_tip(cam, Ls[2], 0.075), cam + fk[2] - (0.5 * fk[1] + 0.5 * fk[0]))
    nan = ctl.predicted_tip(np.full(3, np.nan), Ls[3], 0.05)
    assert np.all(np.isnan(nan))  # returned as it is (step refuses it)
    # 0.1 s / 0.05 s + 1 = 3 periods kept: Ls[2], Ls[3] (the missing tip's) and Ls[3] again;
    # 1 s back is the oldest, Ls[2]
    assert np.allclose(ctl.predicted_tip(cam, Ls[3], 1.0), cam + fk[3] - fk[2])
    with pytest.raises(ValueError, match="tip_age_s"):
        ctl.predicted_tip(cam, Ls[3], -0.01)
    with pytest.raises(ValueError, match="tip_history_s"):
        MTJParams(dt_s=0.05, tip_history_s=0.01)
    with pytest.raises(ValueError, match="predict_tip"):
        MTJParams(predict_tip="yes")


def _rest_lengths(robot):
    """Tendon lengths of the straight arm under a small pretension, from the PCC statics."""
    return PCCStatics(robot).solve(np.full(6, 0.5)).tendon_lengths_m


def test_tip_prediction_recovers_tracking_with_a_camera_delay():
    """The installed default controller along eq. 15 on the PCC plant with a 100 ms camera:
    without prediction the error grows several times over; with it (the frame's true age) it
    stays within 1.5x the undelayed error."""
    from tdcr_twin.control.baselines import make_controller
    from tdcr_twin.tasks.camera import CameraModel
    from tdcr_twin.tasks.evaluation import track
    from tdcr_twin.tasks.trajectories import eq15

    robot = preset("default")
    traj = eq15()

    def rmse(latency, predict):
        tuner, params = make_controller("fixed", "default", "pcc", predict_tip=predict)
        plant = PCCPlant(robot, camera=CameraModel(latency_s=latency, fps=20.0))
        res = track(MTJController(robot, params), tuner, plant, traj, duration_s=20.0)
        return res.metrics["rmse_m"]["norm"]

    ideal = rmse(0.0, True)
    assert rmse(0.1, True) < 1.5 * ideal
    assert rmse(0.1, False) > 3 * ideal


def test_tip_offset_age_keeps_the_camera_correction_that_old():
    """With tip_offset_age_s = 0.1 s (two periods) and fresh frames, the predicted tip is the
    kinematics now plus the camera-minus-kinematics offset of two periods ago."""
    robot = preset("default")
    kin = Kinematics(robot)
    ctl = MTJController(robot, MTJParams(dt_s=0.05, predict_tip=True, tip_offset_age_s=0.1))
    base = np.asarray(_rest_lengths(robot))
    Ls = [base - np.array([1, -0.5, -0.5, 0, 0, 0]) * 1e-3 * k for k in range(4)]
    cams = [np.array([0.01, 0.0, 0.3]) + 1e-3 * k for k in range(4)]
    out = [ctl.predicted_tip(c, L, 0.0) for c, L in zip(cams, Ls)]
    assert np.allclose(out[0], cams[0])
    assert np.allclose(out[1], kin.tip(Ls[1]) + cams[0] - kin.tip(Ls[0]))  # none old enough yet: the oldest
    assert np.allclose(out[3], kin.tip(Ls[3]) + cams[1] - kin.tip(Ls[1]))
    assert np.allclose(out[2], kin.tip(Ls[2]) + cams[0] - kin.tip(Ls[0]))


def test_tip_lead_extrapolates_the_prediction_along_the_last_motion_up_to_its_limit():
    """tip_lead_s tau: the predicted tip plus (FK(L_now) - FK(L_prev)) tau / dt; a longer
    extrapolation is cut to tip_lead_limit_m along the same direction; the first call (no
    motion yet) and tau 0 add nothing; bad values are refused."""
    robot = preset("default")
    kin = Kinematics(robot)
    base = np.asarray(_rest_lengths(robot))
    step = np.array([1, -0.5, -0.5, 0, 0, 0]) * 1e-4  # a small bend per period
    cam = np.array([0.01, 0.02, 0.3])

    def two_calls(step_m, **kw):
        ctl = MTJController(robot, MTJParams(dt_s=0.05, predict_tip=True, **kw))
        first = ctl.predicted_tip(cam, base, 0.0)
        return first, ctl.predicted_tip(cam, base - step_m, 0.0)

    moved = kin.tip(base - step) - kin.tip(base)
    first, second = two_calls(step, tip_lead_s=0.025)
    assert np.allclose(first, cam)
    assert np.allclose(second, cam + 0.5 * moved)  # half a period ahead
    assert np.allclose(two_calls(step)[1], cam)  # no lead
    big = step * 100  # 100 x the motion: the extrapolation is cut to the limit
    _, cut = two_calls(big, tip_lead_s=0.025, tip_lead_limit_m=1e-4)
    ahead = kin.tip(base - big) - kin.tip(base)
    assert np.linalg.norm(cut - cam) == pytest.approx(1e-4)
    assert np.allclose((cut - cam) / 1e-4, ahead / np.linalg.norm(ahead))
    for kw, message in (({"tip_lead_s": 0.06}, "tip_lead_s"), ({"tip_lead_s": -0.01}, "tip_lead_s"),
                        ({"tip_lead_limit_m": 0.0}, "tip_lead_limit_m")):
        with pytest.raises(ValueError, match=message):
            MTJParams(dt_s=0.05, predict_tip=True, **kw)
    with pytest.raises(ValueError, match="needs predict_tip"):
        MTJParams(dt_s=0.05, tip_lead_s=0.025)


def test_tip_lead_shrinks_the_friction_limit_cycle_of_a_hold():
    """A twin of the training ranges with 0.2-2 N of friction per tendon and 0.64x damping:
    with these gains the hold at eq. 17's first point hunts in a 4 Hz limit cycle about 8 mm
    from the target; half a period of lead (the hold's lag) takes a third of it off
    (docs/robustness.md, cause 3). The mean distance over the last 5 s of a 30 s hold."""
    from tdcr_twin.control.baselines import compliance_params
    from tdcr_twin.tasks.plants import PlantVariant
    from tdcr_twin.tasks.trajectories import eq17

    robot = preset("long")
    twin = {"damping_scale": 0.639, "stiffness_scale": 0.940, "disk_mass_scale": 0.910,
            "tendon_friction_n": np.array([1.637, 1.953, 0.214, 1.220, 1.486, 0.904])}
    gains = Gains.from_vector([5.98, 5.98, 4.80, 10.42, 10.42, 12.63, 0.197, 0.197, 0.148])
    target = eq17().sample([0.0])[0][0]

    def hold(lead):
        ctl = MTJController(robot, compliance_params(tendon_damping_n_s_m=283.0, tip_lead_s=lead))
        plant = PlantVariant("friction", twin_parameters=twin).make(robot, "twin")
        m, dist = plant.reset(), []
        for _ in range(600):
            m = plant.apply(ctl.step(m.tip_m, m.tendon_lengths_m, target, np.zeros(3), gains, m.tip_age_s))
            dist.append(np.linalg.norm(plant.true_tip_m - target))
        return float(np.mean(dist[-100:]))

    without, with_lead = hold(0.0), hold(0.025)
    assert without > 5e-3  # the limit cycle: far beyond the 1 mm a hold should settle within
    assert with_lead < 0.8 * without


def test_tendon_damping_opposes_the_fast_part_of_each_tendon_s_length_rate():
    """c v_hp less its mean: a tendon paid out quickly gets more tension than the others; a
    constant rate fades with the high-pass; zero c (the default) changes nothing."""
    robot = preset("default")
    p = MTJParams(dt_s=0.05, law="compliance", use_h=False, velocity_filter_s=0.0, tendon_damping_n_s_m=100.0,
                  tendon_damping_highpass_s=0.1)
    ctl = MTJController(robot, p)
    L0 = np.asarray(_rest_lengths(robot))
    rate = np.array([1e-2, 0, 0, 0, 0, 0])  # tendon 1 paid out at 10 mm/s
    assert np.allclose(ctl._tendon_damping(L0), 0)
    d1 = ctl._tendon_damping(L0 + rate * 0.05)
    a = 1 - np.exp(-0.5)  # the high-pass's low-pass step at dt / tau = 0.5
    v_hp = rate * (1 - a)
    assert np.allclose(d1, 100.0 * (v_hp - v_hp.mean()))
    assert d1[0] > 0 and np.all(d1[1:] < 0)
    for k in range(2, 40):
        d = ctl._tendon_damping(L0 + rate * 0.05 * k)
    assert np.abs(d).max() < 1e-3 * np.abs(d1).max()  # a steady rate is the commanded motion: no damping
    with pytest.raises(ValueError, match="compliance law only"):
        MTJParams(tendon_damping_n_s_m=10.0)
    with pytest.raises(ValueError, match="tendon_damping_highpass_s"):
        MTJParams(law="compliance", tendon_damping_highpass_s=-1.0)


def test_tendon_damping_adapts_to_the_vibration_at_a_hold_and_only_there():
    """d(ln c)/dt = rho (s / s0 - 1) within [c0, c_max] while the reference stands still: a
    vibration of the lengths above s0 raises c at that rate (closed form once s has settled),
    still lengths bring it back down to c0 and no lower, a moving reference freezes it; the
    adaptation is off by default and bad values are refused."""
    from tdcr_twin.control.mtj import TENDON_DAMPING_ADAPTATION_FILTER_S

    robot = preset("default")
    dt, rho, s0 = 0.01, 2.0, 0.004
    p = MTJParams(dt_s=dt, law="compliance", use_h=False, velocity_filter_s=0.0, tendon_damping_n_s_m=100.0,
                  tendon_damping_adaptation_per_s=rho, tendon_damping_vibration_m_s=s0, tendon_damping_max_n_s_m=400.0)
    ctl = MTJController(robot, p)
    L0 = np.asarray(_rest_lengths(robot))
    pattern = np.array([1, -1, 1, -1, 1, -1], dtype=float)  # zero mean: all of it is "fast"
    ctl._holding = True
    amplitude = 0.012 * dt  # a length step of 0.12 mm a period: a rate of 12 mm/s, its sign flipping each period
    for k in range(400):  # 4 s: s settles at 12 mm/s = 3 s0, c climbs at up to 2 rho = 4 /s to c_max
        ctl._tendon_damping(L0 + amplitude * (k % 2) * pattern)
    assert ctl.vibration_m_s == pytest.approx(0.012, rel=0.05)
    assert ctl.damping_n_s_m == 400.0  # at the ceiling
    c_before = ctl.damping_n_s_m
    for k in range(10):  # one more period at s = 3 s0 below the ceiling: the closed-form rate
        ctl.damping_n_s_m = 200.0
        ctl._tendon_damping(L0 + amplitude * ((400 + k) % 2) * pattern)
        s = ctl.vibration_m_s
        assert ctl.damping_n_s_m == pytest.approx(200.0 * np.exp(rho * (s / s0 - 1) * dt))
    ctl._holding = False  # along a moving reference: frozen, whatever the vibration
    c_frozen = ctl.damping_n_s_m
    for k in range(50):
        ctl._tendon_damping(L0 + amplitude * (k % 2) * pattern)
    assert ctl.damping_n_s_m == c_frozen
    ctl._holding, ctl._error_norm = True, 0.02  # on the way to a new target (error beyond the band): frozen too
    for k in range(50):
        ctl._tendon_damping(L0 + amplitude * (k % 2) * pattern)
    assert ctl.damping_n_s_m == c_frozen
    ctl._error_norm = 0.0
    ctl._holding = True  # still lengths: s decays, c comes back to c0 and stays there
    for _ in range(1000):
        ctl._tendon_damping(L0)
    assert ctl.vibration_m_s < 0.012 * np.exp(-0.5 * 1000 * dt / TENDON_DAMPING_ADAPTATION_FILTER_S)
    assert ctl.damping_n_s_m == 100.0 < c_before
    assert MTJController(robot, MTJParams(dt_s=dt, law="compliance", tendon_damping_n_s_m=100.0)).damping_n_s_m == 100.0
    for kw, says in (({"tendon_damping_adaptation_per_s": -1.0}, "tendon_damping_adaptation_per_s must be"),
                     ({"tendon_damping_adaptation_per_s": 1.0, "tendon_damping_max_n_s_m": 50.0}, "needs 0 <"),
                     ({"tendon_damping_vibration_m_s": 0.0}, "tendon_damping_vibration_m_s must be")):
        with pytest.raises(ValueError, match=says):
            MTJParams(law="compliance", tendon_damping_n_s_m=100.0, **kw)
    with pytest.raises(ValueError, match="compliance law only"):
        MTJParams(tendon_damping_adaptation_per_s=1.0, tendon_damping_n_s_m=0.0, law="paper")


def test_reference_preview_acts_on_the_reference_that_far_ahead_along_its_velocity():
    """reference_preview_s p: the law given (X_d, v_d) commands what it commands without the
    preview given (X_d + p v_d, v_d), step after step (the compliance law, with its integral and
    tip prediction); bad values are refused."""
    from tdcr_twin.control.baselines import compliance_params

    robot = preset("long")
    p = 0.04
    base = np.asarray(_rest_lengths(robot))
    g = Gains.from_vector([2.0, 2.0, 1.5, 5.0, 5.0, 4.0, 0.05, 0.05, 0.04])
    with_preview = MTJController(robot, compliance_params(dt_s=0.01, reference_preview_s=p))
    without = MTJController(robot, compliance_params(dt_s=0.01))
    tip = np.array([0.0, 0.0, robot.total_length_m - 1e-3])
    for k in range(6):
        ref = np.array([0.01 + 0.002 * k, -0.003 * k, 0.49])
        vel = np.array([0.2, -0.3, 0.01 * k])
        L = base - np.array([1, -0.5, -0.5, 0.5, 0, -0.5]) * 1e-4 * k
        a = with_preview.step(tip + 1e-4 * k, L, ref, vel, g)
        b = without.step(tip + 1e-4 * k, L, ref + p * vel, vel, g)
        assert np.allclose(a, b, atol=1e-12)
    assert not np.allclose(a, MTJController(robot, compliance_params(dt_s=0.01)).step(tip, L, ref, vel, g))
    for bad in (-0.01, float("nan"), 2.0):
        with pytest.raises(ValueError, match="reference_preview_s"):
            MTJParams(reference_preview_s=bad)


def test_a_faster_loop_with_the_reference_preview_keeps_the_slower_loop_s_aim_on_a_move():
    """The plants get the reference at the end of each period, so a 50 ms loop aims 50 ms ahead
    and a 10 ms one only 10 ms: along a training move on `long`'s twin, the 10 ms loop lags more
    than the 50 ms one without a preview, and with p = 40 ms it tracks about as the 50 ms loop."""
    from tdcr_twin.control.baselines import make_controller
    from tdcr_twin.tasks.benchmark import training_paths
    from tdcr_twin.tasks.evaluation import track
    from tdcr_twin.tasks.plants import TwinPlant

    robot = preset("long")
    path = training_paths(robot, np.random.default_rng(1), 1)[0]  # minimum-jerk moves

    def rmse(**kw):
        tuner, params = make_controller("fixed", "long", "twin", law="compliance", friction_compensation_n=0.0,
                                        friction_adaptation_n_m_s=0.0, **kw)  # the twin has no friction
        res = track(MTJController(robot, params), tuner, TwinPlant(robot, dt_s=params.dt_s), path, duration_s=6.0)
        return res.metrics["rmse_m"]["norm"]

    slow = rmse(dt_s=0.05, tip_lead_s=0.0, reference_preview_s=0.0)
    fast = rmse(dt_s=0.01, tip_lead_s=0.0, reference_preview_s=0.0)
    fast_preview = rmse(dt_s=0.01, tip_lead_s=0.0, reference_preview_s=0.04)
    assert fast > 1.5 * slow
    assert fast_preview < 1.25 * slow and fast_preview < 0.7 * fast


def test_friction_compensation_adds_f_on_the_sign_of_each_tendon_s_command_rate():
    """The compensated law commands the uncompensated one's raw tensions plus f sigma, sigma the
    sign of the rate of each tendon's command T_P + T_I (the tendon damping left out; tau 0: the
    last change; a change of zero keeps the last sign; with tau the sign of the low-passed
    rate); it feeds nothing back into the law."""
    robot = preset("long")
    f = 1.25
    g = Gains.from_vector([2.0, 2.0, 1.5, 5.0, 5.0, 4.0, 0.0, 0.0, 0.0])
    base = np.asarray(_rest_lengths(robot))
    tip = np.array([0.0, 0.0, robot.total_length_m - 1e-3])
    common = dict(law="compliance", use_h=False, dt_s=0.01, tendon_damping_n_s_m=50.0)
    for tau in (0.0, 0.03):
        plain = MTJController(robot, MTJParams(**common))
        comp = MTJController(robot, MTJParams(**common, friction_compensation_n=f, friction_compensation_tau_s=tau))
        prev, rate, sigma = None, np.zeros(6), np.zeros(6)
        a = 1.0 if tau == 0 else 1 - np.exp(-0.01 / tau)
        for k in range(12):
            ref = np.array([0.01 * np.sin(k / 3), 0.004 * k, 0.49])
            L = base - np.array([1, -0.5, -0.5, 0.5, 0, -0.5]) * 1e-4 * np.cos(k / 2)
            plain.step(tip, L, ref, np.zeros(3), g)
            comp.step(tip, L, ref, np.zeros(3), g)
            raw, command = plain.last["raw_tensions_n"], plain.last["command_n"]
            assert k == 0 or not np.allclose(raw, command)  # the damping (from the 2nd step) is not in the command
            if prev is not None:
                rate = rate + a * ((command - prev) / 0.01 - rate)
                sigma = np.where(rate != 0, np.sign(rate), sigma)
            prev = command.copy()
            np.testing.assert_allclose(comp.last["raw_tensions_n"], raw + f * sigma, atol=1e-12)
        assert np.all(np.abs(sigma) == 1)
        np.testing.assert_allclose(comp.tension_integral, plain.tension_integral, atol=1e-12)
    # an unchanged command (no integral, the same measurement): tau 0 keeps the last sign
    hold = MTJController(robot, MTJParams(law="compliance", use_h=False, dt_s=0.01, velocity_filter_s=0.0,
                                          friction_compensation_n=f, friction_compensation_tau_s=0.0))
    g0 = Gains.from_vector([2.0, 2.0, 1.5, 0, 0, 0, 0, 0, 0])
    ref = np.array([0.01, 0.0, 0.49])
    hold.step(tip, base, ref, np.zeros(3), g0)
    hold.step(tip + [0.002, 0, 0], base, ref, np.zeros(3), g0)
    kept = hold.friction_sign.copy()
    for _ in range(3):
        hold.step(tip + [0.002, 0, 0], base, ref, np.zeros(3), g0)
    assert np.any(kept != 0) and np.array_equal(hold.friction_sign, kept)
    for bad in (-0.5, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="friction_compensation_n"):
            MTJParams(law="compliance", friction_compensation_n=bad)
    with pytest.raises(ValueError, match="friction_compensation_tau_s"):
        MTJParams(law="compliance", friction_compensation_tau_s=-0.1)
    with pytest.raises(ValueError, match="compliance law only"):
        MTJParams(friction_compensation_n=1.0)


@pytest.mark.parametrize("friction_n, compensated, settles", [(1.5, 0.0, False), (1.5, 1.0, True), (0.0, 1.0, True)])
def test_friction_compensation_ends_the_limit_cycle_tendon_friction_keeps_about_a_hold(friction_n, compensated, settles):
    """`long`'s twin baseline holding eq. 17's start on its twin with 1.5 N per tendon and 0.6x
    damping: without the compensation the error whirls about the hold at about 4 mm; with
    f = 1 N it settles within 1 mm, and it still does on the twin without friction."""
    from tdcr_twin.control.baselines import make_controller
    from tdcr_twin.tasks.evaluation import track
    from tdcr_twin.tasks.plants import PlantVariant
    from tdcr_twin.tasks.trajectories import eq17

    robot = preset("long")
    tuner, params = make_controller("fixed", "long", "twin", friction_compensation_n=compensated,
                                    friction_adaptation_n_m_s=0.0)  # f fixed
    plant = PlantVariant("x", twin_parameters={"damping_scale": 0.6, "tendon_friction_n": friction_n}).make(
        robot, "twin", dt_s=params.dt_s)
    res = track(MTJController(robot, params), tuner, plant, eq17(), duration_s=params.dt_s, from_rest=True,
                preroll_timeout_s=8.0)
    assert res.preroll_converged is settles
    if not settles:
        last = np.linalg.norm(res.reference_m - res.tip_m, axis=1)[-100:]
        assert last.mean() > 2.5e-3


def test_friction_adaptation_integrates_the_hold_error_above_its_aim_within_the_band():
    """At a hold (reference velocity zero) with the tip at a fixed distance d from it, f moves by
    gamma (d - e0) dt per period (e_bar = d from the first step), clipped to [0, max]; frozen along
    a moving reference and for d beyond the band; the command carries f sigma with the f of the step."""
    from tdcr_twin.control.mtj import FRICTION_ADAPTATION_BAND

    robot = preset("long")
    g = Gains.from_vector([2.0, 2.0, 1.5, 5.0, 5.0, 4.0, 0.0, 0.0, 0.0])
    base = np.asarray(_rest_lengths(robot))
    ref = np.array([0.0, 0.0, robot.total_length_m - 0.01])
    gamma, e0, f0, fmax = 1000.0, 0.002, 0.75, 1.2  # f reaches fmax after 45 periods and 0 after 75
    kw = dict(law="compliance", use_h=False, dt_s=0.01, friction_compensation_n=f0, friction_compensation_tau_s=0.0,
              friction_adaptation_n_m_s=gamma, friction_adaptation_error_m=e0, friction_compensation_max_n=fmax)
    for d, moving, start, expect in [(0.003, False, f0, lambda k: min(f0 + gamma * 0.001 * 0.01 * k, fmax)),
                                     (0.001, False, f0, lambda k: max(f0 - gamma * 0.001 * 0.01 * k, 0.0)),
                                     (0.003, False, 0.0, lambda k: min(gamma * 0.001 * 0.01 * k, fmax)),  # from 0
                                     (0.003, True, f0, lambda k: f0),
                                     (1.01 * FRICTION_ADAPTATION_BAND * e0, False, f0, lambda k: f0)]:
        ctl = MTJController(robot, MTJParams(**{**kw, "friction_compensation_n": start}))
        plain = MTJController(robot, MTJParams(**{**kw, "friction_adaptation_n_m_s": 0.0}))
        tip = ref + np.array([d, 0.0, 0.0])
        vel = np.array([0.0, 1e-3, 0.0]) if moving else np.zeros(3)
        for k in range(1, 101):
            ctl.step(tip, base, ref, vel, g)
            plain.step(tip, base, ref, vel, g)
            assert ctl.friction_n == pytest.approx(expect(k), abs=1e-12)
            np.testing.assert_allclose(ctl.last["raw_tensions_n"] - ctl.friction_n * ctl.friction_sign,
                                       plain.last["raw_tensions_n"] - f0 * plain.friction_sign, atol=1e-9)
    assert MTJController(robot, MTJParams(**kw)).friction_n == f0  # a new controller starts at f0
    for name, bad in [("friction_adaptation_n_m_s", -1.0), ("friction_adaptation_n_m_s", float("nan")),
                      ("friction_adaptation_error_m", 0.0), ("friction_adaptation_error_m", 2.0),
                      ("friction_compensation_max_n", -0.1), ("friction_compensation_max_n", 0.0)]:
        with pytest.raises(ValueError, match=name):
            MTJParams(**{**kw, name: bad})
    with pytest.raises(ValueError, match="exceeds friction_compensation_max_n"):
        MTJParams(**{**kw, "friction_compensation_n": 1.5})
    MTJParams(**{**kw, "friction_compensation_n": 3.0, "friction_adaptation_n_m_s": 0.0})  # no adaptation: no bound
    with pytest.raises(ValueError, match="compliance law only"):
        MTJParams(friction_adaptation_n_m_s=100.0)


@pytest.mark.parametrize("adapt", [0.0, 100.0])
def test_friction_adaptation_ends_the_whirl_the_rig_s_cascade_keeps_at_a_hold(adapt):
    """`long`'s twin baseline with f set to 0.75 N holding eq. 17's start through the rig's cascade on the
    twin with 1.5 N per tendon and 0.6x damping (the emulator's friction robot), the rig's camera:
    with f fixed the tip whirls about the hold and never stays within the rig's 3 mm; with the
    adaptation f rises and the hold settles."""
    from dataclasses import replace as _replace

    from tdcr_twin.control.baselines import make_controller
    from tdcr_twin.rig.cascade_plant import TIMESTEP_S, CascadePlant
    from tdcr_twin.rig.config import RigConfig
    from tdcr_twin.sim.model import ModelOptions
    from tdcr_twin.tasks.camera import CameraModel
    from tdcr_twin.sim.twin import Twin
    from tdcr_twin.tasks.evaluation import track
    from tdcr_twin.tasks.trajectories import eq17

    robot = preset("long")
    rig = RigConfig.load()
    tuner, params = make_controller("fixed", "long", "twin", limit_n=rig.safety.soft_limit_n)
    params = _replace(params, friction_compensation_n=0.75, friction_adaptation_n_m_s=adapt)
    camera = CameraModel(latency_s=0.05, jitter_s=0.01, fps=20.0, noise_m=0.0003)  # the robustness bench's rig camera
    twin = Twin(robot, ModelOptions(timestep_s=TIMESTEP_S))
    twin.set_parameters(tendon_friction_n=1.5, damping_scale=0.6)
    plant = CascadePlant(twin, rig, dt_s=params.dt_s, camera=camera, rng=np.random.default_rng(0))
    ctl = MTJController(robot, params)
    res = track(ctl, tuner, plant, eq17(), duration_s=params.dt_s, from_rest=True, preroll_timeout_s=10.0,
                settle_tol_m=0.003)
    assert res.preroll_converged is (adapt > 0)
    assert (ctl.friction_n > 0.9) is (adapt > 0)
