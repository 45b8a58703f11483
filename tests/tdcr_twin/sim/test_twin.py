"""The MuJoCo twin: readers, commands, equilibria against the PCC statics and beam theory,
domain randomization, loading from files, wrenches and determinism."""

from pathlib import Path

import numpy as np
import pytest

from tdcr_twin.robot import preset
from tdcr_twin.pcc.statics import PCCStatics
from tdcr_twin.sim.twin import RandomizationRanges, Twin, TwinStructureError

MODELS = Path(__file__).resolve().parents[3] / "models"
PRESETS = ["default", "rao2021"]
FIXED = dict(damping_scale=(1.0, 1.0), stiffness_scale=(1.0, 1.0), disk_mass_scale=(1.0, 1.0))


def weightless(name):
    return preset(name).with_gravity((0.0, 0.0, 0.0))


def one_tendon(n, i, tension):
    T = np.zeros(n)
    T[i] = tension
    return T


def settled_tip(twin, tensions):
    """Command ``tensions``, settle, and return the tip (3,) [m]; fails if it did not settle."""
    twin.set_tensions(tensions)
    result = twin.settle()
    assert result.converged, result
    return twin.tip_position()


def straight(robot):
    return np.array([0.0, 0.0, robot.total_length_m])


# --- readers -------------------------------------------------------------------------------
@pytest.mark.parametrize("name", PRESETS)
def test_readers_have_the_documented_shapes_and_return_copies(name):
    robot = preset(name)
    twin = Twin(robot)
    twin.set_tensions(one_tendon(6, 3, 0.2 * robot.tendons.working_limit_n))
    twin.step(20)
    readers = {
        "tip_position": (3,),
        "disk_positions": (robot.n_disks + 1, 3),
        "disk_rotations": (robot.n_disks + 1, 3, 3),
        "tendon_lengths": (6,),
        "tendon_tensions": (6,),
    }
    for reader, shape in readers.items():
        first = getattr(twin, reader)()
        assert first.shape == shape, reader
        kept = first.copy()
        first[...] = np.nan
        np.testing.assert_array_equal(getattr(twin, reader)(), kept, err_msg=reader)
    np.testing.assert_array_equal(twin.disk_positions()[0], 0.0)  # the base disk is fixed at the origin
    np.testing.assert_array_equal(twin.disk_positions()[-1], twin.tip_position())
    assert np.linalg.norm(twin.tip_position()[:2]) > 0.05 * robot.total_length_m  # it did bend


def test_tendon_tensions_read_back_the_command_after_a_step():
    robot = preset("default")
    twin = Twin(robot)
    T = np.array([0.0, 3.5, 12.0, 0.25, 147.0, 40.0])
    twin.set_tensions(T)
    twin.step()
    np.testing.assert_array_equal(twin.tendon_tensions(), T)
    np.testing.assert_array_equal(twin.physics.named.data.sensordata[[f"tendon_{i}_tension" for i in range(1, 7)]], T)


@pytest.mark.parametrize("name", PRESETS)
def test_home_keyframe_is_the_straight_arm(name):
    robot = preset(name)
    twin = Twin(robot)
    twin.set_tensions(np.full(6, 5.0))
    twin.step(30)
    twin.reset()
    L = robot.total_length_m
    np.testing.assert_allclose(twin.tip_position(), straight(robot), atol=1e-15)
    disks = twin.disk_positions()
    np.testing.assert_allclose(disks[:, :2], 0.0, atol=1e-15)
    np.testing.assert_allclose(disks[:, 2], np.concatenate([[0.0], np.cumsum(robot.subsegment_lengths_m)]), atol=1e-14)
    np.testing.assert_allclose(twin.tendon_lengths(), [L / 2] * 3 + [L] * 3, atol=1e-14)
    np.testing.assert_array_equal(twin.tendon_tensions(), 0.0)
    assert twin.time_s == 0.0


def test_default_straight_tendon_lengths_are_the_segment_lengths():
    np.testing.assert_allclose(Twin(preset("default")).tendon_lengths(), [0.2] * 3 + [0.4] * 3, atol=1e-14)


