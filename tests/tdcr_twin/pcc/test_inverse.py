"""Inverse statics reachability (workspace.reach, trajectories.check_reachable): a reachable
point must never be refused. Every test point is the tip of a PCC equilibrium under tensions
within the working limit, so it is reachable by construction; an acceptance is checked by
solving the statics under the returned tensions."""

import numpy as np
import pytest

from tdcr_twin.tasks.benchmark import benchmark_targets, equilibrium_moves
from tdcr_twin.robot import preset
from tdcr_twin.pcc.statics import PCCStatics
from tdcr_twin.tasks.trajectories import Trajectory, UnreachablePathError, check_reachable
from tdcr_twin.pcc.sampling import random_tension_sets
from tdcr_twin.pcc.inverse import reach

# Tension sets whose tips the previous reach (4 pure-moment starts, run to convergence)
# refused at tol 1e-3 m with tensions <= 147 N: local minima of the least squares.
OLD_REFUSALS = [
    ("default", [3.5569, 2.7515, 3.2441, 3.8247, 1.8877, 3.2178]),  # nearly straight, all slack-ish
    ("default", [2.6743, 50.0446, 20.3547, 18.3521, 10.7038, 4.2124]),
    ("long", [2.6743, 39.9737, 16.5959, 15.346, 9.3237, 4.2124]),
    ("long", [10.934, 7.4095, 77.3245, 18.7214, 34.9595, 12.0428]),
]


@pytest.fixture(scope="module")
def solvers():
    return {name: PCCStatics(preset(name)) for name in ("default", "long")}


def assert_reaches(solver, tip, out, tol_m):
    assert out is not None, f"reachable tip {np.round(tip, 4)} refused"
    limit = solver.robot.tendons.working_limit_n
    assert out.tensions_n.min() >= 0 and out.tensions_n.max() <= limit + 1e-9
    again = solver.solve(out.tensions_n)  # the answer is a real equilibrium at the target
    assert np.linalg.norm(again.tip_m - tip) <= tol_m + 1e-6


@pytest.mark.parametrize("name,tensions", OLD_REFUSALS)
def test_tips_the_old_search_refused_are_accepted(solvers, name, tensions):
    solver = solvers[name]
    tip = solver.solve(np.array(tensions)).tip_m
    out = reach(solver, tip, max_tension_n=solver.robot.tendons.working_limit_n, tol_m=1e-3)
    assert_reaches(solver, tip, out, 1e-3)


@pytest.mark.parametrize("name", ["default", "long"])
def test_seeded_equilibrium_tips_of_every_kind_are_accepted(solvers, name):
    """Deep single bends, S-shapes, both segments, distal only, general: two of each."""
    solver = solvers[name]
    targets = benchmark_targets(solver.robot, np.random.default_rng(41), 10)
    assert {t.kind for t in targets} == {"single", "s_shape", "same_way", "distal", "general"}
    for t in targets:
        out = reach(solver, t.tip_m, max_tension_n=solver.robot.tendons.working_limit_n, tol_m=1e-4)
        assert_reaches(solver, t.tip_m, out, 1e-4)


@pytest.mark.parametrize("name", ["default", "long"])
def test_tips_of_random_tension_sets_up_to_the_working_limit_are_accepted(solvers, name):
    """pcc.sampling.random_tension_sets: bends of up to pi/2 per segment with pretension, distal
    only, single tendons; clipped to the working limit (these reach 100 N and more)."""
    solver = solvers[name]
    limit = solver.robot.tendons.working_limit_n
    checked = 0
    for ts in random_tension_sets(solver.robot, np.random.default_rng(107), 12, max_bend_rad=np.pi / 2):
        shape = solver.solve(ts.tensions_n)
        if shape.disk_positions_m[1:, 2].min() <= 0:
            continue  # curled through the base plane
        checked += 1
        out = reach(solver, shape.tip_m, max_tension_n=limit, tol_m=1e-3)
        assert_reaches(solver, shape.tip_m, out, 1e-3)
    assert checked >= 8


def test_points_out_of_reach_are_refused(solvers):
    long, default = solvers["long"], solvers["default"]
    assert reach(long, [0.0, 0.0, 0.6], max_tension_n=147) is None  # beyond the 0.508 m arm
    assert reach(default, [0.3, 0.0, 0.3], max_tension_n=147) is None  # 0.42 m from the base, arm 0.40 m
    # Inside the arm's length, but shortening the arm along its axis needs an S-shape far
    # above 10 N.
    assert reach(default, [0.0, 0.0, 0.39], max_tension_n=10.0, tol_m=1e-3) is None


def test_path_check_continues_along_a_path_of_equilibria(solvers):
    """Moves between the equilibria of hard tension sets (S-shape, deep single bend) stay
    reachable; check_reachable accepts them and returns tensions that reach every sample."""
    solver = solvers["default"]
    robot = solver.robot
    targets = benchmark_targets(robot, np.random.default_rng(3), 2, kinds=("s_shape", "single"))
    traj = equilibrium_moves(robot, [np.zeros(6)] + [t.tensions_n for t in targets], move_s=1.0, dwell_s=0.2,
                             statics=solver)
    T = check_reachable(traj, solver, max_tension_n=robot.tendons.working_limit_n, samples=9)
    assert T.shape == (9, robot.n_tendons)
    ts = np.linspace(0, traj.duration_s, 9)
    for p, Ti in zip(traj.position(ts), T):
        assert np.linalg.norm(solver.solve(Ti).tip_m - p) <= 1e-3 + 1e-6


def test_path_check_refuses_from_the_first_sample_out_of_reach(solvers):
    solver = solvers["default"]
    out = Trajectory("out", 1.0, lambda t: np.stack([0.2 + 0.3 * t, 0 * t, 0 * t + 0.3], axis=1),
                     lambda t: np.stack([0 * t + 0.3, 0 * t, 0 * t], axis=1))
    with pytest.raises(UnreachablePathError) as exc:
        check_reachable(out, solver, max_tension_n=147, samples=5)
    assert exc.value.time_s == pytest.approx(0.25)  # (0.275, 0, 0.3) is 0.407 m from the base, arm 0.40 m
