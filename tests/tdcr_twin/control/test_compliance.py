"""The compliance-normalized MTJ law (``MTJParams(law="compliance")``): its model compliance
against the PCC statics, its Jacobian against finite differences, holds at deep bends where
the paper's law runs away, and its two additions: the reference governor (engaged by
saturation, released within reach) and the leak of the integral's null-space part (the
projection checked against the PCC statics, rank-deficient cases, a loop that winds up
without it)."""

import numpy as np
import pytest

from tdcr_twin.control import FixedGains, Gains, MTJController, MTJParams
from tdcr_twin.control.baselines import baseline_params, make_tuner
from tdcr_twin.control.compliance import TaskCompliance
from tdcr_twin.control.slack import SlackHandler
from tdcr_twin.tasks.evaluation import track
from tdcr_twin.pcc.kinematics import Kinematics
from tdcr_twin.tasks.plants import PCCPlant
from tdcr_twin.robot import preset
from tdcr_twin.pcc.statics import PCCStatics
from tdcr_twin.tasks.trajectories import point_to_point


def test_bending_config_jacobian_is_the_finite_difference_of_the_tip():
    robot = preset("default")
    kin = Kinematics(robot)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = np.column_stack([[s.length_m for s in robot.segments], rng.uniform(-1.2, 1.2, (2, 2))])
        Jt = kin.bending_config_jacobian(kin.lengths_from_config(q))
        fd = np.zeros((3, 4))
        for j, (k, c) in enumerate([(0, 1), (0, 2), (1, 1), (1, 2)]):
            dq = np.zeros_like(q)
            dq[k, c] = 1e-6
            fd[:, j] = (kin.tip(kin.lengths_from_config(q + dq)) - kin.tip(kin.lengths_from_config(q - dq))) / 2e-6
        np.testing.assert_allclose(Jt, fd, atol=1e-8)


@pytest.mark.parametrize("tensions", [[17, 1, 1, 9, 9, 1], [94, 1, 1, 46, 46, 1], [1, 1, 1, 30, 1, 1],
                                      [20, 1, 1, 1, 20, 1]])
def test_model_compliance_matches_the_pcc_statics_within_thirty_percent(tensions):
    """Lambda = J_theta C_b J_theta^T against the PCC statics' own response to a task force
    through -J^T (finite differences): the eigenvalues agree within 30 % (the model leaves out
    gravity and the tendons' moments; measured 5-25 %), from a mild bend to a curl whose
    largest eigenvalue is ten times smaller than the straight arm's."""
    robot = preset("default")
    st, kin = PCCStatics(robot), Kinematics(robot)
    T = np.asarray(tensions, float) + 3.0  # every tendon taut, so that T -/+ J^T dF stays >= 0
    base = st.solve(T)
    J = kin.bending_jacobian(base.tendon_lengths_m)
    measured = np.zeros((3, 3))
    for a in range(3):
        dF = np.zeros(3)
        dF[a] = 0.1  # [N]: small against the tensions, large against the solver's tolerance
        measured[:, a] = (st.solve(T - J.T @ dF, warm_start=base).tip_m
                          - st.solve(T + J.T @ dF, warm_start=base).tip_m) / 0.2
    model = TaskCompliance(robot).matrix(base.tendon_lengths_m)
    ev_meas = np.sort(np.linalg.eigvals(measured).real)
    ev_model = np.linalg.eigvalsh(model)
    np.testing.assert_allclose(ev_model, ev_meas, rtol=0.3)


def test_normalizers_floor_the_stiff_directions():
    robot = preset("default")
    comp = TaskCompliance(robot)
    straight = Kinematics(robot).straight_lengths_m
    lam_max, N = comp.normalizers(straight, 0.01)
    w = np.linalg.eigvalsh(comp.matrix(straight))
    assert abs(w[0]) < 1e-12 * w[-1]  # the straight arm cannot move along its axis
    np.testing.assert_allclose(np.linalg.eigvalsh(N).max(), 1 / (0.01 * lam_max))
    with pytest.raises(ValueError, match="floor"):
        comp.normalizers(straight, 0.0)
    with pytest.raises(ValueError, match="law"):
        MTJParams(law="newton")


def test_without_common_mode_leaves_each_segment_lowest_at_zero():
    s = SlackHandler(np.array([0, 0, 0, 1, 1, 1]), 1.0, 147.0)
    out = s.without_common_mode([5.0, 2.0, 3.0, -1.0, 4.0, 0.0])
    np.testing.assert_allclose(out, [3.0, 0.0, 1.0, 0.0, 5.0, 1.0])


