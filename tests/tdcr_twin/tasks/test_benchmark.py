"""The workspace benchmark (tdcr_twin.tasks.benchmark): targets are PCC equilibria, seeded; paths
reachable, with analytic velocities at the drawn speeds; a hold run of the compliance law;
the workspace picture; training paths that are neither the paper's nor the benchmark's paths
and carry their ripple."""

import re

import numpy as np
import pytest

from tdcr_twin.tasks.benchmark import (CONTROLLER_SPECS, MAX_TARGET_TENSION_N, TARGET_KINDS, benchmark_paths,
                                 benchmark_targets, hold_run, plot_workspace, training_paths)
from tdcr_twin.robot import preset
from tdcr_twin.pcc.statics import PCCStatics
from tdcr_twin.tasks.trajectories import check_reachable, eq15, eq17

SLOTS = (("helix", "fast", "high"), ("lissajous", "slow", "low"))  # two of the twelve, to keep it quick


@pytest.fixture(scope="module")
def robot():
    return preset("default")


@pytest.fixture(scope="module")
def targets(robot):
    return benchmark_targets(robot, np.random.default_rng(5), 10)


@pytest.fixture(scope="module")
def paths(robot):
    return benchmark_paths(robot, np.random.default_rng(0), slots=SLOTS)


@pytest.fixture(scope="module")
def training(robot):
    return training_paths(robot, np.random.default_rng(0), 3)  # the benchmark's seed: other draws


def sampled(traj, t):
    return traj.position(np.clip(t, 0.0, traj.duration_s))


def test_targets_are_pcc_equilibria_within_the_tension_range(robot, targets):
    solver = PCCStatics(robot)
    L = robot.total_length_m
    assert [t.kind for t in targets] == [TARGET_KINDS[k % 5] for k in range(10)]
    for t in targets:
        assert 0 <= t.tensions_n.min() and t.tensions_n.max() <= MAX_TARGET_TENSION_N
        np.testing.assert_allclose(solver.solve(t.tensions_n).tip_m, t.tip_m, atol=1e-9)
        assert t.tip_m[2] >= 0.15 * L and np.linalg.norm(t.tip_m) <= L
    tips = np.array([t.tip_m for t in targets])
    azimuth = np.arctan2(tips[:, 1], tips[:, 0])
    assert np.ptp(tips[:, 2]) > 0.3 * L  # every height, from near the top to deep curls
    assert np.ptp(np.unwrap(np.sort(azimuth))) > np.pi  # more than one side
    single = [t for t in targets if t.kind == "single"]
    assert all(np.count_nonzero(t.tensions_n) == 1 for t in single)


def test_same_seed_same_targets_and_paths(robot, targets, paths):
    again = benchmark_targets(robot, np.random.default_rng(5), 10)
    for a, b in zip(targets, again):
        assert a.kind == b.kind
        np.testing.assert_array_equal(a.tensions_n, b.tensions_n)
    other = benchmark_targets(robot, np.random.default_rng(6), 10)
    assert not np.allclose(targets[0].tip_m, other[0].tip_m)
    t = np.linspace(0, 5, 50)
    for a, b in zip(paths, benchmark_paths(robot, np.random.default_rng(0), slots=SLOTS)):
        assert a.name == b.name and a.duration_s == b.duration_s
        np.testing.assert_array_equal(sampled(a, t), sampled(b, t))


def test_paths_are_reachable_with_analytic_velocities_at_the_drawn_speed(robot, paths):
    assert [p.name for p in paths] == ["helix-fast-high", "lissajous-slow-low"]
    solver = PCCStatics(robot)
    for p, (lo, hi) in zip(paths, ((0.15, 0.3), (0.02, 0.06))):
        check_reachable(p, solver, max_tension_n=MAX_TARGET_TENSION_N, samples=11)  # other samples than the generator's
        t = np.linspace(0, p.duration_s, 4001)
        pos, vel = p.sample(t)
        np.testing.assert_allclose(np.gradient(pos, t, axis=0)[2:-2], vel[2:-2], atol=1e-4 * np.abs(vel).max())
        speed = np.linalg.norm(vel, axis=1).mean()
        assert lo * 0.95 <= speed <= hi * 1.05, (p.name, speed)


def test_the_compliance_law_holds_a_deep_single_bend_on_the_pcc_plant(robot, targets):
    deep = max((t for t in targets if t.kind == "single"), key=lambda t: t.tensions_n.max())
    spec = CONTROLLER_SPECS["fixed-compliance"]
    r = hold_run(robot, spec, "pcc", None, deep.tip_m)
    assert r["held"] and r["tracked"], r
    assert r["final_error_m"] <= 2e-3 and 0 < r["settling_s"] <= 7.0
    other = targets[1].tip_m
    r = hold_run(robot, spec, "pcc", other, deep.tip_m)
    assert r["held"] and r["start_error_m"] < 2e-3, r


def test_workspace_picture_is_written(tmp_path, targets):
    results = [{"controller": c, "plant": "pcc", "target_m": t.tip_m.tolist(), "arm_length_m": 0.4,
                "final_error_m": e} for c in ("fixed", "fixed-compliance")
               for t, e in zip(targets, [1e-4, 5e-3, float("inf")] * 4)]
    path = tmp_path / "workspace.png"
    plot_workspace(results, path, title="test")
    assert path.stat().st_size > 20_000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def lockin_amplitude_m(traj, rate_rad_s) -> float:
    """Amplitude [m] of the sinusoid at rate_rad_s in the path's position (Hann-windowed)."""
    t = np.arange(0, traj.duration_s, 0.005)
    p = traj.position(t)
    w = np.hanning(len(t))[:, None]
    c = 2 * (w * (p - p.mean(axis=0)) * np.exp(-1j * rate_rad_s * t)[:, None]).sum(axis=0) / w.sum()
    return float(np.linalg.norm(np.abs(c)))


def test_training_paths_are_new_paths_with_ripple_content(robot, paths, training):
    assert [re.sub(r"-ripple.*", "", p.name) for p in training] == ["train-00-moves", "train-01-moves+ripple",
                                                                    "train-02-loop"]
    first = benchmark_paths(robot, np.random.default_rng(0), slots=(("ellipse", "slow", "high"),))
    others = [eq15(), eq17(), *paths, *first]
    t = np.linspace(0, 6, 121)
    for p in training:
        for q in others:
            assert np.abs(sampled(p, t) - sampled(q, t)).max() > 0.01, (p.name, q.name)
    rippled = [p for p in training if "ripple" in p.name]
    assert len(rippled) == 2  # moves+ripple, and the first loop
    for p in rippled:
        amp_mm, rate = map(float, re.search(r"ripple-([\d.]+)mm-([\d.]+)rad_s", p.name).groups())
        assert 5 <= amp_mm <= 20 and 5 <= rate <= 20
        assert lockin_amplitude_m(p, rate) == pytest.approx(amp_mm * 1e-3, rel=0.1)
        assert lockin_amplitude_m(training[0], rate) < 0.1 * amp_mm * 1e-3  # the plain moves have no such line
    solver = PCCStatics(robot)
    check_reachable(training[1], solver, max_tension_n=MAX_TARGET_TENSION_N, samples=13)
    again = training_paths(robot, np.random.default_rng(0), 1)[0]
    np.testing.assert_array_equal(sampled(again, t), sampled(training[0], t))
