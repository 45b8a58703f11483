"""The MJCF generator: checked-in files, naming, structure against the robot description,
a warning-free random rollout, camera framing and option validation."""

import functools
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest

from tdcr_twin.sim.model import ModelOptions, build_mjcf, disk_name, main, model_xml, scene_xml, tendon_name
from tdcr_twin.robot import preset
from tdcr_twin.pcc.statics import PCCStatics

MODELS = Path(__file__).resolve().parents[3] / "models"
PRESETS = ["default", "rao2021"]
IMAGE_W, IMAGE_H = 640, 480


@functools.lru_cache(maxsize=None)
def compiled(name: str, m: int = 2, torsion: bool = False, layout: str = "chord") -> mujoco.MjModel:
    """The generated model of preset ``name``, compiled (cached: models are read-only here)."""
    return mujoco.MjModel.from_xml_string(
        model_xml(preset(name), ModelOptions(links_per_subsegment=m, torsion=torsion, joint_layout=layout)))


def names(model, objtype, n) -> list[str]:
    return [mujoco.mj_id2name(model, objtype, i) for i in range(n)]


def body_names(model) -> list[str]:
    return names(model, mujoco.mjtObj.mjOBJ_BODY, model.nbody)


def disk_names(robot) -> list[str]:
    return [disk_name(k, j) for k, s in enumerate(robot.segments, start=1) for j in range(1, s.n_disks + 1)]


def home_data(model) -> mujoco.MjData:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home"))
    mujoco.mj_forward(model, data)
    return data


# --- checked-in files ---------------------------------------------------------------------
def test_generator_reproduces_the_checked_in_model_byte_for_byte():
    assert model_xml(preset("default")) == (MODELS / "tdcr.xml").read_text(encoding="utf-8")


def test_checked_in_scene_is_the_generated_scene():
    assert (MODELS / "scene.xml").read_text(encoding="utf-8") == scene_xml("tdcr.xml", preset("default").total_length_m)


def test_main_writes_the_checked_in_files(tmp_path, capsys):
    assert main(["--out", str(tmp_path)]) == 0
    for f in ("tdcr.xml", "scene.xml"):
        assert (tmp_path / f).read_bytes() == (MODELS / f).read_bytes(), f


def test_scene_loads_from_its_path_and_has_the_rig_cameras():
    model = mujoco.MjModel.from_xml_path(str(MODELS / "scene.xml"))
    cams = names(model, mujoco.mjtObj.mjOBJ_CAMERA, model.ncam)
    assert {"cam_xz", "cam_yz"} <= set(cams)
    assert "disk_s2_10" in body_names(model)  # the include resolved: the arm is in the scene


# --- names ----------------------------------------------------------------------------------
def has_own_name(element: ET.Element) -> bool:
    """mjcf writes an element created without a name as name="//unnamed_geom_0"."""
    name = element.get("name", "")
    return bool(name) and not name.startswith("//unnamed_")


def unnamed_elements(root: ET.Element) -> list[str]:
    """Elements that code may touch (bodies, joints, geoms, sites of the world tree, spatial
    tendons, motors, sensors, keyframes) that carry no name of their own."""
    world = root.find("worldbody")
    found = [e for tag in ("body", "joint", "geom", "site") for e in world.iter(tag)]
    found += root.findall("tendon/spatial") + root.findall("actuator/motor") + list(root.find("sensor"))
    found += root.findall("keyframe/key")
    return [f"<{e.tag} {e.attrib}>" for e in found if not has_own_name(e)]


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("torsion", [False, True])
def test_every_element_is_named(name, torsion):
    root = ET.fromstring(model_xml(preset(name), ModelOptions(torsion=torsion)))
    assert len(list(root.find("worldbody").iter("geom"))) > 40  # the search does see the chain
    assert unnamed_elements(root) == []


