"""tdcr_twin/rig/cascade_plant.py: the twin behind the rig's tension loop and servos, held
against the emulator's body (the same model behind the serial bus) on the same desired
tensions, and the checks on what it is given."""

import numpy as np
import pytest

from tdcr_twin.rig.cascade import tension_pi
from tdcr_twin.rig.cascade_plant import CascadePlant
from tdcr_twin.rig.config import TICKS_PER_RAD, RigConfig
from tests.hardware.emulator.body import command, make_body, run
from tdcr_twin.robot import preset
from tdcr_twin.sim.model import ModelOptions
from tdcr_twin.sim.twin import Twin

DESIRED = ([8.0, 1.0, 1.0, 1.0, 4.0, 1.0], [1.0, 6.0, 1.0, 5.0, 1.0, 1.0])  # two seconds each


def test_the_cascade_plant_follows_the_emulator_s_body_on_the_same_desired_tensions():
    """The emulator's body (no noise, drift, backlash or friction), its servos commanded by the
    rig's tension PI on its true tensions, against the plant on the same twin parameters: the
    same tip to within 0.5 mm and the same tensions to within 0.3 N over four seconds of
    tension steps, and the desired tensions reached (the inner loop works in both)."""
    body = make_body()
    rig = body.rig
    zero = np.asarray(rig.servos.zero_ticks, float) / TICKS_PER_RAD
    body.shaft, body.pulley = zero.copy(), zero.copy()  # start both at the taut-straight position
    body.twin.reset()
    cfg = body.cfg
    twin = Twin(body.robot, ModelOptions(timestep_s=cfg.timestep_s))
    twin.set_parameters(damping_scale=cfg.damping_scale, stiffness_scale=cfg.stiffness_scale, tendon_friction_n=0.0)
    plant = CascadePlant(twin, rig)
    pi = tension_pi(rig, 6)
    pi.reset(rig.servos.winding_rad(np.round(body.shaft * TICKS_PER_RAD)))
    steps = int(round(rig.inner.period_s / cfg.timestep_s))
    tips_body, tips_plant, t_body, t_plant = [], [], [], []
    for desired in DESIRED:
        for _ in range(int(round(2.0 / plant.dt_s))):
            for _ in range(plant.outer_every):
                command(body, rig.servos.ticks(pi.step(np.asarray(desired), body.tension, rig.inner.period_s)))
                run(body, steps * cfg.timestep_s)
            tips_body.append(body.twin.tip_position())
            t_body.append(body.tension.copy())
            m = plant.apply(desired)
            tips_plant.append(plant.true_tip_m)
            t_plant.append(m.tensions_n)
        assert np.allclose(t_plant[-1], desired, atol=0.5)  # the inner loop reached the step
    tip_gap = np.linalg.norm(np.array(tips_body) - np.array(tips_plant), axis=1)
    assert tip_gap.max() < 5e-4, tip_gap.max()
    assert np.abs(np.array(t_body) - np.array(t_plant)).max() < 0.3
    straight = np.array([0.0, 0.0, body.robot.total_length_m])
    moved = np.linalg.norm(np.array(tips_plant) - straight, axis=1)
    assert moved.min() < 0.005 and moved.max() > 0.01  # the steps bent the arm: not two straight arms compared


def test_the_cascade_plant_measures_what_the_cascade_sees_and_refuses_bad_input():
    plant = CascadePlant(preset("long"))  # the rig's robot; a twin with the emulator's 5 ms step
    m = plant.reset()
    assert np.allclose(m.tensions_n, 0.0, atol=1e-6) and m.time_s == 0.0
    for _ in range(20):
        m = plant.apply(np.full(6, 3.0))
    assert m.time_s == pytest.approx(20 * 0.05)
    assert np.allclose(m.tensions_n, 3.0, atol=0.3)
    # the servo-derived lengths: within a tick's travel (0.26 mm) plus the spring's stretch of the twin's
    assert np.allclose(m.tendon_lengths_m, plant.twin.tendon_lengths(), atol=5e-4)
    assert np.all(np.asarray(m.tendon_lengths_m) > 0)
    high = plant.apply(np.full(6, 1e3))  # clamped to the rig's soft limit, as the safety layer clamps
    assert np.all(high.tensions_n < plant.rig.safety.soft_limit_n + 5.0)
    with pytest.raises(ValueError, match="finite"):
        plant.apply(np.full(6, np.nan))
    with pytest.raises(ValueError, match="multiple of the twin's timestep"):
        CascadePlant(Twin(plant.robot))  # the twin's 12.5 ms step does not divide the 10 ms inner period
    with pytest.raises(ValueError, match=">= 0"):
        CascadePlant(plant.twin, backlash_rad=-1.0)


def test_the_cascade_plant_runs_at_the_controller_s_period_in_whole_inner_periods():
    rig = RigConfig.load()
    plant = CascadePlant(preset("long"), rig, dt_s=0.01)  # the MTJ every inner period
    assert plant.outer_every == 1 and plant.dt_s == 0.01
    m0 = plant.reset()
    m1 = plant.apply(np.full(6, 3.0))
    assert m1.time_s - m0.time_s == pytest.approx(rig.inner.period_s)
    assert CascadePlant(preset("long"), rig).outer_every == 5  # 50 ms by default
    with pytest.raises(ValueError, match="whole number of the rig's inner period"):
        CascadePlant(preset("long"), rig, dt_s=0.015)


def test_a_plant_variant_runs_through_the_cascade_only_where_it_says_so():
    """variant_plant: a cascade variant is a CascadePlant on a 5 ms twin with the variant's
    friction and camera, the same run twice for the same seed; a plain variant is what its
    make builds; make refuses a cascade variant."""
    from tdcr_twin.rig.cascade_plant import TIMESTEP_S, variant_plant
    from tdcr_twin.tasks.camera import CameraModel
    from tdcr_twin.tasks.plants import PlantVariant, TwinPlant

    robot = preset("long")
    camera = CameraModel(latency_s=0.05, jitter_s=0.01, fps=20.0, noise_m=0.0003)
    v = PlantVariant("rig", camera=camera, twin_parameters={"tendon_friction_n": 1.5}, seed=3, cascade=True)
    plant = variant_plant(v, robot, dt_s=0.01)
    assert isinstance(plant, CascadePlant) and plant.dt_s == 0.01 and plant.twin.timestep_s == TIMESTEP_S
    assert np.allclose(plant.twin.parameters()["tendon_frictionloss"], 1.5)

    def run(p):
        return np.array([p.apply(np.full(6, 3.0)).tip_m for _ in range(12)])

    np.testing.assert_array_equal(run(plant), run(variant_plant(v, robot, dt_s=0.01)))
    assert isinstance(variant_plant(PlantVariant("plain"), robot, dt_s=0.01), TwinPlant)
    with pytest.raises(ValueError, match="variant_plant"):
        v.make(robot, "twin", dt_s=0.01)