# --- commands ----------------------------------------------------------------------------------
@pytest.mark.parametrize("tensions, message", [
    ([np.nan, 0, 0, 0, 0, 0], "finite"),
    ([1.0, 2.0, 3.0, 4.0, 5.0], r"expected 6 tendon tensions, got shape \(5,\)"),
    ([[1.0] * 6], r"expected 6 tendon tensions, got shape \(1, 6\)"),
    (1.0, r"got shape \(\)"),
    ([0, -0.1, 0, 0, 0, 0], "outside the working range"),
    ([0, 0, 0, 0, 0, 147.001], r"outside the working range \[0, 147\] N"),
])
def test_set_tensions_rejects_bad_commands_and_keeps_the_last_good_one(tensions, message):
    twin = Twin(preset("default"))
    good = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    twin.set_tensions(good)
    with pytest.raises(ValueError, match=message):
        twin.set_tensions(tensions)
    twin.step()
    np.testing.assert_array_equal(twin.tendon_tensions(), good)


def test_set_tensions_accepts_the_whole_working_range():
    twin = Twin(preset("rao2021"))
    for T in (np.zeros(6), np.full(6, 20.0), [0, 20, 0, 7.5, 0, 1e-9]):
        twin.set_tensions(T)
        twin.step()
        np.testing.assert_array_equal(twin.tendon_tensions(), T)


# --- equilibria -----------------------------------------------------------------------------------
@pytest.mark.parametrize("name", PRESETS)
def test_a_weightless_arm_without_tension_stays_straight(name):
    robot = weightless(name)
    twin = Twin(robot)
    np.testing.assert_allclose(settled_tip(twin, np.zeros(6)), straight(robot), atol=1e-12)
    assert twin.time_s > 0


def test_settle_reports_time_steps_and_non_convergence():
    twin = Twin(weightless("default"))
    twin.set_tensions(one_tendon(6, 0, 30.0))
    short = twin.settle(max_time_s=0.1, chunk=5)
    assert not short.converged and short.max_speed > 1e-3
    assert short.steps * twin.timestep_s == pytest.approx(short.time_s) and short.time_s >= 0.1
    done = twin.settle()
    assert done.converged and done.max_speed < 1e-6
    assert done.steps * twin.timestep_s == pytest.approx(done.time_s)
    assert twin.time_s == pytest.approx(short.time_s + done.time_s)


# One tendon pulled on a weightless arm: a moderate bend (about 0.35 rad per segment).
BENDS = [("default", i, 12.0) for i in range(6)] + [("rao2021", i, 1.5) for i in (0, 4)]


@pytest.fixture(scope="module")
def pcc():
    return {name: PCCStatics(weightless(name)) for name in PRESETS}


@pytest.mark.parametrize("name, tendon, tension", BENDS)
def test_one_tendon_bends_the_arm_towards_its_hole_like_the_pcc_model(pcc, name, tendon, tension):
    robot = weightless(name)
    twin = Twin(robot)
    T = one_tendon(6, tendon, tension)
    tip = settled_tip(twin, T)
    a = robot.tendon_angles_rad[tendon]
    towards, across = tip[:2] @ [np.cos(a), np.sin(a)], tip[:2] @ [-np.sin(a), np.cos(a)]
    L = robot.total_length_m
    assert towards > 0.1 * L
    # In the bending plane up to the chain's small oblique-bend drift (first order in l/m:
    # each joint location is an x-then-y hinge pair; about 1 mrad for m = 2).
    assert abs(across) < 2e-3 * towards
    ref = pcc[name].solve(T)
    assert np.linalg.norm(tip - ref.tip_m) < 0.02 * L
    np.testing.assert_allclose(twin.tendon_lengths(), ref.tendon_lengths_m, atol=3e-4)
    np.testing.assert_allclose(twin.tendon_tensions(), T)
    # the pulled tendon got shorter, the opposite ones of its segment longer
    straight_lengths = np.repeat(robot.total_length_m / 2 * np.arange(1, 3), 3)
    assert twin.tendon_lengths()[tendon] < straight_lengths[tendon] - 1e-3


def test_default_tendon_1_bends_towards_plus_y():
    tip = settled_tip(Twin(weightless("default")), one_tendon(6, 0, 12.0))
    assert tip[1] > 0.05 and abs(tip[0]) < 1e-12