def test_the_unnamed_element_check_catches_a_missing_name():
    root = ET.fromstring(model_xml(preset("default")))
    del next(root.find("worldbody").iter("joint")).attrib["name"]
    del root.find("sensor")[0].attrib["name"]
    assert len(unnamed_elements(root)) == 2
    arm = build_mjcf(preset("default"))
    arm.find("body", "disk_s1_03").add("site", pos=[0, 0, 0.001])
    found = unnamed_elements(ET.fromstring(arm.to_xml_string()))
    assert len(found) == 1 and found[0].startswith("<site {'name': '//unnamed_site_"), found


@pytest.mark.parametrize("name", PRESETS)
def test_naming_scheme(name):
    robot, model = preset(name), compiled(name)
    assert set(disk_names(robot)) <= set(body_names(model))
    assert "disk_s1_07" in body_names(model) and "base" in body_names(model)
    assert names(model, mujoco.mjtObj.mjOBJ_TENDON, model.ntendon) == [tendon_name(i) for i in range(1, 7)]
    assert names(model, mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu) == [f"tendon_{i}_motor" for i in range(1, 7)]
    sites = names(model, mujoco.mjtObj.mjOBJ_SITE, model.nsite)
    assert {"tip", "base_hole_4", "disk_s1_07_hole_4", "disk_s2_10_hole_4", "disk_s1_10_hole_1"} <= set(sites)
    assert "disk_s2_01_hole_1" not in sites  # tendon 1 ends at the end of segment 1
    assert names(model, mujoco.mjtObj.mjOBJ_KEY, model.nkey) == ["home"]
    sensors = names(model, mujoco.mjtObj.mjOBJ_SENSOR, model.nsensor)
    assert sensors == (["tip_pos"] + [f"tendon_{i}_length" for i in range(1, 7)]
                       + [f"tendon_{i}_tension" for i in range(1, 7)])


# --- structure --------------------------------------------------------------------------------
@pytest.mark.parametrize("name", PRESETS)
def test_one_disk_body_per_disk_and_the_tip_on_the_last(name):
    robot, model = preset(name), compiled(name)
    disks = [b for b in body_names(model) if b.startswith("disk_s")]
    assert disks == disk_names(robot)  # base to tip, no extra, none missing
    assert len(disks) == robot.n_disks
    tip = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tip")
    assert body_names(model)[model.site_bodyid[tip]] == disks[-1]


@pytest.mark.parametrize("name", PRESETS)
def test_each_tendon_runs_through_the_base_and_every_disk_up_to_its_end(name):
    robot, model = preset(name), compiled(name)
    bodies = body_names(model)
    expected_ends = [10, 10, 10, 20, 20, 20]
    assert list(robot.tendon_end_disk) == expected_ends
    for i in range(robot.n_tendons):
        adr, num = model.tendon_adr[i], model.tendon_num[i]
        assert num == 1 + expected_ends[i]  # base hole + one hole per disk
        assert np.all(model.wrap_type[adr:adr + num] == mujoco.mjtWrap.mjWRAP_SITE)
        sites = model.wrap_objid[adr:adr + num]
        assert [bodies[b] for b in model.site_bodyid[sites]] == ["base"] + disk_names(robot)[:expected_ends[i]]
        np.testing.assert_allclose(model.site_pos[sites], np.tile(robot.tendon_holes_m[i], (num, 1)), atol=1e-15)