def test_compliance_law_holds_a_deep_single_tendon_bend_where_the_paper_law_runs_away():
    """The tip of tendon 1 alone at 30.6 N (a 0.24 m sideways bend of the proximal segment on
    the default arm), reached from the straight arm in 3 s and held 4 s on the PCC plant:
    the paper's law with the tuned baseline runs into the working limit and ends hundreds of
    millimetres off; the compliance law ends within 0.1 mm."""
    robot = preset("default")
    T = np.zeros(6)
    T[0] = 30.6
    target = PCCStatics(robot).solve(T).tip_m
    path = point_to_point(np.array([[0, 0, robot.total_length_m], target]), move_s=3.0, dwell_s=4.0)
    paper = track(MTJController(robot, baseline_params()), make_tuner("fixed", "default"), PCCPlant(robot), path,
                  preroll_timeout_s=0.05)
    assert np.linalg.norm(paper.reference_m[-1] - paper.tip_m[-1]) > 0.1
    assert paper.tensions_n.max() >= robot.tendons.working_limit_n - 1e-9
    law = MTJParams(use_h=False, law="compliance")
    res = track(MTJController(robot, law), FixedGains(Gains(0.2, 8.0, 0.0)), PCCPlant(robot), path,
                preroll_timeout_s=0.5)  # the straight arm settles at the path's start in the 0.5 s hold
    assert np.linalg.norm(res.reference_m[-1] - res.tip_m[-1]) < 1e-4
    assert res.metrics["tracked"] and res.tensions_n.max() < 60


def test_a_reference_out_of_reach_saturates_but_the_leak_brings_the_arm_back():
    """A move into the workspace's interior out of reach ((-0.06, 0, 0.25) m on `default`: no
    tension set within 147 N reaches it) drives every tendon to the limit; once the reference
    is back in reach, the leak of the saturated integral lets the arm follow it (final error
    below 0.1 mm), where without it the arm stays locked at the limit 0.3 m away."""
    robot = preset("default")
    T = np.zeros(6)
    T[0] = 20.0
    back = PCCStatics(robot).solve(T).tip_m
    path = point_to_point(np.array([[0, 0, 0.4], [0.12, 0.0, 0.266], [-0.06, 0, 0.25], [0.12, 0.0, 0.266], back]),
                          move_s=1.5, dwell_s=2.0)
    final = {}
    for leak in (1.0, 0.0):
        res = track(MTJController(robot, MTJParams(use_h=False, law="compliance", saturation_leak_s=leak)),
                    FixedGains(Gains(0.2, 8.0, 0.0)), PCCPlant(robot), path, preroll_timeout_s=0.05)
        assert res.tensions_n.max() >= robot.tendons.working_limit_n - 1e-9  # it did saturate on the way
        final[leak] = np.linalg.norm(res.reference_m[-1] - res.tip_m[-1])
    assert final[1.0] < 1e-4 and final[0.0] > 0.1


def test_a_lower_limit_caps_the_command_and_its_anti_windup():
    """limit_n (a rig's soft limit): the law commands no tension above it and judges saturation
    against it, so its integral stops growing there instead of winding up against a clamp
    it cannot see (as it does with the robot's 147 N limit when something else clamps at 10 N)."""
    robot = preset("default")
    with pytest.raises(ValueError, match="limit_n"):
        MTJParams(limit_n=0.5)
    kin = Kinematics(robot)
    L = kin.lengths_from_config(np.array([[0.2, 0.0, 0.0], [0.2, 0.0, 0.0]]))
    tip = kin.tip(L)
    target = tip + np.array([0.2, 0.0, -0.1])  # far out of reach under 10 N
    g = Gains([0.2] * 3, [8.0] * 3, [0.0] * 3)
    integral = {}
    for limit in (10.0, None):
        ctl = MTJController(robot, MTJParams(use_h=False, law="compliance", limit_n=limit))
        for _ in range(40):  # the tip held still, as behind a clamp
            T = ctl.step(tip, L, target, np.zeros(3), g)
            if limit is not None:
                assert T.max() <= limit + 1e-9
        integral[limit] = np.abs(ctl.tension_integral).max()
        if limit is not None:
            assert ctl.saturated
    assert integral[10.0] < 0.5 * integral[None]