@pytest.mark.parametrize("left, right", [(1, 2), (3, 4)])
def test_mirror_tendons_give_mirror_shapes(left, right):
    """Default tendons 2/3 (210/330 deg) and 4/5 (30/150 deg) are mirror images about the yz plane."""
    robot = weightless("default")
    a = settled_tip(Twin(robot), one_tendon(6, left, 15.0))
    b = settled_tip(Twin(robot), one_tendon(6, right, 15.0))
    assert abs(a[0]) > 0.05
    np.testing.assert_allclose(a, b * [-1, 1, 1], atol=1e-9)


@pytest.mark.parametrize("tensions", [one_tendon(6, 0, 20.0), one_tendon(6, 4, 20.0), [30, 0, 5, 0, 18, 0]])
def test_released_arm_returns_straight_under_gravity(tensions):
    robot = preset("default")
    assert robot.gravity_m_s2 == (0.0, 0.0, -9.81)
    twin = Twin(robot)
    bent = settled_tip(twin, tensions)
    assert np.linalg.norm(bent - straight(robot)) > 0.1
    np.testing.assert_allclose(settled_tip(twin, np.zeros(6)), straight(robot), atol=1e-5)


# --- domain randomization ---------------------------------------------------------------------
def assert_same_parameters(a: dict, b: dict):
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def draw(twin, seed, ranges=RandomizationRanges()):
    return twin.randomize(np.random.default_rng(seed), ranges)


@pytest.fixture(scope="module")
def rao_twins():
    return Twin(preset("rao2021")), Twin(preset("rao2021"))


def test_same_seed_gives_the_same_draw_and_parameters(rao_twins):
    a, b = rao_twins
    da, db = draw(a, 7), draw(b, 7)
    assert da.keys() == db.keys()
    for k in da:
        np.testing.assert_array_equal(da[k], db[k])
    assert_same_parameters(a.parameters(), b.parameters())


def test_different_seeds_give_different_parameters(rao_twins):
    a, b = rao_twins
    da, db = draw(a, 1), draw(b, 2)
    for k in da:
        assert np.all(da[k] != db[k]), k
    pa, pb = a.parameters(), b.parameters()
    for k in pa:
        assert not np.array_equal(pa[k], pb[k]), k


def test_draws_lie_in_their_ranges_and_are_applied(rao_twins):
    twin = rao_twins[0]
    twin.nominal()
    nom = twin.parameters()
    ranges = RandomizationRanges(damping_scale=(0.2, 0.3), tendon_friction_n=(1.0, 1.5),
                                 stiffness_scale=(1.4, 1.5), disk_mass_scale=(0.5, 0.6))
    for seed in range(20):
        d = draw(twin, seed, ranges)
        for k, (lo, hi) in vars(ranges).items():
            assert np.all((lo <= d[k]) & (d[k] <= hi)), (k, d[k])
        assert d["tendon_friction_n"].shape == (6,) and len(set(d["tendon_friction_n"])) == 6
        p = twin.parameters()
        np.testing.assert_allclose(p["dof_damping"], nom["dof_damping"] * d["damping_scale"], rtol=1e-15)
        np.testing.assert_allclose(p["jnt_stiffness"], nom["jnt_stiffness"] * d["stiffness_scale"], rtol=1e-15)
        np.testing.assert_allclose(p["disk_mass"], nom["disk_mass"] * d["disk_mass_scale"], rtol=1e-15)
        np.testing.assert_array_equal(p["tendon_frictionloss"], d["tendon_friction_n"])


def test_randomize_starts_from_nominal_every_time(rao_twins):
    a, b = rao_twins
    draw(a, 11)
    draw(a, 12)
    b.nominal()
    draw(b, 12)
    assert_same_parameters(a.parameters(), b.parameters())  # no compounding of the scales


def test_nominal_restores_the_model_exactly():
    robot = preset("default")
    fresh, twin = Twin(robot), Twin(robot)
    before = twin.parameters()
    inertia = twin.physics.model.body_inertia.copy()
    draw(twin, 5)
    assert not np.array_equal(twin.parameters()["jnt_stiffness"], before["jnt_stiffness"])
    twin.nominal()
    assert_same_parameters(twin.parameters(), before)
    np.testing.assert_array_equal(twin.physics.model.body_inertia, inertia)
    for t in (fresh, twin):
        t.set_tensions([20, 0, 0, 0, 9, 0])
        t.step(50)
    np.testing.assert_array_equal(twin.disk_positions(), fresh.disk_positions())


