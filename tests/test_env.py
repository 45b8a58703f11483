"""The gain-tuning environment: Gymnasium's and TorchRL's checks, the reward's terms, the
action mapping, episodes, termination and domain randomization."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from tdcr_twin.envs import ENV_ID
from tdcr_twin.envs.gain_tuning import MTJGainTuningEnv, default_gain_ranges, ordering_violations
from tdcr_twin.twin import RandomizationRanges


@pytest.fixture(scope="module")
def env():
    return MTJGainTuningEnv()


def test_passes_gymnasium_check_env(env):
    check_env(env, skip_render_check=True)


def test_registered_and_makeable_by_module_path():
    e = gym.make(f"tdcr_twin.envs:{ENV_ID}", plant="pcc")
    assert isinstance(e.unwrapped, MTJGainTuningEnv) and e.unwrapped.plant_name == "pcc"
    e.close()


def test_passes_torchrl_check_env_specs():
    from torchrl.envs import GymEnv
    from torchrl.envs.utils import check_env_specs

    check_env_specs(GymEnv(f"tdcr_twin.envs:{ENV_ID}", plant="pcc"), seed=0)


def test_action_levels_map_to_the_gain_ranges(env):
    lo, hi = env.gain_low, env.gain_high
    np.testing.assert_allclose(env.gains_from_action(-np.ones(9)).as_vector(), lo)
    np.testing.assert_allclose(env.gains_from_action(np.ones(9)).as_vector(), hi)
    mid = env.gains_from_action(np.zeros(9)).as_vector()
    np.testing.assert_allclose(mid[:6], np.sqrt(lo[:6] * hi[:6]))  # log scale: the geometric mean
    np.testing.assert_allclose(mid[6:], (lo[6:] + hi[6:]) / 2)  # K_D starts at 0: linear
    np.testing.assert_allclose(env.gains_from_action(3 * np.ones(9)).as_vector(), hi)  # clipped
    with pytest.raises(ValueError, match="action must be finite"):
        env.gains_from_action(np.full(9, np.nan))
    with pytest.raises(ValueError, match="action must have 9 entries"):
        env.gains_from_action(np.zeros(8))
    r = default_gain_ranges("default")
    np.testing.assert_allclose(lo[:3], r["kp"][0]) and np.testing.assert_allclose(hi[3:6], r["ki"][1])


@pytest.mark.parametrize("levels, count", [
    ({"kp": [0, 0, 0], "ki": [1, 1, 1], "kd": [2, 2, 2]}, 0),  # the ordered set
    ({"kp": [1, 0, 0], "ki": [0, 1, 1], "kd": [2, 2, 2]}, 1),  # K_P > K_I on x
    ({"kp": [3, 0, 0], "ki": [2, 1, 1], "kd": [1, 2, 2]}, 3),  # x fully reversed
    ({"kp": [3, 3, 3], "ki": [2, 2, 2], "kd": [1, 1, 1]}, 9),  # every ordering on every axis
    ({"kp": [1, 1, 1], "ki": [1, 1, 1], "kd": [1, 1, 1]}, 0),  # equal gains violate nothing
])
def test_ordering_violations_count_f_g(levels, count):
    assert ordering_violations(levels) == count


def test_reward_is_the_sum_of_its_terms_and_follows_eq_12(env):
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(15):
        a = rng.uniform(-1, 1, 9).astype(np.float32)
        obs, r, term, trunc, info = env.step(a)
        assert r == pytest.approx(info["reward_tracking"] + info["reward_order"] + info["reward_termination"])
        assert info["reward_tracking"] == pytest.approx(-info["sse_m2"] / 0.01**2)
        assert info["f_g"] == ordering_violations({"kp": a[0:3], "ki": a[3:6], "kd": a[6:9]})
        assert info["reward_order"] == -10 * info["f_g"]
        assert env.observation_space.contains(obs)
        if term or trunc:
            break


def test_episode_runs_to_truncation_at_the_end_of_its_path():
    env = MTJGainTuningEnv(plant="pcc", n_moves=1, move_s=(1.0, 1.0))
    obs, info = env.reset(seed=1)
    assert info["duration_s"] == pytest.approx(1.5)
    n, done = 0, False
    while not done:
        obs, r, term, trunc, info = env.step(np.zeros(9, np.float32))
        n += 1
        done = term or trunc
    assert trunc and not term and n == 30


def test_a_lost_tip_terminates_with_the_cost_of_the_steps_left():
    env = MTJGainTuningEnv(plant="pcc", error_bound_m=1e-4, n_moves=1, move_s=(1.0, 1.0))
    env.reset(seed=2)
    _, r, term, trunc, info = env.step(np.zeros(9, np.float32))
    assert term and not trunc and "beyond the bound" in info["termination"]
    assert info["reward_termination"] == pytest.approx(-(1e-4 / 0.01) ** 2 * 20)  # 29 steps left, capped at 20
    env = MTJGainTuningEnv(plant="pcc", error_bound_m=1e-4, n_moves=1, move_s=(1.0, 1.0), termination_steps=100)
    env.reset(seed=2)
    assert env.step(np.zeros(9, np.float32))[4]["reward_termination"] == pytest.approx(-(1e-4 / 0.01) ** 2 * 29)


def test_randomization_is_seeded_and_inside_its_ranges():
    ranges = RandomizationRanges(damping_scale=(0.5, 2.0), tendon_friction_n=(0.0, 2.0),
                                 stiffness_scale=(0.9, 1.1), disk_mass_scale=(0.9, 1.1))
    env = MTJGainTuningEnv(ranges=ranges, noise_range_m=(0.0, 1e-3), delay_range_steps=(0, 2))
    draws = [env.reset(seed=s)[1] for s in (7, 7, 8)]
    assert draws[0]["randomization"] == draws[1]["randomization"] != draws[2]["randomization"]
    np.testing.assert_array_equal(draws[0]["initial_tensions_n"], draws[1]["initial_tensions_n"])
    for d in draws:
        rnd = d["randomization"]
        assert 0.5 <= rnd["damping_scale"] <= 2.0 and 0.9 <= rnd["stiffness_scale"] <= 1.1
        assert all(0.0 <= f <= 2.0 for f in rnd["tendon_friction_n"])
        assert 0.0 <= d["noise_m"] <= 1e-3 and d["delay_steps"] in (0, 1, 2)
    off = MTJGainTuningEnv(randomize=False)
    assert off.reset(seed=7)[1]["randomization"] == {}
    fresh = MTJGainTuningEnv(randomize=False)._twin.parameters()
    for key, value in off._twin.parameters().items():  # switched off: the nominal model
        np.testing.assert_array_equal(value, fresh[key])


def test_same_seed_same_episode():
    a, b = MTJGainTuningEnv(), MTJGainTuningEnv()
    oa, _ = a.reset(seed=11)
    ob, _ = b.reset(seed=11)
    np.testing.assert_array_equal(oa, ob)
    for _ in range(10):
        ra = a.step(np.full(9, 0.3, np.float32))
        rb = b.step(np.full(9, 0.3, np.float32))
        np.testing.assert_array_equal(ra[0], rb[0])
        assert ra[1] == rb[1]


@pytest.mark.parametrize("kwargs, message", [
    ({"plant": "robot"}, "plant must be 'twin', 'pcc' or 'mixed'"),
    ({"ordering": "sorted"}, "ordering must be"),
    ({"render_mode": "human"}, "render_mode must be None or 'rgb_array'"),
    ({"plant": "pcc", "render_mode": "rgb_array"}, "needs plant='twin'"),
    ({"error_unit_m": 0.0}, "error_unit_m must be"),
    ({"n_moves": 0}, "n_moves must be an integer >= 1"),
    ({"gain_ranges": {"kp": (1, 2), "ki": (3, 1), "kd": (0, 1)}}, "range of ki must be"),
])
def test_bad_arguments_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        MTJGainTuningEnv(**kwargs)


def test_renders_rgb_frames_of_the_twin():
    env = MTJGainTuningEnv(render_mode="rgb_array", randomize=False)
    env.reset(seed=0)
    env.step(np.zeros(9, np.float32))
    frame = env.render()
    assert frame.shape == (360, 480, 3) and frame.dtype == np.uint8 and frame.std() > 5
    env.close()


def test_mixed_plant_draws_both_plants_by_seed():
    env = MTJGainTuningEnv(plant="mixed", n_moves=1)
    plants = [env.reset(seed=s)[1]["plant"] for s in range(12)]
    assert set(plants) == {"twin", "pcc"}
    assert plants == [env.reset(seed=s)[1]["plant"] for s in range(12)]
    env.step(np.zeros(9, np.float32))