def test_the_reference_governor_engages_on_saturation_and_releases_within_reach():
    """error_limit_m: a reference 0.3 m away changes nothing until a tension saturates; from
    then on the law acts on the error clipped to 30 mm along the same line, with the
    reference velocity dropped (edot = -v), until the reference is back within 30 mm."""
    robot = preset("default")
    with pytest.raises(ValueError, match="error_limit_m"):
        MTJParams(law="compliance", error_limit_m=0.0)
    kin = Kinematics(robot)
    L = kin.lengths_from_config(np.array([[0.2, 0.3, 0.1], [0.2, -0.2, 0.4]]))
    tip = kin.tip(L)
    g = Gains([0.5, 0.5, 0.6], [10.0] * 3, [0.05] * 3)
    direction = np.array([0.6, -0.64, -0.48])  # unit length
    ref_vel = np.array([0.2, 0.1, 0.0])
    gov = MTJController(robot, MTJParams(use_h=False, law="compliance", error_limit_m=0.03, limit_n=10.0))
    plain = MTJController(robot, MTJParams(use_h=False, law="compliance", limit_n=10.0))
    # not saturated yet: the same command as without the governor
    np.testing.assert_array_equal(gov.step(tip, L, tip + 0.3 * direction, ref_vel, g),
                                  plain.step(tip, L, tip + 0.3 * direction, ref_vel, g))
    assert gov.saturated and not gov.governing  # 0.3 m asks for more than 10 N
    for k in range(1, 4):
        tk = tip + 1e-3 * k * direction  # the tip moves, so the filtered velocity is not zero
        gov.step(tk, L, tip + 0.3 * direction, ref_vel, g)
        assert gov.governing
        e = gov.last["error_m"]
        np.testing.assert_allclose(np.linalg.norm(e), 0.03, rtol=1e-12)
        np.testing.assert_allclose(e / 0.03, direction, atol=1e-12)
        np.testing.assert_allclose(gov.last["error_rate_m_s"], -gov.velocity, atol=1e-15)
    # no longer saturated but still far: it stays engaged (a clip that let go as soon as the
    # tensions left the limit would chatter between the two)
    gov.slack.limit_n = 1e6
    gov.step(tip + 3e-3 * direction, L, tip + 0.3 * direction, ref_vel, g)
    assert not gov.saturated and gov.governing and gov.last["governing"]
    tk = tip + 3e-3 * direction
    gov.step(tk, L, tk + 0.02 * direction, ref_vel, g)  # within reach: released, the plain error
    assert not gov.governing and not gov.last["governing"]
    np.testing.assert_allclose(gov.last["error_m"], 0.02 * direction, atol=1e-12)
    gov.slack.limit_n = 10.0
    for _ in range(3):
        gov.step(tip, L, tip + 0.3 * direction, ref_vel, g)
    assert gov.governing
    gov.reset()
    assert not gov.governing


@pytest.mark.parametrize("bad", [-0.01, float("nan"), float("inf"), "0.03", True])
def test_the_new_parameters_refuse_bad_values(bad):
    with pytest.raises(ValueError, match="error_limit_m"):
        MTJParams(law="compliance", error_limit_m=bad)
    with pytest.raises(ValueError, match="null_leak_s"):
        MTJParams(law="compliance", null_leak_s=bad)
    with pytest.raises(ValueError, match="null_leak_s"):
        MTJParams(law="compliance", null_leak_s=None)


def test_the_null_space_leak_is_refused_by_the_paper_law():
    with pytest.raises(ValueError, match="compliance law only"):
        MTJParams(law="paper", null_leak_s=0.3)


def test_null_space_part_is_the_projection_onto_tensions_that_do_not_move_the_tip():
    """TaskCompliance.null_space_part: A n = 0, a projection (idempotent), a segment's common
    mode all in it; and on the PCC statics (an independent model, with gravity) a tension
    change along its S-shaped direction moves the tip less than a tenth of what the same
    change along a direction of A's row space does."""
    robot = preset("default")
    comp = TaskCompliance(robot)
    st = PCCStatics(robot)
    T = np.array([20.0, 4.0, 4.0, 12.0, 4.0, 9.0])
    base = st.solve(T)
    L = base.tendon_lengths_m
    A = comp.tension_map(L)
    rng = np.random.default_rng(0)
    for _ in range(3):
        n = comp.null_space_part(L, rng.normal(size=6))
        np.testing.assert_allclose(A @ n, 0.0, atol=1e-12)
        np.testing.assert_allclose(comp.null_space_part(L, n), n, atol=1e-12)
    for seg in (0, 1):
        common = (robot.tendon_segment == seg).astype(float)
        np.testing.assert_allclose(comp.null_space_part(L, common), common, atol=1e-9)
    s_mode = comp.null_space_part(L, rng.normal(size=6))
    for seg in (0, 1):  # take the common modes out: what is left bends the segments against each other
        idx = robot.tendon_segment == seg
        s_mode[idx] -= s_mode[idx].mean()
    s_mode /= np.linalg.norm(s_mode)
    row = A[0] / np.linalg.norm(A[0])

    def tip_motion(direction, dT=0.5):
        return np.linalg.norm(st.solve(T + dT * direction, warm_start=base).tip_m
                              - st.solve(T - dT * direction, warm_start=base).tip_m)

    assert tip_motion(s_mode) < 0.1 * tip_motion(row)


