"""tasks/plants.py: the PCC plant is the statics model seen by a camera (delay, seeded noise),
the twin plant holds each command for its control period of physics steps."""

import numpy as np
import pytest

from tdcr_twin.pcc.statics import PCCStatics
from tdcr_twin.robot import preset
from tdcr_twin.sim.twin import Twin
from tdcr_twin.tasks.camera import CameraModel
from tdcr_twin.tasks.plants import PCCPlant, PlantVariant, TwinPlant


def test_pcc_plant_is_the_statics_model_with_a_camera():
    robot = preset("default")
    T = np.array([10.0, 0, 3, 0, 5, 0])
    plant = PCCPlant(robot, dt_s=0.05)
    plant.reset()
    m = plant.apply(T)
    np.testing.assert_allclose(m.tip_m, PCCStatics(robot).solve(T).tip_m, atol=1e-9)
    assert m.time_s == pytest.approx(0.05)
    delayed = PCCPlant(robot, camera=CameraModel(latency_s=0.1))
    first = delayed.reset().tip_m
    seen = [delayed.apply(T * k / 3) for k in (1, 2, 3)]
    np.testing.assert_allclose(seen[0].tip_m, first)  # two periods late
    np.testing.assert_allclose(seen[1].tip_m, first)
    np.testing.assert_allclose(seen[2].tip_m, PCCStatics(robot).solve(T / 3).tip_m, atol=1e-9)
    assert [m.tip_age_s for m in seen] == pytest.approx([0.05, 0.1, 0.1])  # the rest tip ages until a frame is due
    noisy = [PCCPlant(robot, camera=CameraModel(noise_m=1e-3), rng=np.random.default_rng(5)).reset().tip_m
             for _ in range(2)]
    np.testing.assert_array_equal(noisy[0], noisy[1])  # same seed, same noise
    with pytest.raises(ValueError, match="needs rng"):
        PCCPlant(robot, camera=CameraModel(noise_m=1e-3))
    with pytest.raises(ValueError, match=r"in \[0, 147.0\] N"):
        plant.apply(np.full(6, 200.0))


def test_twin_plant_holds_each_command_for_its_period_and_sees_the_twins_tip():
    robot = preset("default")
    twin = Twin(robot)
    plant = TwinPlant(robot, dt_s=4 * twin.timestep_s, camera=CameraModel(latency_s=4 * twin.timestep_s))
    assert plant.steps == 4
    first = plant.reset().tip_m
    commands = [np.array([4.0, 0, 1, 0, 2, 0]) * k for k in (1, 2, 3)]
    truth = []
    for T in commands:  # each command on a bare twin for four physics steps: the plant adds no physics
        twin.set_tensions(T)
        twin.step(4)
        truth.append((twin.tip_position(), twin.tendon_lengths()))
    seen = []
    for k, T in enumerate(commands):
        seen.append(plant.apply(T))
        assert seen[k].time_s == pytest.approx((k + 1) * 4 * twin.timestep_s)
        np.testing.assert_array_equal(plant.true_tip_m, truth[k][0])
        np.testing.assert_array_equal(seen[k].tendon_lengths_m, truth[k][1])
    # the camera one period late: the first measurement is the reset's tip, then each the one before
    np.testing.assert_allclose(seen[0].tip_m, first)
    for k in (1, 2):
        np.testing.assert_allclose(seen[k].tip_m, truth[k - 1][0])
    assert np.linalg.norm(truth[2][0] - truth[0][0]) > 1e-4  # the commands moved it
    with pytest.raises(ValueError, match="positive multiple of the twin's timestep"):
        TwinPlant(twin, dt_s=1.5 * twin.timestep_s)  # a twin given keeps its timestep


