"""pcc/sampling.py: the seeded tension sets over the operating range, kind by kind (module
docstring): bends with pretension, the distal tendons alone, one tendon alone; within the
working limit, and the same sets for the same seed."""

import numpy as np
import pytest

from tdcr_twin.pcc.inverse import tensions_for_bending
from tdcr_twin.pcc.sampling import random_tension_sets
from tdcr_twin.robot import preset


@pytest.mark.parametrize("name", ["default", "long"])
def test_each_kind_is_what_its_name_says_and_stays_within_the_working_limit(name):
    robot = preset(name)
    sets = random_tension_sets(robot, np.random.default_rng(3), 40, max_bend_rad=1.0)
    wl, seg = robot.tendons.working_limit_n, robot.tendon_segment
    assert [s.kind for s in sets[:8]] == ["bend", "bend", "distal", "single"] * 2
    for s in sets:
        assert s.tensions_n.shape == (robot.n_tendons,) and np.all(s.tensions_n >= 0) and np.all(s.tensions_n <= wl)
        if s.kind == "distal":
            assert np.all(s.tensions_n[seg != robot.n_segments - 1] == 0) and np.any(s.tensions_n > 0)
        elif s.kind == "single":
            assert np.count_nonzero(s.tensions_n) <= 1
    # a bend's tensions are the pure-moment ones plus a common mode per segment
    bend = next(s for s in sets if s.kind == "bend" and s.tensions_n.max() < wl)
    for k in range(robot.n_segments):
        t = bend.tensions_n[seg == k]
        assert t.min() <= 0.1 * wl + 1e-9  # the pure-moment part leaves one tendon slack
    assert tensions_for_bending(robot, np.zeros((robot.n_segments, 2))) == pytest.approx(0)


def test_the_same_seed_gives_the_same_sets():
    robot = preset("default")
    a = random_tension_sets(robot, np.random.default_rng(7), 12)
    b = random_tension_sets(robot, np.random.default_rng(7), 12)
    c = random_tension_sets(robot, np.random.default_rng(8), 12)
    assert all(x.kind == y.kind and np.array_equal(x.tensions_n, y.tensions_n) for x, y in zip(a, b))
    assert any(not np.array_equal(x.tensions_n, y.tensions_n) for x, y in zip(a, c))