def _one_segment_arm():
    from tdcr_twin.robot import from_dict, to_dict

    d = to_dict(preset("default"))
    return from_dict({**d, "name": "one-segment", "segments": d["segments"][:1]})


def test_null_space_part_where_the_map_loses_rank():
    """On the straight arm the axial row of A is zero; a one-segment arm has two bending angles
    for three tip coordinates (rank 2 everywhere): the projection stays a projection with
    A n = 0, and the law with the leak runs there."""
    for robot in (preset("default"), preset("long"), _one_segment_arm()):
        comp = TaskCompliance(robot)
        kin = comp.kinematics
        rng = np.random.default_rng(1)
        K = robot.n_segments
        poses = [kin.straight_lengths_m]
        for _ in range(20):
            q = np.column_stack([[s.length_m for s in robot.segments], rng.uniform(-1.0, 1.0, (K, 2))])
            poses.append(kin.lengths_from_config(q))
        for L in poses:
            T = rng.normal(size=robot.n_tendons)
            n = comp.null_space_part(L, T)
            A = comp.tension_map(L)
            assert np.all(np.isfinite(n))
            np.testing.assert_allclose(A @ n, 0.0, atol=1e-9 * np.abs(A).max() * np.abs(T).max() + 1e-15)
            np.testing.assert_allclose(comp.null_space_part(L, n), n, atol=1e-10)
    robot = _one_segment_arm()
    kin = Kinematics(robot)
    L = kin.lengths_from_config(np.array([[robot.segments[0].length_m, 0.3, -0.2]]))
    ctl = MTJController(robot, MTJParams(use_h=False, law="compliance", null_leak_s=0.3, error_limit_m=0.03))
    for _ in range(3):
        T = ctl.step(kin.tip(L), L, kin.tip(L) + 0.01, np.zeros(3), Gains(0.2, 8.0, 0.0))
    assert np.all(np.isfinite(T))


def _low_circle(robot, theta_rad=1.6, tip_speed_m_s=0.2, turns=1.5):
    from tdcr_twin.tasks.trajectories import Trajectory

    L = robot.total_length_m
    r, z = L * (1 - np.cos(theta_rad)) / theta_rad, L * np.sin(theta_rad) / theta_rad
    w = tip_speed_m_s / r
    return Trajectory("low-circle", turns * 2 * np.pi / w,
                      lambda t: np.column_stack([r * np.cos(w * t), r * np.sin(w * t), np.full_like(t, z)]),
                      lambda t: np.column_stack([-r * w * np.sin(w * t), r * w * np.cos(w * t), np.zeros_like(t)]))


def test_the_null_space_leak_keeps_a_loop_around_the_axis_from_winding_up():
    """A circle around the axis at a low height (bend 1.6 rad, 0.2 m/s) on the PCC plant: with
    the tendon-space integral alone its co-contraction grows turn by turn to the working
    limit; with the null-space leak the peak tension stays below half of it and the run
    tracks."""
    robot = preset("default")
    path = _low_circle(robot)
    gains = FixedGains(Gains([0.122, 0.122, 0.208], [12.8, 12.8, 14.4], [0.0] * 3))
    peak, tracked = {}, {}
    for leak in (0.0, 0.3):
        res = track(MTJController(robot, MTJParams(use_h=False, law="compliance", error_limit_m=0.03,
                                                   null_leak_s=leak)), gains, PCCPlant(robot), path)
        peak[leak], tracked[leak] = res.tensions_n.max(), res.metrics["tracked"]
    assert peak[0.0] > 0.9 * robot.tendons.working_limit_n
    assert peak[0.3] < 0.5 * robot.tendons.working_limit_n and tracked[0.3]
