"""PCC statics: closed-form cases, an independent moment balance, gravity beam theory, errors."""

import numpy as np
import pytest

from tdcr_twin.robot import preset
from tdcr_twin.pcc.statics import PCCStatics, StaticsConvergenceError, solve_statics


def weightless(name):
    return preset(name).with_gravity((0.0, 0.0, 0.0))


@pytest.fixture(scope="module")
def rao():
    return PCCStatics(weightless("rao2021"))


@pytest.fixture(scope="module")
def default():
    return PCCStatics(preset("default"))


@pytest.mark.parametrize("name", ["default", "rao2021"])
@pytest.mark.parametrize("tension", [0.0, 3.0, 20.0])
def test_equal_tensions_keep_the_arm_straight(name, tension):
    robot = weightless(name)
    res = PCCStatics(robot).solve(np.full(robot.n_tendons, tension))
    np.testing.assert_allclose(res.tip_m, [0, 0, robot.total_length_m], atol=1e-12)
    np.testing.assert_allclose(res.disk_positions_m[:, :2], 0, atol=1e-12)
    assert res.residual_nm <= 1e-9
    assert res.disk_positions_m.shape == (robot.n_disks + 1, 3)
    np.testing.assert_allclose(res.tendon_lengths_m, [0.5 * robot.total_length_m] * 3 + [robot.total_length_m] * 3)


def circular_arc_tip(robot, tendon, tension):
    """Closed form: tendon `tendon` of segment 1 alone bends it into kappa = T r / (E I),
    segment 2 goes on straight along the end tangent."""
    seg1, seg2 = robot.segments
    ei = robot.backbone.bending_stiffness_nm2
    kappa = tension * seg1.pitch_radius_m / ei
    theta = kappa * seg1.length_m
    a = robot.tendon_angles_rad[tendon]
    d = np.array([np.cos(a), np.sin(a), 0.0])
    z = np.array([0.0, 0.0, 1.0])
    end = (1 - np.cos(theta)) / kappa * d + np.sin(theta) / kappa * z
    tangent = np.sin(theta) * d + np.cos(theta) * z
    return end + seg2.length_m * tangent, kappa, theta


@pytest.mark.parametrize("name", ["default", "rao2021"])
@pytest.mark.parametrize("tendon", [0, 1, 2])
@pytest.mark.parametrize("theta", [0.05, 0.2, 0.35, 0.5])
def test_one_proximal_tendon_gives_the_closed_form_arc(name, tendon, theta):
    robot = weightless(name)
    seg1 = robot.segments[0]
    tension = theta / seg1.length_m * robot.backbone.bending_stiffness_nm2 / seg1.pitch_radius_m
    T = np.zeros(6)
    T[tendon] = tension
    res = PCCStatics(robot).solve(T)
    tip, kappa, _ = circular_arc_tip(robot, tendon, tension)
    assert np.linalg.norm(res.tip_m - tip) <= 1e-4  # 0.1 mm
    # Segment 1 is one arc of constant curvature; segment 2 is straight.
    k = np.linalg.norm(res.curvature, axis=1)
    np.testing.assert_allclose(k[: seg1.n_disks], kappa, rtol=1e-3)
    np.testing.assert_allclose(k[seg1.n_disks :], 0, atol=1e-9)


def test_closed_form_parts_at_large_bending_by_the_chord_effect(rao):
    """Past 0.5 rad the discrete tendon path parts from T r / (E I): each subsegment's moment
    arm is r cos(theta_sub / 2), so kappa = T r cos(kappa l / 2) / (E I) holds instead."""
    robot = rao.robot
    seg1 = robot.segments[0]
    ei, r, l = robot.backbone.bending_stiffness_nm2, seg1.pitch_radius_m, seg1.subsegment_length_m
    for theta in [1.0, 1.5]:
        T = np.zeros(6)
        T[0] = theta / seg1.length_m * ei / r
        res = rao.solve(T)
        tip, _, _ = circular_arc_tip(robot, 0, T[0])
        assert np.linalg.norm(res.tip_m - tip) > 1e-4  # they do part
        k = np.linalg.norm(res.curvature[0])
        assert k == pytest.approx(T[0] * r * np.cos(k * l / 2) / ei, rel=1e-9)


