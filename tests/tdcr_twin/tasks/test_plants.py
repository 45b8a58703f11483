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
    T = np.array([4.0, 0, 1, 0, 2, 0])
    twin = Twin(robot)
    plant = TwinPlant(robot, dt_s=4 * twin.timestep_s, delay_steps=1)
    assert plant.steps == 4
    first = plant.reset().tip_m
    seen = [plant.apply(T) for _ in range(3)]
    for _ in range(3):  # the same commands on a bare twin: the plant adds no physics of its own
        twin.set_tensions(T)
        twin.step(plant.steps)
    np.testing.assert_array_equal(plant.true_tip_m, twin.tip_position())
    np.testing.assert_array_equal(seen[-1].tendon_lengths_m, twin.tendon_lengths())
    assert seen[-1].time_s == pytest.approx(12 * twin.timestep_s)
    np.testing.assert_allclose(seen[0].tip_m, first)  # one period late
    assert np.linalg.norm(seen[-1].tip_m - first) > 1e-4  # and it moved
    with pytest.raises(ValueError, match="positive multiple of the twin's timestep"):
        TwinPlant(robot, dt_s=1.5 * twin.timestep_s)
