"""tasks/plants.py: the PCC plant is the statics model seen by a camera (delay, seeded noise),
the twin plant holds each command for its control period of physics steps."""

import numpy as np
import pytest

from tdcr_twin.pcc.statics import PCCStatics
from tdcr_twin.robot import preset
from tdcr_twin.sim.twin import Twin
from tdcr_twin.tasks.plants import PCCPlant, TwinPlant


def test_pcc_plant_is_the_statics_model_with_a_camera():
    robot = preset("default")
    T = np.array([10.0, 0, 3, 0, 5, 0])
    plant = PCCPlant(robot, dt_s=0.05)
    plant.reset()
    m = plant.apply(T)
    np.testing.assert_allclose(m.tip_m, PCCStatics(robot).solve(T).tip_m, atol=1e-9)
    assert m.time_s == pytest.approx(0.05)
    delayed = PCCPlant(robot, delay_steps=2)
    first = delayed.reset().tip_m
    tips = [delayed.apply(T * k / 3).tip_m for k in (1, 2, 3)]
    np.testing.assert_allclose(tips[0], first)  # two periods late
    noisy = [PCCPlant(robot, noise_m=1e-3, rng=np.random.default_rng(5)).reset().tip_m for _ in range(2)]
    np.testing.assert_array_equal(noisy[0], noisy[1])  # same seed, same noise
    with pytest.raises(ValueError, match="needs rng"):
        PCCPlant(robot, noise_m=1e-3)
    with pytest.raises(ValueError, match=r"in \[0, 147.0\] N"):
        plant.apply(np.full(6, 200.0))


def test_twin_plant_holds_each_command_for_its_period_and_sees_the_twins_tip():
    robot = preset("default")
    twin = Twin(robot)
    plant = TwinPlant(robot, dt_s=4 * twin.timestep_s, delay_steps=1)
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
        TwinPlant(robot, dt_s=1.5 * twin.timestep_s)