def independent_internal_moments(robot, res, gravity, f_tip=None, m_tip=None):
    """Internal moment at the start of every subsegment, summed load by load with plain loops
    from the returned disk frames (no code shared with the solver)."""
    n = robot.n_disks
    pos, rot = res.disk_positions_m, res.disk_rotations
    holes = robot.tendon_holes_m
    ends = robot.tendon_end_disk
    loads = []  # (point, force) and pure moments
    moments = []
    for i, T in enumerate(res.tensions_n):
        h = [pos[j] + rot[j] @ holes[i] for j in range(ends[i] + 1)]
        for j in range(1, ends[i] + 1):
            f = T * (h[j - 1] - h[j]) / np.linalg.norm(h[j - 1] - h[j])
            if j < ends[i]:
                f = f + T * (h[j + 1] - h[j]) / np.linalg.norm(h[j + 1] - h[j])
                normal = rot[j][:, 2]
                f = f - (f @ normal) * normal
            loads.append((j, h[j], f))
    g = np.asarray(gravity, dtype=float)
    for j in range(1, n + 1):
        loads.append((j, pos[j], robot.disk.mass_kg * g))
        # Backbone weight: integrate along the arc of subsegment j by the midpoint rule.
        kv = res.curvature[j - 1]
        l = robot.subsegment_lengths_m[j - 1]
        kappa = np.linalg.norm(kv)
        for sigma in (np.arange(200) + 0.5) / 200 * l:
            if kappa > 0:
                d = np.array([kv[0], kv[1], 0]) / kappa
                p_local = (1 - np.cos(kappa * sigma)) / kappa * d + np.array([0, 0, np.sin(kappa * sigma) / kappa])
            else:
                p_local = np.array([0, 0, sigma])
            loads.append((j, pos[j - 1] + rot[j - 1] @ p_local, robot.backbone.linear_mass_kg_m * l / 200 * g))
    if f_tip is not None:
        loads.append((n, pos[n], np.asarray(f_tip, float)))
    if m_tip is not None:
        moments.append((n, np.asarray(m_tip, float)))
    out = np.zeros((n, 3))
    for j in range(1, n + 1):
        M = np.zeros(3)
        for k, p, f in loads:
            if k >= j:
                M += np.cross(p - pos[j - 1], f)
        for k, m in moments:
            if k >= j:
                M += m
        out[j - 1] = rot[j - 1].T @ M
    return out


@pytest.mark.parametrize(
    "name, tensions, f_tip, m_tip",
    [
        ("default", [40, 0, 10, 0, 25, 5], None, None),
        ("default", [5, 60, 0, 30, 0, 12], [0.3, -0.2, 0.1], [0.0, 0.02, -0.01]),
        ("rao2021", [2, 0, 0.5, 0, 1.5, 0.2], [0.02, 0.0, 0.0], None),
    ],
)
def test_moment_balance_of_every_subsegment_against_an_independent_sum(name, tensions, f_tip, m_tip):
    robot = preset(name)
    gravity = np.array([0.0, -4.0, -9.81]) if name == "rao2021" else np.array(robot.gravity_m_s2)
    res = PCCStatics(robot).solve(tensions, gravity_m_s2=gravity, tip_force_n=f_tip, tip_moment_nm=m_tip)
    assert res.residual_nm <= 1e-9
    m = independent_internal_moments(robot, res, gravity, f_tip, m_tip)
    ei = robot.backbone.bending_stiffness_nm2
    bending = ei * np.column_stack([-res.curvature[:, 1], res.curvature[:, 0]])
    # Midpoint integration of the backbone weight is accurate to ~1e-8 N m here.
    np.testing.assert_allclose(m[:, :2], bending, atol=1e-7)
    # The first row is the overall moment balance about the base: the base reaction
    # (E I times the first curvature) balances every load on the arm.
    assert np.linalg.norm(m[0, :2] - bending[0]) <= 1e-7


def test_sideways_gravity_converges_to_euler_bernoulli_cantilever():
    """Arm lying in gravity along -x, no tension, small deflection: linear beam theory.

    CCsub evaluates each subsegment's moment at its start, where a distributed load's moment
    is largest, so it over-bends by O(1/n): the error must fall about 4x for 4x the disks."""
    import dataclasses

    base = preset("default")
    g = 0.5  # m/s^2: small loads keep the deflection linear
    errors = []
    for n in (10, 40):
        robot = dataclasses.replace(
            base,
            segments=tuple(dataclasses.replace(s, n_disks=n) for s in base.segments),
            disk=dataclasses.replace(base.disk, mass_kg=0.0, thickness_m=1e-3),
        )
        res = PCCStatics(robot).solve(np.zeros(6), gravity_m_s2=(-g, 0.0, 0.0))
        ei, L = robot.backbone.bending_stiffness_nm2, robot.total_length_m
        delta = robot.backbone.linear_mass_kg_m * g * L**4 / (8 * ei)
        errors.append(-res.tip_m[0] / delta - 1)
        assert abs(res.tip_m[1]) < 1e-12
    assert 0 < errors[1] < 0.02
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.15)


