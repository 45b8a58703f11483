"""CC kinematics: round trips, Jones-Walker closed form, Jacobian vs finite differences, projectors."""

import numpy as np
import pytest

from tdcr_twin.pcc.kinematics import (
    Kinematics,
    arc_functions,
    arc_parameters,
    config_from_arc,
    force_null_space_projector,
    right_pseudo_inverse,
    segment_transform,
    velocity_null_space_projector,
)
from tdcr_twin.robot import preset

ROBOTS = ["default", "rao2021"]


def random_configs(robot, rng, n, max_bend=2.0):
    """n seeded random configurations (K, 3): arc lengths within 5 % of nominal."""
    out = []
    for _ in range(n):
        s = np.array([seg.length_m for seg in robot.segments]) * rng.uniform(0.95, 1.05, robot.n_segments)
        theta = rng.uniform(0, max_bend, robot.n_segments)
        phi = rng.uniform(-np.pi, np.pi, robot.n_segments)
        out.append(np.column_stack([s, theta * np.cos(phi), theta * np.sin(phi)]))
    return out


def fd_jacobian(kin, L, h=1e-6):
    J = np.empty((3, L.size))
    for i in range(L.size):
        e = np.zeros(L.size)
        e[i] = h
        J[:, i] = (kin.tip(L + e) - kin.tip(L - e)) / (2 * h)
    return J


@pytest.mark.parametrize("name", ROBOTS)
def test_round_trip_config_lengths_config(name):
    robot = preset(name)
    kin = Kinematics(robot)
    rng = np.random.default_rng(1)
    for q in random_configs(robot, rng, 200):
        back = kin.config_from_lengths(kin.lengths_from_config(q))
        np.testing.assert_allclose(back, q, atol=1e-9, rtol=0)


def test_straight_arm_tip_and_lengths():
    robot = preset("default")
    kin = Kinematics(robot)
    L = kin.straight_lengths_m
    np.testing.assert_allclose(L, [0.2] * 3 + [0.4] * 3)
    np.testing.assert_allclose(kin.tip(L), [0, 0, robot.total_length_m], atol=1e-14)
    pos, rot = kin.disk_frames(L)
    assert pos.shape == (robot.n_disks + 1, 3)
    np.testing.assert_allclose(pos[:, 2], np.linspace(0, 0.4, 21), atol=1e-15)
    np.testing.assert_allclose(rot, np.broadcast_to(np.eye(3), rot.shape), atol=1e-14)


def test_jones_walker_closed_form_single_segment():
    """Three tendons at 120 deg: s = mean(l), and Jones and Walker's kappa and phi formulas."""
    robot = preset("rao2021")  # tendons at 90, -30, 210 deg, r = 10 mm
    kin = Kinematics(robot)
    d = robot.segments[0].pitch_radius_m
    rng = np.random.default_rng(2)
    for q in random_configs(robot, rng, 50, max_bend=1.5):
        L = kin.lengths_from_config(q)
        l1, l2, l3 = L[:3]
        s = (l1 + l2 + l3) / 3
        kappa = 2 * np.sqrt(l1**2 + l2**2 + l3**2 - l1 * l2 - l2 * l3 - l1 * l3) / (d * (l1 + l2 + l3))
        kap, phi, arc = arc_parameters(kin.config_from_lengths(L))
        assert arc[0] == pytest.approx(s, abs=1e-12)
        assert kap[0] == pytest.approx(kappa, rel=1e-9)
        # Tendon 1 at 90 deg is the shortest when the segment bends towards +y (phi = 90 deg).
        expected = [s * (1 - kappa * d * np.cos(a - phi[0])) for a in np.deg2rad([90, -30, 210])]
        np.testing.assert_allclose(L[:3], expected, atol=1e-12)