def test_a_twin_plant_built_for_a_period_gets_the_largest_timestep_that_divides_it():
    from tdcr_twin.sim.model import ModelOptions

    default = ModelOptions().timestep_s
    assert default == 0.0125
    for period, step in ((0.05, 0.0125), (0.01, 0.01), (0.03, 0.01), (0.0125, 0.0125), (0.02, 0.01)):
        assert ModelOptions().for_period(period).timestep_s == pytest.approx(step)
    plant = TwinPlant(preset("long"), dt_s=0.01)
    assert plant.steps == 1 and plant.twin.timestep_s == pytest.approx(0.01)
    plant = PlantVariant("x", twin_parameters={"damping_scale": 0.8}).make(preset("long"), "twin", dt_s=0.03)
    assert plant.steps == 3 and plant.twin.timestep_s == pytest.approx(0.01)
    for bad in (0.0, -0.01, float("nan")):
        with pytest.raises(ValueError, match="period_s"):
            ModelOptions().for_period(bad)


def test_a_tip_payload_bends_the_arm_as_its_weight_would():
    # the PCC plant: the payload's weight as a tip force, the same as the statics with it;
    # the twin: the last disk heavier, the arm's tip lower by about as much at rest
    robot = preset("default")
    T = np.array([6.0, 0, 2, 0, 4, 0])
    loaded = PCCPlant(robot, tip_payload_kg=0.02)
    loaded.reset()
    tip = loaded.apply(T).tip_m
    expected = PCCStatics(robot).solve(T, tip_force_n=0.02 * np.asarray(robot.gravity_m_s2)).tip_m
    np.testing.assert_allclose(tip, expected, atol=1e-9)
    bare = PCCPlant(robot)
    bare.reset()
    sag_pcc = bare.apply(T).tip_m - tip
    assert np.linalg.norm(sag_pcc) > 1e-4
    twin_tips = []
    for mass in (0.0, 0.02):
        plant = TwinPlant(robot, tip_payload_kg=mass)
        plant.reset()
        for _ in range(60):  # 3 s: at rest under the same tensions
            m = plant.apply(T)
        twin_tips.append(m.tip_m)
    sag_twin = twin_tips[0] - twin_tips[1]
    # the two models agree on the sag within a third (the twin against PCC: docs/validation)
    assert np.linalg.norm(sag_twin - sag_pcc) < 0.35 * np.linalg.norm(sag_pcc), (sag_twin, sag_pcc)
    # a payload can be added mid-run and taken off again; the twin keeps it through a reset
    plant = TwinPlant(robot)
    plant.set_payload(0.05)
    assert plant.twin.payload_kg == 0.05
    plant.twin.set_parameters(damping_scale=2.0)
    mass = plant.twin._m.body_mass[plant.twin.disk_body_ids[-1]]
    plant.set_payload(0.0)
    assert plant.twin._m.body_mass[plant.twin.disk_body_ids[-1]] == pytest.approx(mass - 0.05)
    for bad in (-0.1, float("nan"), "1"):
        with pytest.raises(ValueError, match="mass >= 0"):
            PCCPlant(robot, tip_payload_kg=bad)


def test_a_plant_variant_makes_its_camera_payload_and_twin_parameters_and_refuses_them_on_pcc():
    from tdcr_twin.tasks.camera import CameraModel
    from tdcr_twin.tasks.plants import PlantVariant, PCCPlant, TwinPlant

    robot = preset("default")
    v = PlantVariant("x", camera=CameraModel(latency_s=0.1), tip_payload_kg=0.01,
                     twin_parameters={"damping_scale": 0.5, "tendon_friction_n": 1.5})
    plant = v.make(robot, "twin")
    assert isinstance(plant, TwinPlant) and plant.tip_payload_kg == 0.01
    params = plant.twin.parameters()
    assert np.allclose(params["tendon_frictionloss"], 1.5)
    m = plant.reset()
    for _ in range(3):
        m = plant.apply(np.full(6, 2.0))
    assert m.tip_age_s == pytest.approx(0.1)  # the camera's latency: two periods
    again = PlantVariant("y").make(robot, "twin", twin=plant.twin)  # a reused twin is set back to nominal
    assert np.allclose(again.twin.parameters()["tendon_frictionloss"], Twin(robot).parameters()["tendon_frictionloss"])
    with pytest.raises(ValueError, match="the PCC plant has none of them"):
        v.make(robot, "pcc")
    assert isinstance(PlantVariant("p", tip_payload_kg=0.01).make(robot, "pcc"), PCCPlant)
    with pytest.raises(ValueError, match="plant must be"):
        PlantVariant().make(robot, "rig")