@pytest.mark.parametrize("name", PRESETS)
def test_motors_pull_their_tendon_within_the_working_range(name):
    robot, model = preset(name), compiled(name)
    for i in range(robot.n_tendons):
        assert model.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_TENDON
        assert model.actuator_trnid[i, 0] == mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, tendon_name(i + 1))
        assert model.actuator_gear[i, 0] == -1.0
        assert model.actuator_ctrllimited[i]
        np.testing.assert_array_equal(model.actuator_ctrlrange[i], [0.0, robot.tendons.working_limit_n])


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("m", [1, 2, 3])
def test_joint_stiffness_is_ei_over_the_piece_length(name, m):
    robot, model = preset(name), compiled(name, m)
    ei = robot.backbone.bending_stiffness_nm2
    assert model.njnt == 2 * m * robot.n_disks
    assert np.all(model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
    l_per_joint = np.repeat(robot.subsegment_lengths_m / m, 2 * m)
    np.testing.assert_allclose(model.jnt_stiffness, ei / l_per_joint, rtol=1e-11)
    np.testing.assert_allclose(model.dof_damping, ModelOptions().damping_time_s * ei / l_per_joint, rtol=1e-11)
    # Hinge order alternates from one joint location to the next: x, y, then y, x, ...
    pairs = [[[1, 0, 0], [0, 1, 0]], [[0, 1, 0], [1, 0, 0]]]
    expected = np.concatenate([pairs[k % 2] for k in range(m * robot.n_disks)])
    np.testing.assert_array_equal(model.jnt_axis, expected)


def test_joint_offsets_of_both_layouts():
    from tdcr_twin.sim.model import joint_offsets

    assert joint_offsets(0.06, 1, "chord") == joint_offsets(0.06, 1, "midpoint") == [0.03]
    np.testing.assert_allclose(joint_offsets(0.06, 2, "midpoint"), [0.015, 0.045])
    np.testing.assert_allclose(joint_offsets(0.06, 2, "chord"), [0.01, 0.05])  # l/6, 5l/6
    np.testing.assert_allclose(joint_offsets(0.08, 3, "chord"), [0.01, 0.04, 0.07])  # l/8, then 3l/8 apart
    # The chord layout's polygon (each joint turning theta/m) has the arc's chord to 2nd order.
    for m in (2, 3, 5):
        s = np.array(joint_offsets(1.0, m, "chord"))
        theta = 1e-2
        pieces = np.diff(np.concatenate([[0.0], s, [1.0]]))
        angles = -theta / 2 + np.arange(m + 1) * theta / m
        chord = np.sum(pieces * np.cos(angles))
        assert chord == pytest.approx(2 * np.sin(theta / 2) / theta, abs=theta**4)


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("m", [1, 3])
@pytest.mark.parametrize("layout", ["chord", "midpoint"])
def test_joints_sit_where_the_layout_puts_them_and_disks_at_their_arc_position(name, m, layout):
    from tdcr_twin.sim.model import joint_offsets

    robot, model = preset(name), compiled(name, m, layout=layout)
    data = home_data(model)
    l = robot.subsegment_lengths_m
    starts = np.concatenate([[0.0], np.cumsum(l)[:-1]])
    expected = np.concatenate([s0 + np.array(joint_offsets(li, m, layout)) for s0, li in zip(starts, l)])
    if layout == "midpoint":
        np.testing.assert_allclose(expected, (starts[:, None] + (np.arange(1, m + 1) - 0.5)[None, :]
                                              * (l / m)[:, None]).ravel())
    joint_z = data.xanchor[::2, 2]  # the x and y hinges of a location share their anchor
    np.testing.assert_allclose(joint_z, expected, atol=1e-12)
    np.testing.assert_allclose(data.xanchor[:, :2], 0.0, atol=1e-15)
    disks = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, d) for d in disk_names(robot)]
    np.testing.assert_allclose(data.xpos[disks, 2], np.cumsum(l), atol=1e-12)


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("m", [1, 2, 3])
def test_mass_is_the_disks_plus_the_rod(name, m):
    """The generator puts the base disk (a full disk mass) and the rod piece from the base to
    the first joint (s_1 long, given mass 0) on the static base body. So the moving mass is
    n_disks disks plus the rod from the first joint to the tip, and the whole rod (moving
    pieces + the rigid piece in the base) is linear mass x length."""
    from tdcr_twin.sim.model import joint_offsets

    robot, model = preset(name), compiled(name, m)
    md, lin, L = robot.disk.mass_kg, robot.backbone.linear_mass_kg_m, robot.total_length_m
    in_base = joint_offsets(robot.subsegment_lengths_m[0], m, "chord")[0]
    moving = model.body_weldid != 0  # bodies not welded to the world
    assert body_names(model)[1] == "base" and not moving[1]
    assert model.body_mass[1] == pytest.approx(md, rel=1e-12)
    assert model.body_mass[moving].sum() == pytest.approx(robot.n_disks * md + lin * (L - in_base), rel=1e-11)
    assert mujoco.mj_getTotalmass(model) == pytest.approx((robot.n_disks + 1) * md + lin * (L - in_base), rel=1e-11)
    rods = [g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE]
    rod_len = 2 * model.geom_size[rods, 1]
    assert rod_len.sum() == pytest.approx(L, rel=1e-11)  # rod geoms cover the whole backbone
    assert rod_len[0] == pytest.approx(in_base) and model.geom_bodyid[rods[0]] == 1


