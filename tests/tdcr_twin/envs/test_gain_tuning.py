"""The gain-tuning environment: Gymnasium's and TorchRL's checks, the reward's terms, the
action mapping, episodes, termination and domain randomization."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from tdcr_twin.envs import ENV_ID
from tdcr_twin.envs.gain_tuning import MTJGainTuningEnv, default_gain_ranges, ordering_violations
from tdcr_twin.sim.twin import RandomizationRanges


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


# --- the residual formulation (log-scale factors on a baseline, training paths) -------------------------
from tdcr_twin.control.baselines import compliance_gains  # noqa: E402
from tdcr_twin.control.drl import DRLGainTuner, gains_from_residual  # noqa: E402
from tdcr_twin.control.tuners import agent_state  # noqa: E402


def test_log_residual_is_the_baseline_at_zero_and_spans_its_decades():
    base = np.array([0.2, 0.2, 0.3, 10, 10, 12, 0.0, 0.05, 0.1])
    off = np.r_[np.zeros(6), np.full(3, 0.01)]
    assert np.allclose(gains_from_residual(np.zeros(9), base, 2.0, off).as_vector(), base, rtol=0, atol=1e-15)
    up, down = (gains_from_residual(np.full(9, s), base, 2.0, off).as_vector() for s in (1.0, -1.0))
    assert np.allclose(up[:6], 10 * base[:6]) and np.allclose(down[:6], base[:6] / 10)
    assert np.allclose(up[6:], 10 * (base[6:] + 0.01) - 0.01)  # K_D on the log scale of K_D + offset
    assert down[6] == 0.0 and down[8] == pytest.approx(0.011 - 0.01)  # a zero K_D can only grow; never negative
    levels = np.linspace(-1, 1, 11)
    kp = [gains_from_residual(np.full(9, a), base, 1.5, off).kp[0] for a in levels]
    assert np.all(np.diff(np.log(kp)) == pytest.approx(np.log(10) * 0.75 * 0.2))  # equal steps in log


@pytest.fixture(scope="module")
def residual_env():
    return MTJGainTuningEnv("default", "pcc", law="compliance", action_map="log_residual", observation="scaled",
                            reference="training", n_paths=2, episode_s=2.0, max_level_step=0.1)


def test_residual_env_starts_at_the_plants_compliance_baseline(residual_env):
    assert np.allclose(residual_env.gains_from_action(np.zeros(9)).as_vector(),
                       compliance_gains("default", "pcc").as_vector())
    assert residual_env.ordering == "off" and residual_env.params.law == "compliance"
    assert residual_env.observation_space.shape == (21,)  # 12 of eq. 13 and the 9 applied levels


def test_training_reference_starts_on_its_path_and_ends_after_episode_s(residual_env):
    obs, info = residual_env.reset(seed=3)
    assert info["path"].startswith("train-") and info["duration_s"] == pytest.approx(2.0)
    t0 = info["start_s"]
    start = residual_env.traj.position([t0])[0]
    assert np.linalg.norm(residual_env.plant.true_tip_m - start) < 1e-3  # the pre-roll reached the path
    steps, done = 0, False
    while not done:
        obs, r, term, trunc, step_info = residual_env.step(np.zeros(9))
        steps += 1
        done = term or trunc
    assert trunc and not term and steps == 40
    assert np.allclose(step_info["reference_m"], residual_env.traj.position([t0 + 2.0])[0])


def test_tension_inputs_get_a_usable_range():
    paper = MTJGainTuningEnv("default", "pcc")
    scaled = MTJGainTuningEnv("default", "pcc", law="compliance", action_map="log_residual", observation="scaled")
    assert paper._obs_scale[6] * 10.0 < 0.07  # 10 N reads 0.07 of the paper's observation
    assert scaled._obs_scale[6] * 10.0 == pytest.approx(1.0) and scaled.observation_space.high[6] == pytest.approx(14.7)
    rate = MTJGainTuningEnv("default", "pcc", law="compliance", action_map="log_residual",
                            observation="scaled+error_rate")
    assert rate.observation_space.shape == (15,)


def test_level_rate_bound_and_the_exported_tuner_give_the_envs_gains(residual_env):
    """An actor run by DRLGainTuner on the raw agent state must set, step by step, the gains
    the environment applied for the same actor on its observation; the applied levels move at
    most max_level_step a period."""
    rng = np.random.default_rng(1)
    weights = [(rng.normal(size=(16, 21)) * 0.5, rng.normal(size=16) * 0.1), (rng.normal(size=(9, 16)), rng.normal(size=9))]
    tuner = DRLGainTuner(weights, residual_env.actor_config())
    tuner.reset()
    obs, _ = residual_env.reset(seed=5)
    env, previous = residual_env, [np.zeros(9)]

    def level_rate_bounded(obs):
        assert np.max(np.abs(env.level - previous[0])) <= 0.1 + 1e-12
        previous[0] = env.level.copy()

    follow(env, tuner, weights, obs, 15, level_rate_bounded)


def mlp(weights, x):
    """The two-layer test actor: tanh(W1 relu(W0 x + b0) + b1)."""
    return np.tanh(weights[1][0] @ np.maximum(weights[0][0] @ x + weights[0][1], 0) + weights[1][1])


def follow(env, tuner, weights, obs, steps: int, check=None):
    """Step ``env`` with the actor on its observation for up to ``steps`` periods; every period
    the tuner, given the raw agent state, must set the gains the environment applied. Returns
    the last observation; ``check(obs)`` runs after every step."""
    for _ in range(steps):
        state = agent_state(env.m.tip_m, env._next_reference() - env.m.tip_m, env.m.tensions_n)
        g_tuner = tuner.gains(state).as_vector()
        obs, _, term, trunc, info = env.step(mlp(weights, obs.astype(float)))
        assert np.allclose(info["gains"], g_tuner, rtol=1e-5)
        if check is not None:
            check(obs)
        if term or trunc:
            break
    return obs


@pytest.mark.parametrize("kwargs, message", [
    ({"law": "compliance"}, "log_residual"),
    ({"action_map": "levels", "max_level_step": 0.1}, "'log_residual' only"),
    ({"action_map": "log_residual", "max_level_step": 0.0}, "max_level_step"),
    ({"action_map": "log_residual", "gain_decades": -1.0}, "gain_decades"),
    ({"observation": "raw"}, "observation must be one of"),
    ({"reference": "eq15"}, "reference must be one of"),
    ({"episode_s": 0.0}, "episode_s"),
    ({"action_map": "log_residual", "gain_ranges": {"kp": (1, 2), "ki": (1, 2), "kd": (0, 1)}}, "levels"),
])
def test_bad_residual_arguments_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        MTJGainTuningEnv("default", "pcc", **kwargs)


def test_outside_the_training_envelope_the_tuner_sets_the_baseline(residual_env):
    cfg = residual_env.actor_config()
    assert cfg["envelope"] == {"tension_max_n": 60.0, "error_max_m": residual_env.error_bound_m}
    rng = np.random.default_rng(2)
    weights = [(rng.normal(size=(8, 21)), rng.normal(size=8)), (rng.normal(size=(9, 8)), np.full(9, 2.0))]
    cfg = {**cfg, "max_level_step": None, "obs_scale": cfg["obs_scale"][:12], "obs_clip": cfg["obs_clip"][:12]}
    weights[0] = (weights[0][0][:, :12], weights[0][1])
    tuner = DRLGainTuner(weights, cfg)
    base = compliance_gains("default", "pcc").as_vector()
    inside = np.r_[0.0, 0.0, 0.9, 0.001, 0.0, 0.0, np.full(6, 20.0)]
    assert not np.allclose(tuner.gains(inside).as_vector(), base) and tuner.outside == 0
    for state in (np.r_[inside[:6], 61.0, inside[7:]], np.r_[inside[:3], 0.08, 0.08, 0.0, inside[6:]]):
        assert np.allclose(tuner.gains(state).as_vector(), base)  # a tension beyond 60 N, an error of 113 mm (> 0.1 m)
    assert tuner.outside == 2
    tuner.reset()
    assert tuner.outside == 0


def test_gain_scale_multiplies_the_applied_gains_by_a_seeded_draw_inside_its_range():
    env = MTJGainTuningEnv("default", "pcc", law="compliance", action_map="log_residual", observation="scaled",
                           reference="training", n_paths=2, episode_s=0.5, gain_scale=(1.0, 1.5))
    base = compliance_gains("default", "pcc").as_vector()
    scales = []
    for seed in range(6):
        _, info = env.reset(seed=seed)
        k = info["gain_scale"]
        assert 1.0 <= k <= 1.5
        _, _, _, _, step = env.step(np.zeros(9))
        assert np.allclose(step["gains"], k * base)  # the agent's action 0 is the baseline on a k-times plant
        scales.append(k)
    assert len(set(scales)) == 6
    assert env.reset(seed=4)[1]["gain_scale"] == scales[4]
    # the factor is drawn after every other draw of the reset: the episode is the one without it
    kw = dict(law="compliance", action_map="log_residual", observation="scaled", reference="training", n_paths=2,
              episode_s=0.5, noise_range_m=(0.0, 0.002))
    plain, drawn = MTJGainTuningEnv("default", "pcc", **kw), MTJGainTuningEnv("default", "pcc", gain_scale=(1.0, 1.5), **kw)
    (o1, i1), (o2, i2) = plain.reset(seed=2), drawn.reset(seed=2)
    assert np.array_equal(o1, o2) and i1["noise_m"] == i2["noise_m"] and i1["path"] == i2["path"]
    assert i1["start_s"] == i2["start_s"] and i1["gain_scale"] == 1.0 < i2["gain_scale"]
    assert plain.np_random.random() != drawn.np_random.random()  # one more number was taken
    for bad in ((1.5, 1.0), 1.5, ("a", "b"), (0.0, 1.0), (1.0, float("inf"))):
        with pytest.raises(ValueError, match="gain_scale"):
            MTJGainTuningEnv("default", "pcc", law="compliance", action_map="log_residual", gain_scale=bad)


def test_history_observation_is_what_the_exported_tuner_reads_step_by_step():
    """With observation="scaled+history" the environment and DRLGainTuner (from actor_config)
    must build the same inputs from the same states: the same gains every period, a history that
    moves (the tip and tensions change), and an actor that reads it (the gains differ from the
    same weights with the history zeroed)."""
    env = MTJGainTuningEnv("default", "pcc", law="compliance", action_map="log_residual", observation="scaled+history",
                           reference="training", n_paths=2, episode_s=1.0, history_steps=3, history_stride=2)
    assert env.observation_space.shape == (12 + 3 * 12,)
    cfg = env.actor_config()
    assert cfg["history"] == {"steps": 3, "stride": 2}
    rng = np.random.default_rng(3)
    weights = [(rng.normal(size=(16, 48)) * 0.3, rng.normal(size=16) * 0.1), (rng.normal(size=(9, 16)), rng.normal(size=9))]
    tuner = DRLGainTuner(weights, {k: v for k, v in cfg.items() if k != "envelope"})  # random weights leave it
    tuner.reset()
    obs, _ = env.reset(seed=4)
    first = obs[12:].reshape(3, 12)  # the stand-in states: the first state's error, no motion yet
    assert np.allclose(first[:, :3], obs[3:6]) and np.all(first[:, 3:] == 0)
    moved = []
    obs = follow(env, tuner, weights, obs, 12, lambda o: moved.append(np.any(np.abs(o[12 + 3:12 + 12]) > 1e-3)))
    assert any(moved)
    blind = obs.astype(float).copy()
    blind[12:] = 0
    assert not np.allclose(mlp(weights, obs.astype(float)), mlp(weights, blind))
    with pytest.raises(ValueError, match="history steps"):
        MTJGainTuningEnv("default", "pcc", observation="scaled+history", history_steps=0)
    with pytest.raises(ValueError, match="bad history"):
        DRLGainTuner(weights, {**cfg, "history": {"steps": 3}})
    with pytest.raises(ValueError, match="does not fit"):
        DRLGainTuner(weights, {**cfg, "history": {"steps": 2, "stride": 2}})
