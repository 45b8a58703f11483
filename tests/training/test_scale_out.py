"""Scale-out training: experience from Ray actors and worker processes (TorchRL's RayCollector
and MultiSyncCollector), the learner and the replay buffer in the test process; the missing
optional extra named; a Ray Tune sweep that resumes.

The Ray instance is local (2 logical CPUs, one per worker), started once for the file."""

import copy
import csv
import json
import sys

import pytest
import torch

from training.factories import (WorkerCollector, make_env, make_exploration, make_networks, make_replay_buffer,
                                make_updater)
from training.collectors import make_collector, require_ray
from training.config import DEFAULT_CONFIG
from training.train_ddpg import main

TINY = ["--set", "env.plant=\"pcc\"", "--set", "collector.total_frames=400", "--set", "collector.frames_per_batch=100",
        "--set", "collector.init_random_frames=100", "--set", "eval.every_episodes=100",
        "--set", "eval.duration_s=0.5", "--set", "ddpg.batch_size=16"]


@pytest.fixture(scope="module")
def ray_local():
    ray = require_ray()
    ray.init(num_cpus=2, include_dashboard=False)
    yield ray
    ray.shutdown()


@pytest.fixture
def torch_threads():
    """``torch_threads(n)`` sets this process's torch thread count for the test (the learner's,
    and the local collector's policy's); the count before is restored afterwards."""
    before = torch.get_num_threads()
    yield torch.set_num_threads
    torch.set_num_threads(before)


def learner(seed: int = 0, sigma_end: float = 0.05, annealing_frames: int = 1000):
    """Environment (for specs), actor, exploration and its noise, as train_ddpg.py makes them."""
    torch.manual_seed(seed)
    env = make_env({"plant": "pcc"}, seed=seed)
    actor, critic = make_networks(env)
    explore, noise = make_exploration(actor, env, {"kind": "gaussian", "sigma_init": 0.3, "sigma_end": sigma_end,
                                                   "annealing_frames": annealing_frames})
    return env, actor, critic, explore, noise


def tiny_config(backend: str, workers: int, frames_per_batch: int) -> dict:
    cfg = copy.deepcopy(DEFAULT_CONFIG)
    cfg["env"]["plant"] = "pcc"
    cfg["collector"].update(backend=backend, workers=workers, frames_per_batch=frames_per_batch)
    return cfg