def test_tip_force_bends_like_the_discretized_cantilever(rao):
    """Small tip force: each subsegment takes kappa_j = F (L - s_{j-1}) / (E I) (moment at its
    start); the linearized tip deflection of those arcs is a closed form, and beam theory
    F L^3 / (3 E I) is within the O(1/n) discretization error."""
    robot = rao.robot
    F = 0.002
    res = rao.solve(np.zeros(6), tip_force_n=(F, 0, 0))
    L, ei = robot.total_length_m, robot.backbone.bending_stiffness_nm2
    l = robot.subsegment_lengths_m
    s_end = np.cumsum(l)
    kappa = F * (L - (s_end - l)) / ei
    delta = np.sum(kappa * (l * (L - s_end) + l**2 / 2))
    assert res.tip_m[0] == pytest.approx(delta, rel=2e-3)
    np.testing.assert_allclose(res.curvature[:, 0], kappa, rtol=5e-3)
    assert res.tip_m[0] == pytest.approx(F * L**3 / (3 * ei), rel=0.05)


def test_gravity_override_and_default(default):
    upright = default.solve([30, 0, 0, 0, 0, 0])
    off = default.solve([30, 0, 0, 0, 0, 0], gravity_m_s2=(0, 0, 0))
    assert np.linalg.norm(upright.tip_m - off.tip_m) > 1e-3  # gravity matters on the default arm
    np.testing.assert_allclose(
        solve_statics(preset("default").with_gravity((0, 0, 0)), [30, 0, 0, 0, 0, 0]).tip_m, off.tip_m, atol=1e-10
    )


def test_warm_start_gives_the_same_solution(default):
    T = np.array([20.0, 0, 5, 0, 15, 0])
    cold = default.solve(T)
    near = default.solve(T + 0.5)
    warm = default.solve(T, warm_start=near)
    np.testing.assert_allclose(warm.tip_m, cold.tip_m, atol=1e-9)
    assert warm.iterations < cold.iterations
    warm2 = default.solve(T, warm_start=near.curvature)
    np.testing.assert_allclose(warm2.tip_m, cold.tip_m, atol=1e-9)


@pytest.mark.parametrize(
    "tensions, match",
    [
        ([1, 2, 3], "expected 6 tendon tensions"),
        ([1, 2, 3, 4, 5, np.nan], "finite"),
        ([1, 2, 3, 4, 5, -1], "can only pull"),
        ([1, 2, 3, 4, 5, 400], "tendon limit"),
    ],
)
def test_bad_tensions_raise(default, tensions, match):
    with pytest.raises(ValueError, match=match):
        default.solve(tensions)


def test_bad_loads_and_warm_start_raise(default):
    with pytest.raises(ValueError, match="gravity_m_s2 must be 3 finite"):
        default.solve(np.zeros(6), gravity_m_s2=(0, 9.81))
    with pytest.raises(ValueError, match="tip_force_n"):
        default.solve(np.zeros(6), tip_force_n=(np.inf, 0, 0))
    with pytest.raises(ValueError, match="warm_start"):
        default.solve(np.zeros(6), warm_start=np.zeros(3))


def test_non_convergence_raises_a_clear_error_and_the_fallback_rescues():
    """One quasi-Newton iteration cannot solve a large bend; without the Levenberg-Marquardt
    fallback that is a clear error, with it the same solution as the full solver."""
    robot = preset("default")
    T = [140, 0, 0, 0, 120, 0]
    with pytest.raises(StaticsConvergenceError, match="did not converge"):
        PCCStatics(robot, max_iter=1, fallback=False).solve(T)
    rescued = PCCStatics(robot, max_iter=1).solve(T)
    full = PCCStatics(robot).solve(T)
    assert rescued.residual_nm <= 1e-10
    np.testing.assert_allclose(rescued.tip_m, full.tip_m, atol=1e-9)