def test_bending_towards_a_pulled_tendon():
    """Shortening tendon 1 (at 90 deg) bends segment 1 towards +y."""
    robot = preset("default")
    kin = Kinematics(robot)
    L = kin.straight_lengths_m.copy()
    L[0] -= 0.005
    L[3:] -= 0.005 * 0  # distal tendons unchanged
    tip = kin.tip(L)
    assert tip[1] > 0.01 and abs(tip[0]) < 1e-3 * abs(tip[1]) + 5e-3


@pytest.mark.parametrize("name", ROBOTS)
def test_jacobian_matches_central_differences(name):
    robot = preset(name)
    kin = Kinematics(robot)
    rng = np.random.default_rng(3)
    worst = 0.0
    for q in random_configs(robot, rng, 150):
        L = kin.lengths_from_config(q)
        tip, J = kin.tip_and_jacobian(L)
        np.testing.assert_allclose(tip, kin.tip(L), atol=1e-15)
        Jfd = fd_jacobian(kin, L)
        worst = max(worst, np.abs(J - Jfd).max() / np.abs(J).max())
    assert worst <= 1e-6


@pytest.mark.parametrize("bend", [0.0, 1e-12, 1e-8, 1e-4, 0.05, 0.316, 0.317])
def test_jacobian_at_and_near_straight(bend):
    """No NaN at theta = 0 and no loss of accuracy around the series switch (theta^2 = 0.1)."""
    robot = preset("default")
    kin = Kinematics(robot)
    rng = np.random.default_rng(4)
    for _ in range(10):
        phi = rng.uniform(-np.pi, np.pi, 2)
        q = np.column_stack([[0.26, 0.26], bend * np.cos(phi), bend * np.sin(phi)])
        L = kin.lengths_from_config(q)
        _, J = kin.tip_and_jacobian(L)
        assert np.all(np.isfinite(J))
        h = 1e-6 if bend > 1e-3 else 1e-7
        Jfd = fd_jacobian(kin, L, h=h)
        assert np.abs(J - Jfd).max() / np.abs(J).max() <= 1e-6


def test_arc_functions_series_continuity():
    """The series branch (theta^2 < 0.1) joins the closed form smoothly, and both are right."""
    below, above = arc_functions(0.1 - 1e-13), arc_functions(0.1 + 1e-13)
    np.testing.assert_allclose(below, above, rtol=1e-13)
    for t in [1e-6, 1e-3, 0.05, 0.3, 2.0]:
        th = np.sqrt(t)
        a, b, da, db = arc_functions(t)
        assert a == pytest.approx(np.sin(th) / th, rel=1e-12)
        assert b == pytest.approx((1 - np.cos(th)) / t, rel=1e-9)
        h = 1e-5 * max(t, 0.01)  # derivatives against central differences in t
        assert da == pytest.approx((arc_functions(t + h)[0] - arc_functions(t - h)[0]) / (2 * h), rel=1e-6)
        assert db == pytest.approx((arc_functions(t + h)[1] - arc_functions(t - h)[1]) / (2 * h), rel=1e-6)
    a, b, da, db = arc_functions(0.0)
    assert (a, b, da, db) == (1.0, 0.5, -1.0 / 6.0, -1.0 / 24.0)


def test_segment_transform_is_a_rotation_and_arc():
    rng = np.random.default_rng(5)
    for _ in range(50):
        s, th, phi = 0.3, rng.uniform(0, 3), rng.uniform(-np.pi, np.pi)
        R, p = segment_transform(s, th * np.cos(phi), th * np.sin(phi))
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0)
        # Planar arc of radius s/theta in the plane at angle phi.
        rho = s / th
        expected = [rho * (1 - np.cos(th)) * np.cos(phi), rho * (1 - np.cos(th)) * np.sin(phi), rho * np.sin(th)]
        np.testing.assert_allclose(p, expected, atol=1e-14)
        # The end tangent is the rotated z axis, tilted by theta.
        assert R[2, 2] == pytest.approx(np.cos(th))