def structure(obj):
    """The shape of a checkpoint: nested keys, tensor dtypes and shapes, types of other leaves."""
    if isinstance(obj, dict):
        return {k: structure(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [type(obj).__name__, len(obj)] + [structure(v) for v in obj]
    if isinstance(obj, torch.Tensor):
        return ("tensor", str(obj.dtype), tuple(obj.shape))
    if hasattr(obj, "keys") and hasattr(obj, "items"):  # TensorDict
        return {k: structure(v) for k, v in obj.items()}
    return type(obj).__name__


def test_ray_workers_act_with_the_pushed_weights_and_collect_what_process_workers_collect(ray_local, torch_threads):
    """Two Ray actors: their deterministic actor output (``action_raw``, before the noise) is the
    learner's actor on the observations they saw, before and after a DDPG update pushed to
    them, and after the update it is not the old actor's; the annealed noise (sigma 0) reaches
    them too. Two TorchRL worker processes with the same seed and the same updates collect
    exactly the same frames: both seed worker i's environment and torch generator from the
    run's seed by TorchRL's set_seed chain, and the bit equality rests on set thread counts,
    not on the shell's OMP_NUM_THREADS: every worker runs one thread (``WorkerCollector``,
    ``worker_thread_vars``) and the learner keeps its count behind both backends
    (``LearnerMultiSyncCollector``). The learner runs at 2 threads here, where TorchRL's own
    MultiSyncCollector would drop it to 1 (2 - 2 workers): the updates then rounded differently
    and 45 of the 480 observations of the next batches differed by up to 6e-8."""
    torch_threads(2)
    batches = {}
    for backend in ("ray", "multiprocess"):
        env, actor, critic, explore, noise = learner(sigma_end=0.0, annealing_frames=40)
        updater = make_updater(actor, critic, {**DEFAULT_CONFIG["ddpg"], "lr_actor": 1e-2, "lr_critic": 1e-2})
        rb = make_replay_buffer(1000, 32)
        collector = make_collector(tiny_config(backend, 2, 40), explore, total_frames=120, random_frames=0, seed=5)
        mlp, squash = actor[0].module, actor[1]
        got, old_mlp = [], None
        for i, batch in enumerate(collector):
            got.append(batch.clone())
            assert batch.shape == (2, 20)
            with torch.no_grad():
                torch.testing.assert_close(batch["action_raw"], mlp(batch["observation"]), rtol=1e-5, atol=1e-6)
                if old_mlp is not None:
                    assert (batch["action_raw"] - old_mlp(batch["observation"])).abs().max() > 1e-3
                if i == 2:  # the noise annealed to sigma 0 on the learner: actions are the actor's
                    torch.testing.assert_close(batch["action"], squash(batch.select("action_raw").clone())["action"])
            rb.extend(batch.reshape(-1))
            old_mlp = copy.deepcopy(mlp)
            for _ in range(20):
                updater.update(rb.sample())
            noise.step(batch.numel())
            collector.update_policy_weights_()
        collector.shutdown()
        assert torch.get_num_threads() == 2, backend  # the learner's count, through the run and the shutdown
        assert not torch.equal(got[0]["observation"][0], got[0]["observation"][1])  # two seeds, two streams
        batches[backend] = got
    for a, b in zip(batches["ray"], batches["multiprocess"], strict=True):
        for key in ("observation", "action", ("next", "reward"), ("next", "done")):
            torch.testing.assert_close(a[key], b[key], rtol=0, atol=0)


def test_ray_training_runs_and_writes_the_checkpoint_of_a_local_run(ray_local, tmp_path):
    """train_ddpg.py --collector ray --workers 2: four collection rounds with updates in between,
    every episode logged, and a checkpoint with the keys, tensor shapes and types of a local
    run's (so --resume and ship_policy.py read either); and the same run on worker processes
    gives the same episodes and bit for bit the same weights, as both run every worker at one
    thread and the learner at the config's ``threads`` (1)."""
    local, remote = tmp_path / "local", tmp_path / "ray"
    assert main(["--out", str(local), "--no-progress", *TINY]) == 0
    assert main(["--out", str(remote), "--no-progress", "--collector", "ray", "--workers", "2", *TINY]) == 0
    s_local = json.loads((local / "summary.json").read_text())
    s_ray = json.loads((remote / "summary.json").read_text())
    assert s_ray["frames"] == s_local["frames"] == 400 and s_ray["updates"] == s_local["updates"] == 300
    rows = list(csv.DictReader(open(remote / "log.csv")))
    assert json.loads((remote / "config.json").read_text())["collector"]["backend"] == "ray"
    ck_local = torch.load(local / "checkpoint.pt", weights_only=False)
    ck_ray = torch.load(remote / "checkpoint.pt", weights_only=False)
    assert structure(ck_ray) == structure(ck_local)
    assert ck_ray["state"]["frames"] == 400
    stored = ck_ray["replay_buffer"]["_storage"]["_storage"]
    done = stored["next.done"][:400]
    assert s_ray["episodes"] == len(rows) == int(done.sum()) >= 2  # every episode the workers ended, logged once
    assert sum(int(r["steps"]) for r in rows) <= 400
    for name in ("actor_best.npz", "training.png", "eval.csv"):
        assert (remote / name).exists()
    # The same run on two worker processes: the same episodes and the same learned weights, over
    # the random-action phase and the annealed noise (pushed every round, also without updates).
    procs = tmp_path / "mp"
    assert main(["--out", str(procs), "--no-progress", "--collector", "multiprocess", "--workers", "2", *TINY]) == 0
    cols = ("episode", "frames", "return", "steps")
    assert [[r[c] for c in cols] for r in csv.DictReader(open(procs / "log.csv"))] == [[r[c] for c in cols]
                                                                                     for r in rows]
    ck_mp = torch.load(procs / "checkpoint.pt", weights_only=False)
    for k, v in ck_ray["updater"]["actor"].items():
        assert torch.equal(v, ck_mp["updater"]["actor"][k]), k


def test_multiprocess_worker_collects_what_the_local_collector_collects_for_a_seed(torch_threads):
    """What TorchRL guarantees: MultiSyncCollector.set_seed(s) seeds its worker's environment and
    torch generator with s, so one worker process gives, frame for frame (random frames,
    exploration noise, a weight change pushed between batches), what the local collector gives
    on an environment seeded s with torch seeded s, when the local policy runs at the worker's
    one thread (set here: bit equality of the actor's products is only guaranteed at equal
    thread counts). Whole training runs are not compared: there
    the local run's exploration noise and the learner's replay sampling draw from one torch
    generator, while a worker owns its own, so the two runs diverge after the first update."""
    torch_threads(WorkerCollector.threads)
    out = {}
    for backend in ("multiprocess", "local"):
        env, actor, critic, explore, noise = learner()
        cfg = tiny_config(backend, 1, 20)
        if backend == "local":
            env = make_env(cfg["env"])
            env.set_seed(11)
        collector = make_collector(cfg, explore, total_frames=80, random_frames=20, seed=11, env=env)
        if backend == "local":
            torch.manual_seed(11)  # after the collector is built (that draws from torch), as a worker's set_seed
        got = []
        for batch in collector:
            got.append(batch.clone())
            with torch.no_grad():
                for p in actor.parameters():
                    p.mul_(1.3)  # a deterministic "update"
            noise.step(batch.numel())
            collector.update_policy_weights_()  # a no-op for the local collector: it holds the policy itself
        collector.shutdown()
        out[backend] = got
    assert len(out["local"]) == len(out["multiprocess"]) == 4
    for a, b in zip(out["local"], out["multiprocess"], strict=True):
        b = b.reshape(-1)
        for key in ("observation", "action", ("next", "reward"), ("next", "observation")):
            torch.testing.assert_close(a[key], b[key], rtol=0, atol=0)


def test_missing_ray_names_the_extra(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    with pytest.raises(ImportError, match=r"pip install -e '\.\[ray\]'"):
        require_ray()
    out = tmp_path / "run"
    with pytest.raises(SystemExit, match=r"\.\[ray\]"):
        main(["--out", str(out), "--no-progress", "--collector", "ray", "--workers", "2", *TINY])
    assert not out.exists()  # refused before anything was written
    from training import sweep

    with pytest.raises(SystemExit, match=r"\.\[ray\]"):
        sweep.main(["--out", str(tmp_path / "sweep"), "--seeds", "0"])


def test_local_collector_refuses_several_workers(tmp_path):
    with pytest.raises(SystemExit, match="--collector multiprocess or ray"):
        main(["--out", str(tmp_path / "x"), "--no-progress", "--collector", "local", "--workers", "2", *TINY])


def test_sweep_on_ray_tune_gathers_one_table_and_plot_and_resumes(ray_local, tmp_path):
    """Two seeds x two randomization ranges (one trial each), tiny training on the PCC plant, the
    transfer table's metric on the nominal twin and one held-out twin over 0.5 s; a restore of
    the finished sweep reruns nothing and gives the same table."""
    from training import sweep

    out = tmp_path / "sweep"
    args = ["--out", str(out), "--seeds", "0", "1", "--ranges", "training={}",
            "--ranges", 'wide={"tendon_friction_n": [0.0, 3.0]}', "--twins", "1", "--eval-duration", "0.5",
            "--set", "env.plant=\"pcc\"", "--set", "collector.total_frames=200",
            "--set", "collector.frames_per_batch=100",
            "--set", "collector.init_random_frames=100", "--set", "eval.every_episodes=100",
            "--set", "eval.duration_s=0.5", "--set", "ddpg.batch_size=16"]
    assert sweep.main(args) == 0
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert len(rows) == 4 and {r["status"] for r in rows} == {"done"}
    assert {(r["seed"], r["ranges"]) for r in rows} == {("0", "training"), ("1", "training"), ("0", "wide"),
                                                        ("1", "wide")}
    for r in rows:
        assert 0 < float(r["nominal_mm"]) < 1e3 and float(r["heldout_worst_mm"]) >= float(r["heldout_mean_mm"]) > 0
        assert int(r["frames"]) == 200
    wide = json.loads((out / "trials" / "seed0_wide" / "config.json").read_text())
    assert wide["env"]["ranges"] == {"tendon_friction_n": [0.0, 3.0]}
    assert (out / "sweep.png").stat().st_size > 10_000
    stamps = {p: p.stat().st_mtime_ns for p in (out / "trials").glob("*/transfer.json")}
    assert len(stamps) == 4
    assert sweep.main(["--out", str(out), "--resume"]) == 0
    assert list(csv.DictReader(open(out / "results.csv"))) == rows
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps  # nothing trained or evaluated again
