"""DDPG training: the exported NumPy actor against the training actor, and a smoke run that
writes a checkpoint and resumes from it with its counters."""

import csv
import json

import numpy as np
import pytest
import torch

from tdcr_twin.control.drl import DRLGainTuner
from tdcr_twin.control.tuners import agent_state
from training.factories import make_actor, make_env, make_networks
from training.evaluation import export_actor
from training.train_ddpg import main


def test_exported_actor_gives_the_training_actors_actions(tmp_path):
    torch.manual_seed(0)
    env = make_env({"plant": "pcc"}, seed=0)
    actor = make_actor(env)
    with torch.no_grad():
        actor(env.fake_tensordict())
    gym_env = env.base_env._env.unwrapped
    path = export_actor(actor, gym_env.actor_config(), tmp_path / "a.npz", {"seed": 0})
    tuner = DRLGainTuner.load(path)
    td = env.reset()
    for _ in range(20):
        with torch.no_grad():
            td = actor(td)
        a_torch = td["action"].numpy().astype(float)
        m = gym_env.m
        state = agent_state(m.tip_m, gym_env._next_reference() - m.tip_m, m.tensions_n)
        np.testing.assert_allclose(tuner.action(state), a_torch, atol=1e-5)
        np.testing.assert_allclose(tuner.gains(state).as_vector(), gym_env.gains_from_action(a_torch).as_vector(),
                                   rtol=1e-5, atol=1e-7)
        td = env.step(td)["next"].exclude("reward", "done", "terminated", "truncated")
        if bool(env.base_env._env.unwrapped.k >= gym_env.n_steps):
            break


def test_bad_actor_file_is_refused(tmp_path):
    bad = tmp_path / "x.npz"
    np.savez(bad, config=np.array(json.dumps({"format": "other", "layers": 0})))
    with pytest.raises(ValueError, match="is not a tdcr-twin-actor-1 actor file"):
        DRLGainTuner.load(bad)
    with pytest.raises(ValueError, match="cannot read actor file"):
        DRLGainTuner.load(tmp_path / "missing.npz")


def test_smoke_training_writes_a_checkpoint_and_resume_continues_the_counters(tmp_path):
    out = tmp_path / "run"
    tiny = ["--set", "env.plant=\"pcc\"", "--set", "collector.total_frames=400", "--set", "collector.frames_per_batch=100",
            "--set", "collector.init_random_frames=100", "--set", "eval.every_episodes=2",
            "--set", "checkpoint.every_episodes=2", "--set", "eval.duration_s=0.5", "--set", "ddpg.batch_size=16"]
    assert main(["--out", str(out), "--no-progress", *tiny]) == 0
    first = json.loads((out / "summary.json").read_text())
    assert first["frames"] == 400 and first["updates"] == 300 and first["episodes"] >= 1
    assert (out / "checkpoint.pt").exists() and (out / "actor_best.npz").exists()
    assert (out / "training.png").stat().st_size > 10_000
    ck = torch.load(out / "checkpoint.pt", weights_only=False)
    assert ck["state"]["frames"] == 400 and len(ck["replay_buffer"]["_storage"]["_storage"]["observation"]) >= 400
    # A run killed after its checkpoint had written more log rows: resume drops them.
    n_logged = len(list(csv.DictReader(open(out / "log.csv"))))
    with open(out / "log.csv", "a") as f:
        f.write(f"{n_logged + 1},999,-1,1,-1,-1,0\n")
    assert main(["--out", str(out), "--no-progress", "--resume", "--set", "collector.total_frames=600"]) == 0
    second = json.loads((out / "summary.json").read_text())
    assert second["frames"] == 600 and second["updates"] == 500 and second["episodes"] >= first["episodes"]
    episodes = [int(r["episode"]) for r in csv.DictReader(open(out / "log.csv"))]
    assert episodes == list(range(1, len(episodes) + 1))  # numbering continues, nothing repeated
    DRLGainTuner.load(out / "actor_best.npz")


def test_direct_update_is_torchrls_ddpg_update():
    """DirectDDPG against TorchRL's DDPGLoss + SoftUpdate + Adam from the same parameters on the
    same batches: equal losses, equal parameters and targets after three updates."""
    import copy

    from training.factories import DirectDDPG, TorchRLDDPG, make_replay_buffer

    torch.manual_seed(3)
    env = make_env({"plant": "pcc"}, seed=0)
    actor, critic = make_networks(env)
    actor2, critic2 = copy.deepcopy(actor), copy.deepcopy(critic)
    cfg = {"gamma": 0.95, "tau": 0.05, "lr_actor": 1e-3, "lr_critic": 1e-3}
    ref, fast = TorchRLDDPG(actor, critic, cfg), DirectDDPG(actor2, critic2, cfg)
    rb = make_replay_buffer(1000, 32)
    rb.extend(env.rollout(200, break_when_any_done=False))
    for _ in range(3):
        batch = rb.sample()
        td_loss = ref.loss(batch.clone())
        la, lv = fast.losses(batch.clone())
        assert float(la) == pytest.approx(float(td_loss["loss_actor"]), rel=1e-5)
        assert float(lv) == pytest.approx(float(td_loss["loss_value"]), rel=1e-5)
        ref.update(batch.clone())
        fast.update(batch.clone())
    for a, b in zip(actor.parameters(), actor2.parameters()):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    for a, b in zip(critic.parameters(), critic2.parameters()):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    target_actor = list(ref.loss.target_actor_network_params.flatten_keys().values())
    for a, b in zip(target_actor, fast.actor_target.parameters()):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)