def test_randomized_tendon_friction_changes_the_motion():
    """A friction loss of 2 N on a 5 N pull slows the first 0.2 s of the bend.

    (Only the transient: MuJoCo's friction loss is a soft constraint that lets the arm creep
    to the frictionless equilibrium, so the settled tip does not show it.)"""
    robot = weightless("default")
    free, rough = Twin(robot), Twin(robot)
    d = draw(rough, 0, RandomizationRanges(tendon_friction_n=(2.0, 2.0), **FIXED))
    np.testing.assert_array_equal(d["tendon_friction_n"], 2.0)
    for t in (free, rough):
        t.set_tensions(one_tendon(6, 0, 5.0))
        t.step(int(round(0.2 / t.timestep_s)))
    assert free.tip_position()[1] - rough.tip_position()[1] > 5e-3
    rough.nominal()  # and without it the two move alike again
    free.reset()
    rough.reset()
    for t in (free, rough):
        t.set_tensions(one_tendon(6, 0, 5.0))
        t.step(20)
    np.testing.assert_array_equal(free.tip_position(), rough.tip_position())


@pytest.mark.parametrize("kwargs, message", [
    ({"damping_scale": (2.0, 1.0)}, "damping_scale must be a .* low <= high"),
    ({"stiffness_scale": (-0.1, 1.0)}, "stiffness_scale must be positive"),
    ({"disk_mass_scale": (0.0, 1.0)}, "disk_mass_scale must be positive"),
    ({"tendon_friction_n": (-1.0, 1.0)}, "tendon_friction_n must be positive"),
    ({"tendon_friction_n": (0.0, np.nan)}, "tendon_friction_n must be a"),
])
def test_bad_randomization_ranges_raise(kwargs, message):
    with pytest.raises(ValueError, match=message):
        RandomizationRanges(**kwargs)


def test_ranges_from_dict():
    assert RandomizationRanges.from_dict({"damping_scale": [0.7, 1.3]}) == RandomizationRanges(damping_scale=(0.7, 1.3))
    with pytest.raises(ValueError, match=r"unknown randomization key\(s\) \['damping'\]; allowed: .*damping_scale"):
        RandomizationRanges.from_dict({"damping": [0.7, 1.3]})
    with pytest.raises(ValueError, match="low <= high"):
        RandomizationRanges.from_dict({"stiffness_scale": [1.2, 0.8]})


def test_randomize_needs_a_generator(rao_twins):
    with pytest.raises(TypeError, match="numpy.random.Generator"):
        rao_twins[0].randomize(np.random.RandomState(0))


# --- loading from files ------------------------------------------------------------------------------
@pytest.mark.parametrize("path", ["tdcr.xml", "scene.xml"])
def test_twin_from_the_checked_in_file_matches_the_preset(path):
    from_file, from_robot = Twin(MODELS / path), Twin(preset("default"))
    assert from_file.robot is None and from_file.n_tendons == 6
    assert from_file.disk_names == from_robot.disk_names
    T = [25.0, 0.0, 0.0, 0.0, 0.0, 10.0]
    np.testing.assert_array_equal(settled_tip(from_file, T), settled_tip(from_robot, T))


ONE_BODY = """<mujoco><worldbody><body name="box"><joint type="hinge"/>
<geom type="box" size="0.1 0.1 0.1"/></body></worldbody></mujoco>"""


def test_a_model_without_the_arm_structure_is_refused(tmp_path):
    path = tmp_path / "box.xml"
    path.write_text(ONE_BODY)
    with pytest.raises(TwinStructureError) as err:
        Twin(path)
    msg = str(err.value)
    for missing in ("spatial tendons tendon_1", "site tip", "body base", "disk bodies disk_s1_01"):
        assert missing in msg


def test_a_model_missing_only_its_motors_names_them(tmp_path):
    xml = (MODELS / "tdcr.xml").read_text()
    path = tmp_path / "no_motor.xml"
    path.write_text(xml.replace('name="tendon_5_motor"', 'name="other"').replace("tendon_5_motor", "other"))
    with pytest.raises(TwinStructureError, match=r"missing: actuator tendon_5_motor$"):
        Twin(path)


