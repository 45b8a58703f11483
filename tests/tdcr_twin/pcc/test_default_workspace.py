"""The built-in arms are dimensioned so that the paper's paths are reachable with tensions of at
most half the load-cell range (147 N), on the PCC model under gravity: eq. 15 on ``default``
(gentle bends) and on ``long`` (an S-curl), eq. 17 on ``long``; eq. 17 is out of ``default``'s
reach (0.503 m from the base, the arm is 0.40 m long)."""

import numpy as np
import pytest

from tdcr_twin.robot import preset
from tdcr_twin.pcc.statics import PCCStatics
from tdcr_twin.tasks.trajectories import eq15_path, eq17_circle, linsmf
from tdcr_twin.pcc.inverse import reach

HALF_LOAD_CELL_N = 294.0 / 2


@pytest.fixture(scope="module")
def solvers():
    return {name: PCCStatics(preset(name)) for name in ("default", "long")}


def test_paths_are_the_papers():
    p = eq15_path([0.0, np.pi / 2])
    np.testing.assert_allclose(p[0], [0, 0, 0.4])
    x = 0.2 + 0.025 * np.cos(7 * np.pi)
    np.testing.assert_allclose(p[1], [x, 0, 0.2 * (np.sqrt(0.16 - x * x) - 0.25) / 0.15 + 0.2], atol=1e-15)
    c = eq17_circle(np.linspace(0, 20 * np.pi, 7))
    np.testing.assert_allclose(np.hypot(c[:, 0], c[:, 1]), 0.15)
    np.testing.assert_allclose(c[:, 2], 0.48)
    np.testing.assert_allclose(linsmf([0.2, 0.25, 0.325, 0.4, 0.5], 0.25, 0.4), [0, 0, 0.5, 1, 1])


@pytest.mark.parametrize(
    "robot, name, points",
    [
        ("default", "eq15", eq15_path(np.linspace(0, np.pi, 7))),  # t -> t + pi mirrors x, and so does the arm
        ("long", "eq15", eq15_path(np.linspace(0, np.pi, 4))),
        ("long", "eq17", eq17_circle(np.linspace(0, 20 * np.pi, 4, endpoint=False))),
    ],
)
def test_reference_paths_reachable_within_half_the_load_cell_range(solvers, robot, name, points):
    solver = solvers[robot]
    worst = 0.0
    for p in points:
        out = reach(solver, p, max_tension_n=HALF_LOAD_CELL_N)
        assert out is not None, f"{name}: {p} not reachable with tensions <= {HALF_LOAD_CELL_N} N"
        assert out.tip_error_m <= 1e-4
        assert out.statics.residual_nm <= 1e-9
        worst = max(worst, out.tensions_n.max())
    assert worst <= HALF_LOAD_CELL_N


def test_a_point_beyond_the_arm_is_not_reachable(solvers):
    assert reach(solvers["long"], [0.0, 0.0, 0.6], max_tension_n=HALF_LOAD_CELL_N) is None
    assert reach(solvers["default"], [0.15, 0.0, 0.48], max_tension_n=HALF_LOAD_CELL_N) is None  # eq. 17