def test_two_worker_processes_collect_and_count_every_episode(tmp_path):
    """collector.workers=2: two environment processes (TorchRL MultiSyncCollector), the learner
    here; every finished episode is logged, also those that span collection batches."""
    out = tmp_path / "w2"
    args = ["--out", str(out), "--no-progress", "--set", "env.plant=\"pcc\"", "--set", "collector.workers=2",
            "--set", "collector.total_frames=600", "--set", "collector.frames_per_batch=100",
            "--set", "collector.init_random_frames=100", "--set", "eval.every_episodes=100",
            "--set", "eval.duration_s=0.5", "--set", "ddpg.batch_size=16"]
    assert main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    rows = list(csv.DictReader(open(out / "log.csv")))
    assert summary["frames"] == 600 and summary["episodes"] == len(rows) >= 4
    steps = sum(int(r["steps"]) for r in rows)
    assert steps <= 600 and steps >= 600 - 2 * 100  # at most one unfinished episode per worker


def test_twin_critics_target_is_the_smaller_and_the_options_round_trip():
    """ddpg.twin_q: the TD target uses min(Q1', Q2') of the two target critics; the action pull
    adds action_l2 mean |mu|^2 to the actor's loss; the critic-only update (actor_delay_frames)
    leaves the actor and its target alone; state_dict carries the second critic."""
    from training.factories import DirectDDPG, make_replay_buffer

    torch.manual_seed(4)
    env = make_env({"plant": "pcc"}, seed=0)
    actor, critic = make_networks(env)
    cfg = {"gamma": 0.9, "tau": 0.05, "lr_actor": 1e-3, "lr_critic": 1e-3, "twin_q": True}
    up = DirectDDPG(actor, critic, cfg)
    rb = make_replay_buffer(1000, 32)
    rb.extend(env.rollout(100, break_when_any_done=False))
    batch = rb.sample()
    with torch.no_grad():
        s2 = batch["next", "observation"]
        a2 = up._squash(up.actor_target(s2))
        q_min = torch.minimum(up.critic_target(s2, a2), up.critic2_target(s2, a2))
        y = batch["next", "reward"] + 0.9 * (~batch["next", "terminated"]).float() * q_min
        s, a = batch["observation"], batch["action"]
        expected = (up.critic(s, a) - y).pow(2).mean() + (up.critic2(s, a) - y).pow(2).mean()
    _, lv = up.losses(batch)
    assert float(lv) == pytest.approx(float(expected), rel=1e-6)
    before = [p.clone() for p in up.actor.parameters()] + [p.clone() for p in up.actor_target.parameters()]
    critic_before = [p.clone() for p in up.critic2.parameters()]
    up.update(batch, actor=False)
    after = list(up.actor.parameters()) + list(up.actor_target.parameters())
    assert all(torch.equal(x, y) for x, y in zip(before, after))
    assert not all(torch.equal(x, y) for x, y in zip(critic_before, up.critic2.parameters()))
    other = DirectDDPG(*make_networks(env), cfg)
    other.load_state_dict(up.state_dict())
    assert all(torch.equal(x, y) for x, y in zip(up.critic2_target.parameters(), other.critic2_target.parameters()))
    pulled = DirectDDPG(actor, critic, {**cfg, "action_l2": 2.0, "twin_q": False})
    la0, _ = DirectDDPG(actor, critic, {**cfg, "twin_q": False}).losses(batch)
    la2, _ = pulled.losses(batch)
    with torch.no_grad():
        mu = pulled._squash(pulled.actor(batch["observation"]))
    assert float(la2 - la0) == pytest.approx(float(2.0 * mu.pow(2).sum(-1).mean()), rel=1e-5)


def test_validation_evaluation_scores_an_actor_as_the_baselines_were_scored(tmp_path):
    """eval.trajectory=validation: an actor whose action is 0 everywhere is the plant's
    compliance baseline, so its validation cost must be tune_compliance's cost of those gains
    on the same validation path and plant."""
    from tdcr_twin.tasks.benchmark import training_paths
    from tdcr_twin.control import FixedGains
    from tdcr_twin.control.baselines import compliance_gains, compliance_params
    from tdcr_twin.control.drl import save_actor
    from tdcr_twin.envs.gain_tuning import MTJGainTuningEnv
    from tdcr_twin.robot import load
    from training.evaluation import evaluate_validation
    from training.tune_compliance import PlantSet, set_cost

    env = MTJGainTuningEnv("default", "pcc", law="compliance", action_map="log_residual", observation="scaled")
    path = save_actor(tmp_path / "a.npz", [(np.ones((4, 12)), np.zeros(4)), (np.zeros((9, 4)), np.zeros(9))],
                      env.actor_config())
    got = evaluate_validation(path, "default", 1, 1)
    robot = load("default")
    want = set_cost(robot, compliance_params(), lambda k: FixedGains(compliance_gains("default", "pcc")),
                    PlantSet(robot, "pcc", 1, 1), training_paths(robot, np.random.default_rng(1), 1))
    assert got["runs"] == 1 and got["mean_m"] == pytest.approx(want, rel=1e-9)
    # with the margin: the baselines' candidate cost of the same gains (the worse of nominal and x1.5)
    from tdcr_twin.control import ScaledGains
    from training.tune_compliance import candidate_cost

    fixed = FixedGains(compliance_gains("default", "pcc"))
    got = evaluate_validation(path, "default", 1, 1, margin=True)
    want_margin = candidate_cost(robot, compliance_params(), lambda k: ScaledGains(fixed, k), PlantSet(robot, "pcc", 1, 1),
                                 training_paths(robot, np.random.default_rng(1), 1))
    assert got["mean_m"] == pytest.approx(want_margin, rel=1e-9) and got["nominal_m"] == pytest.approx(want, rel=1e-9)
    assert got["mean_m"] == max(got["nominal_m"], got["margin_m"])