def test_unreadable_and_missing_files(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(TwinStructureError, match="could not load"):
        Twin(bad)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        Twin(tmp_path / "nowhere.xml")


# --- wrenches ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("direction", [(1, 0, 0), (0, 1, 0), (-0.6, 0.8, 0)])
def test_a_small_tip_force_gives_the_cantilever_deflection(direction):
    robot = weightless("default")
    twin = Twin(robot)
    F, L, ei = 0.01, robot.total_length_m, robot.backbone.bending_stiffness_nm2
    u = np.asarray(direction, dtype=float)
    twin.set_wrench("disk_s2_10", force_n=F * u)
    tip = settled_tip(twin, np.zeros(6))
    along = tip[:2] @ u[:2]
    assert along == pytest.approx(F * L**3 / (3 * ei), rel=0.01)
    assert abs(tip[:2] @ [-u[1], u[0]]) < 1e-9
    twin.set_wrench("disk_s2_10")  # zero force removes it: back to straight
    np.testing.assert_allclose(settled_tip(twin, np.zeros(6)), straight(robot), atol=1e-6)


@pytest.mark.parametrize("body, at", [("disk_s2_10", 1.0), ("disk_s1_10", 0.5), ("disk_s1_05", 0.25)])
def test_a_small_force_along_the_arm_gives_the_beam_deflection(body, at):
    """A force F at arc length a deflects the tip by F a^2 (3 L - a) / (6 E I)."""
    robot = weightless("default")
    twin = Twin(robot)
    F, L, ei = 0.02, robot.total_length_m, robot.backbone.bending_stiffness_nm2
    a = at * L
    twin.set_wrench(body, force_n=(0.0, -F, 0.0))
    tip = settled_tip(twin, np.zeros(6))
    assert -tip[1] == pytest.approx(F * a**2 * (3 * L - a) / (6 * ei), rel=0.01)


def test_a_small_tip_moment_gives_the_beam_deflection():
    """A moment M about +y at the tip bends it towards +x by M L^2 / (2 E I)."""
    robot = weightless("default")
    twin = Twin(robot)
    M, L, ei = 0.005, robot.total_length_m, robot.backbone.bending_stiffness_nm2
    twin.set_wrench("disk_s2_10", torque_nm=(0.0, M, 0.0))
    tip = settled_tip(twin, np.zeros(6))
    assert tip[0] == pytest.approx(M * L**2 / (2 * ei), rel=0.01)
    assert abs(tip[1]) < 1e-12


def test_reset_removes_wrenches():
    robot = weightless("default")
    twin = Twin(robot)
    twin.set_wrench("disk_s1_10", force_n=(0.05, 0, 0))
    twin.step(50)
    assert twin.tip_position()[0] > 1e-3
    twin.reset()
    twin.step(50)
    np.testing.assert_allclose(twin.tip_position(), straight(robot), atol=1e-12)


def test_set_wrench_rejects_unknown_bodies_and_bad_vectors():
    twin = Twin(preset("default"))
    with pytest.raises(ValueError, match="no body named 'disk_s3_01'"):
        twin.set_wrench("disk_s3_01", force_n=(1, 0, 0))
    with pytest.raises(ValueError, match="3 finite numbers"):
        twin.set_wrench("disk_s2_10", force_n=(1, 0))
    with pytest.raises(ValueError, match="3 finite numbers"):
        twin.set_wrench("disk_s2_10", torque_nm=(0, np.inf, 0))


# --- determinism ---------------------------------------------------------------------------------------------
def test_two_twins_with_the_same_commands_are_bit_identical():
    robot = preset("default")
    rng = np.random.default_rng(42)
    commands = rng.uniform(0, 0.3 * robot.tendons.working_limit_n, size=(15, 6))
    trajectories = []
    for _ in range(2):
        twin = Twin(robot)
        twin.randomize(np.random.default_rng(3))
        twin.set_wrench("disk_s2_05", force_n=(0.02, -0.01, 0.0))
        tips = []
        for T in commands:
            twin.set_tensions(T)
            for _ in range(4):
                twin.step(5)
                tips.append(twin.tip_position())
        trajectories.append(np.array(tips))
    assert np.ptp(trajectories[0], axis=0)[:2].min() > 1e-2  # it did move
    np.testing.assert_array_equal(trajectories[0], trajectories[1])


def test_randomize_and_nominal_keep_the_current_state():
    """Changing parameters mid-episode must not teleport the arm back to straight."""
    twin = Twin(preset("default"))
    twin.set_tensions([20, 0, 0, 0, 0, 0])
    twin.step(40)
    tip, t = twin.tip_position(), twin.time_s
    twin.randomize(np.random.default_rng(3))
    np.testing.assert_array_equal(twin.tip_position(), tip)
    assert twin.time_s == t
    twin.nominal()
    np.testing.assert_array_equal(twin.tip_position(), tip)
    np.testing.assert_array_equal(twin.tendon_tensions(), [20, 0, 0, 0, 0, 0])


@pytest.mark.parametrize("kwargs, message", [
    ({"chunk": 0}, "chunk must be an integer >= 1"),
    ({"tol_m_s": 0.0}, "tol_m_s must be a finite number > 0"),
    ({"tol_m_s": float("nan")}, "tol_m_s must be a finite number > 0"),
    ({"max_time_s": float("inf")}, "max_time_s must be a finite number > 0"),
])
def test_settle_rejects_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Twin(preset("rao2021")).settle(**kwargs)


def test_a_wrench_on_the_fixed_base_is_refused():
    with pytest.raises(ValueError, match="fixed to the world"):
        Twin(preset("rao2021")).set_wrench("base", force_n=(1, 0, 0))


# --- series-spring (servo) actuation ---------------------------------------------------------
def test_series_springs_give_hookes_law_tension_and_the_tension_driven_shape():
    """T = k (L - L_rest) at rest, a slack tendon pulls nothing, and the settled shape is the
    one the tension-driven twin reaches with the same tensions (an independent path)."""
    k = 3000.0
    twin = Twin(preset("default"))
    twin.use_series_actuators(k, 5.0)
    L0 = twin.tendon_lengths()
    assert np.allclose(twin.tendon_tensions(), 0.0)
    rest = L0 - np.array([0.006, 0.001, 0.001, 0.0, 0.0, 0.002])
    rest[3] += 0.003  # tendon 4 slack: its rest length beyond the straight length
    twin.set_rest_lengths(rest)
    assert twin.settle(tol_m_s=1e-7).converged
    T, L = twin.tendon_tensions(), twin.tendon_lengths()
    taut = L > rest
    assert not taut[3] and T[3] == 0.0
    assert np.allclose(T[taut], k * (L - rest)[taut], rtol=1e-6, atol=1e-6)
    assert T[0] > 5.0
    ref = Twin(preset("default"))
    tip = settled_tip(ref, T)
    assert np.linalg.norm(tip - twin.tip_position()) < 1e-4


def test_series_twin_refuses_tension_commands_and_bad_rest_lengths():
    twin = Twin(preset("default"))
    with pytest.raises(RuntimeError, match="use_series_actuators"):
        twin.set_rest_lengths(np.full(6, 0.3))
    with pytest.raises(ValueError, match="stiffness"):
        twin.use_series_actuators(-1.0)
    twin.use_series_actuators(2000.0)
    with pytest.raises(RuntimeError, match="set_rest_lengths"):
        twin.set_tensions(np.zeros(6))
    for bad in (np.full(5, 0.3), np.array([0.3, 0.3, np.nan, 0.3, 0.3, 0.3]), np.full(6, -0.1)):
        with pytest.raises(ValueError, match="rest lengths"):
            twin.set_rest_lengths(bad)


def test_a_viewer_twin_shown_another_twins_pose_has_its_frames_and_tendon_lengths():
    robot = preset("default")
    moving, viewer = Twin(robot), Twin(robot)
    moving.set_tensions(one_tendon(6, 0, 3.0))
    moving.step(200)
    q = moving.qpos
    q[0] += 1.0  # a copy: changing it leaves the twin alone
    assert moving.qpos[0] != q[0]
    viewer.show_pose(moving.qpos)
    assert np.linalg.norm(viewer.tip_position() - Twin(robot).tip_position()) > 1e-3  # it did move
    np.testing.assert_array_equal(viewer.tip_position(), moving.tip_position())
    np.testing.assert_array_equal(viewer.disk_positions(), moving.disk_positions())
    np.testing.assert_array_equal(viewer.tendon_lengths(), moving.tendon_lengths())
    assert viewer.time_s == 0.0  # shown, not stepped
    for bad in (moving.qpos[:-1], np.full_like(moving.qpos, np.nan)):
        with pytest.raises(ValueError, match="qpos must be"):
            viewer.show_pose(bad)