@pytest.mark.parametrize("name", PRESETS)
def test_rod_pieces_tile_the_straight_backbone(name):
    model = compiled(name)
    data = home_data(model)
    rods = [g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE]
    mid, half = data.geom_xpos[rods, 2], model.geom_size[rods, 1]
    lo, hi = np.sort(mid - half), np.sort(mid + half)
    assert lo[0] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(lo[1:], hi[:-1], atol=1e-12)  # no gap, no overlap
    assert hi[-1] == pytest.approx(preset(name).total_length_m, abs=1e-12)


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("m", [1, 2])
def test_torsion_adds_a_third_hinge_of_stiffness_gj_over_the_piece_length(name, m):
    robot, model = preset(name), compiled(name, m, torsion=True)
    ei, gj = robot.backbone.bending_stiffness_nm2, robot.backbone.torsional_stiffness_nm2
    assert model.njnt == 3 * m * robot.n_disks
    triples = [np.eye(3), np.eye(3)[[1, 0, 2]]]  # bending hinges alternate x, y / y, x; twist last
    np.testing.assert_array_equal(model.jnt_axis, np.concatenate([triples[k % 2] for k in range(m * robot.n_disks)]))
    h = np.repeat(robot.subsegment_lengths_m / m, m)  # one per joint location
    np.testing.assert_allclose(model.jnt_stiffness.reshape(-1, 3),
                               np.stack([ei / h, ei / h, gj / h], axis=1), rtol=1e-11)
    assert model.key_qpos.shape == (1, 3 * m * robot.n_disks)
    assert all(b.split("_")[-1] in ("bx", "by", "tz") for b in names(model, mujoco.mjtObj.mjOBJ_JOINT, model.njnt))


# --- a random rollout ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("torsion", [False, True])
def test_random_in_range_tensions_for_one_second_raise_no_warning(name, torsion):
    robot, model = preset(name), compiled(name, torsion=torsion)
    data = home_data(model)
    rng = np.random.default_rng(20240611)
    steps = int(round(0.1 / model.opt.timestep))
    lo, hi = model.actuator_ctrlrange.T
    tip = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tip")
    swing = 0.0
    while data.time < 1.0 - 1e-9:
        data.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data, nstep=steps)
        swing = max(swing, np.linalg.norm(data.site_xpos[tip, :2]))
        for arr in (data.qpos, data.qvel, data.qacc, data.sensordata, data.ten_length):
            assert np.all(np.isfinite(arr)), f"NaN at t = {data.time:.2f} s"
    assert data.time == pytest.approx(1.0)
    warned = {mujoco.mjtWarning(i).name: data.warning[i].number for i in range(len(data.warning))
              if data.warning[i].number}
    assert warned == {}
    assert swing > 0.2 * robot.total_length_m, swing  # the tensions really moved the arm


# --- cameras -------------------------------------------------------------------------------------
def pinhole(model, data, cam: str, points):
    """World points (n, 3) -> (pixel coordinates (n, 2), depth (n,)) in camera ``cam``."""
    c = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, cam)
    R = data.cam_xmat[c].reshape(3, 3)  # columns: camera x, y, z in the world; it looks along -z
    p = (np.asarray(points) - data.cam_xpos[c]) @ R
    depth = -p[:, 2]
    f = 0.5 * IMAGE_H / np.tan(0.5 * np.deg2rad(model.cam_fovy[c]))
    return np.stack([0.5 * IMAGE_W + f * p[:, 0] / depth, 0.5 * IMAGE_H - f * p[:, 1] / depth], axis=1), depth


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """The generated scene around the generated default arm (equal to the checked-in files)."""
    folder = tmp_path_factory.mktemp("scene")
    (folder / "arm.xml").write_text(model_xml(preset("default")), encoding="utf-8")
    (folder / "scene.xml").write_text(scene_xml("arm.xml", preset("default").total_length_m), encoding="utf-8")
    model = mujoco.MjModel.from_xml_path(str(folder / "scene.xml"))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