def test_arc_parameter_round_trip():
    q = config_from_arc([2.0, 4.0], [0.3, -2.0], [0.26, 0.25])
    kappa, phi, s = arc_parameters(q)
    np.testing.assert_allclose(kappa, [2.0, 4.0])
    np.testing.assert_allclose(phi, [0.3, -2.0])
    np.testing.assert_allclose(s, [0.26, 0.25])


def test_pseudo_inverse_and_projectors():
    robot = preset("default")
    kin = Kinematics(robot)
    rng = np.random.default_rng(6)
    for q in random_configs(robot, rng, 30):
        J = kin.jacobian(kin.lengths_from_config(q))
        Jp = right_pseudo_inverse(J)
        np.testing.assert_allclose(J @ Jp, np.eye(3), atol=1e-10)  # eq. 3
        np.testing.assert_allclose(Jp, np.linalg.pinv(J), atol=1e-8)
        Nv = velocity_null_space_projector(J)
        Nf = force_null_space_projector(J)
        np.testing.assert_allclose(J @ Nv, 0, atol=1e-10)  # self-motion: no tip velocity (eq. 4)
        np.testing.assert_allclose(Nv @ Nv, Nv, atol=1e-10)  # a projector
        np.testing.assert_allclose(Nf, Nv, atol=1e-8)  # eq. 5 equals eq. 4
        zeta = rng.normal(size=6)
        F = np.linalg.pinv(J.T) @ (Nf @ zeta)  # task force of a null-space tension (eq. 5)
        np.testing.assert_allclose(F, 0, atol=1e-8)
        assert np.linalg.matrix_rank(Nv, tol=1e-9) == 3


def test_bad_lengths_raise():
    kin = Kinematics(preset("default"))
    with pytest.raises(ValueError, match="expected 6 tendon lengths"):
        kin.tip(np.ones(5))
    with pytest.raises(ValueError, match="finite and > 0"):
        kin.tip([np.nan] * 6)
    with pytest.raises(ValueError, match="finite and > 0"):
        kin.jacobian(-kin.straight_lengths_m)


def test_returned_arrays_are_fresh():
    kin = Kinematics(preset("default"))
    L = kin.straight_lengths_m.copy()
    tip, J = kin.tip_and_jacobian(L)
    tip[:] = 99
    J[:] = 99
    tip2, J2 = kin.tip_and_jacobian(L)
    assert tip2[2] == pytest.approx(0.4) and np.all(np.abs(J2) < 10)


def test_tip_pose_and_config_jacobian_are_the_chain_every_caller_uses():
    """The one forward-kinematics chain: tip_pose is the last disk frame of disk_frames (an
    independent product of the segments' matrices), and config_jacobian's columns are the
    finite differences of tip_pose; its bending columns are Kinematics.bending_config_jacobian's."""
    from tdcr_twin.pcc.kinematics import config_jacobian, tip_pose

    robot = preset("default")
    kin = Kinematics(robot)
    rng = np.random.default_rng(7)
    for _ in range(5):
        L = kin.lengths_from_config(np.c_[[s.length_m for s in robot.segments], rng.normal(0, 0.6, (2, 2))])
        q = kin.config_from_lengths(L)
        pos, rot = kin.disk_frames(L)
        p, R = tip_pose(q)
        np.testing.assert_allclose(p, pos[-1], atol=1e-12)
        np.testing.assert_allclose(R, rot[-1], atol=1e-12)
        tip, J = config_jacobian(q)
        np.testing.assert_allclose(tip, p, atol=1e-15)
        h = 1e-7
        fd = np.column_stack([(tip_pose(q + h * e.reshape(q.shape))[0] - tip_pose(q - h * e.reshape(q.shape))[0]) / (2 * h)
                              for e in np.eye(q.size)])
        np.testing.assert_allclose(J, fd, atol=1e-7)
        bend = config_jacobian(q, bending_only=True)[1]
        np.testing.assert_allclose(bend, J[:, [i for i in range(q.size) if i % 3]], atol=1e-15)
        np.testing.assert_allclose(bend, kin.bending_config_jacobian(L), atol=1e-15)