@pytest.mark.parametrize("cam, view", [("cam_xz", [0, 1, 0]), ("cam_yz", [-1, 0, 0])])
def test_cameras_look_along_their_documented_axes(scene, cam, view):
    model, data = scene
    c = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, cam)
    R = data.cam_xmat[c].reshape(3, 3)
    np.testing.assert_allclose(-R[:, 2], view, atol=1e-12)
    np.testing.assert_allclose(R[:, 1], [0, 0, 1], atol=1e-12)  # image up is world up


def extreme_shapes():
    """PCC shapes of the default arm (with gravity): straight, and one tendon at 40 % of the
    working limit, for each of the six tendons (six directions, both segments)."""
    robot = preset("default")
    solver = PCCStatics(robot)
    shapes = {"straight": solver.solve(np.zeros(6)).disk_positions_m}
    for i in range(robot.n_tendons):
        T = np.zeros(robot.n_tendons)
        T[i] = 0.4 * robot.tendons.working_limit_n
        shapes[f"tendon_{i + 1}"] = solver.solve(T).disk_positions_m
    return shapes


@pytest.mark.parametrize("cam", ["cam_xz", "cam_yz"])
def test_cameras_see_the_whole_workspace(scene, cam):
    model, data = scene
    shapes = extreme_shapes()
    assert np.ptp(np.concatenate(list(shapes.values()))[:, :2], axis=0).min() > 0.5  # shapes do span it
    for label, disks in shapes.items():
        px, depth = pinhole(model, data, cam, disks)
        assert np.all(depth > 0.1), label
        assert np.all((px >= 0) & (px < [IMAGE_W, IMAGE_H])), f"{label} leaves {cam}'s image: {px.min(0)} {px.max(0)}"


# --- options -------------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, message", [
    ({"links_per_subsegment": 0}, "links_per_subsegment must be an integer >= 1, got 0"),
    ({"links_per_subsegment": -2}, "links_per_subsegment must be an integer >= 1"),
    ({"links_per_subsegment": 1.5}, "links_per_subsegment must be an integer >= 1, got 1.5"),
    ({"links_per_subsegment": True}, "links_per_subsegment must be an integer >= 1, got True"),
    ({"timestep_s": -0.01}, "timestep_s must be a finite number > 0, got -0.01"),
    ({"timestep_s": 0.0}, "timestep_s must be a finite number > 0"),
    ({"timestep_s": float("nan")}, "timestep_s must be a finite number > 0, got nan"),
    ({"timestep_s": float("inf")}, "timestep_s must be a finite number > 0, got inf"),
    ({"damping_time_s": 0.0}, "damping_time_s must be a finite number > 0"),
    ({"armature_kg_m2": -1e-6}, "armature_kg_m2 must be a finite number >= 0"),
    ({"armature_kg_m2": float("nan")}, "armature_kg_m2 must be a finite number >= 0"),
])
def test_model_options_reject_bad_values(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        ModelOptions(**kwargs)


def test_model_options_are_applied():
    opts = ModelOptions(timestep_s=0.004, armature_kg_m2=3e-6, damping_time_s=0.3)
    model = mujoco.MjModel.from_xml_string(model_xml(preset("rao2021"), opts))
    assert model.opt.timestep == 0.004
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    np.testing.assert_array_equal(model.dof_armature, 3e-6)
    np.testing.assert_allclose(model.dof_damping, 0.3 * model.jnt_stiffness, rtol=1e-11)
    np.testing.assert_array_equal(model.opt.gravity, [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(compiled("default").opt.gravity, [0.0, 0.0, -9.81])
