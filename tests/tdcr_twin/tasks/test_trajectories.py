"""Reference paths against their closed forms; CSV files; point-to-point moves; reachability."""

import numpy as np
import pytest

from tdcr_twin.robot import preset
from tdcr_twin.pcc.statics import PCCStatics
from tdcr_twin.tasks.trajectories import (
    BUILT_IN,
    UnreachablePathError,
    by_name,
    load,
    check_reachable,
    eq15,
    eq17,
    from_csv,
    point_to_point,
    random_reachable_targets,
)


@pytest.mark.parametrize("make", [eq15, eq17])
def test_velocities_are_the_derivatives_of_the_positions(make):
    traj = make()
    t = np.linspace(0.01, traj.duration_s - 0.01, 997)
    h = 1e-6
    fd = (traj.position(t + h) - traj.position(t - h)) / (2 * h)
    v = traj.velocity(t)
    # eq. 15's z has kinks where linsmf saturates: compare away from them.
    ok = np.all(np.abs(fd - v) < 1e-5, axis=1)
    assert ok.mean() > 0.97
    assert traj.sample(t)[0].shape == (997, 3)


def test_eq17_is_a_circle_and_eq15_starts_above_the_base():
    p = eq17().position(np.linspace(0, 20 * np.pi, 50))
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 1]), 0.15)
    np.testing.assert_allclose(p[:, 2], 0.48)
    np.testing.assert_allclose(eq15().position([0.0])[0], [0, 0, 0.4])
    assert eq15().duration_s == pytest.approx(2 * np.pi) and eq17().duration_s == pytest.approx(20 * np.pi)


@pytest.mark.parametrize("header", [True, False])
def test_csv_path_round_trip(tmp_path, header):
    t = np.linspace(0, 4, 801)  # 5 ms rows: fine enough for the 14 rad/s ripple
    p = eq15().position(t)
    path = tmp_path / "path.csv"
    rows = [f"{a},{x},{y},{z}" for a, (x, y, z) in zip(t, p)]
    path.write_text(("t,x,y,z\n" if header else "") + "\n".join(rows) + "\n")
    traj = from_csv(path)
    assert traj.duration_s == pytest.approx(4.0)
    np.testing.assert_allclose(traj.position(t), p, atol=1e-12)
    mid = (t[:-1] + t[1:]) / 2
    np.testing.assert_allclose(traj.position(mid), (p[:-1] + p[1:]) / 2, atol=1e-12)  # linear
    err = np.abs(traj.velocity(t[5:-5]) - eq15().velocity(t[5:-5]))
    assert np.mean(np.all(err < 0.01, axis=1)) > 0.98  # but at linsmf's kinks


@pytest.mark.parametrize("text, message", [
    ("t,x,y,z\n0,0,0,0.5\n", "at least 2 rows"),
    ("0,0,0,0.5\n1,0,0\n", "expected 4 numbers"),
    ("0,0,0,0.5\n0,0,0,0.4\n", "times must increase"),
    ("0,0,0,0.5\nx,0,0,0.4\n", "expected 4 numbers"),
])
def test_bad_csv_is_refused(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        from_csv(path)


@pytest.mark.parametrize("text, line, column", [
    ("t,x,y,z\n0,0,0,0.5\n\n1,0,nan,0.4\n2,inf,0,0.4\n", 4, "y"),  # header and a blank line counted
    ("0,0,0,0.5\n1,0,0,0.4\n2,0,0,0.3\ninf,-inf,0,0.3\n", 4, "t"),  # the first bad column of the row
    ("0,0,0,0.5\n1,0,0,-nan\n", 2, "z"),
])
def test_a_non_finite_value_is_refused_with_its_line_and_column(tmp_path, text, line, column):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError) as err:
        from_csv(path)
    assert str(err.value).startswith(f"{path}:{line}: non-finite value ")
    assert f"in column {column} " in str(err.value)


def test_times_that_do_not_increase_are_refused_with_their_line(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("# t,x,y,z\n\n0,0,0,0.5\n1,0,0,0.4\n\n1,0,0,0.3\n")  # a header not starting with a letter
    with pytest.raises(ValueError, match=r"bad.csv:6: times must increase strictly \(t = 1 s after 1 s on line 4\)"):
        from_csv(path)


def test_load_knows_the_built_in_paths_and_reads_csv_files(tmp_path, monkeypatch):
    assert set(BUILT_IN) == {"eq15", "eq17"}
    for name, make in (("eq15", eq15), ("eq17", eq17)):
        t = np.linspace(0, make().duration_s, 7)
        np.testing.assert_array_equal(load(name).position(t), make().position(t))
    monkeypatch.chdir(tmp_path)
    (tmp_path / "eq15").write_text("0,0,0,0.4\n1,0,0.1,0.39\n")  # a file named like a built-in: the built-in wins
    assert load("eq15").duration_s == pytest.approx(2 * np.pi)
    assert by_name is load  # the earlier name
    csv = tmp_path / "mine.csv"
    csv.write_text("t,x,y,z\n0,0,0,0.4\n1,0,0.1,0.39\n")
    traj = load(csv)
    assert traj.name == "mine" and traj.duration_s == 1.0
    np.testing.assert_allclose(traj.position([0.5])[0], [0, 0.05, 0.395])
    for missing in ("eq16", str(tmp_path / "nope.csv"), str(tmp_path)):  # a folder is not a file either
        with pytest.raises(ValueError, match=r"is neither a built-in path \(eq15, eq17\) nor an existing file"):
            load(missing)
    (tmp_path / "bad.csv").write_text("0,0,0,0.5\n")
    with pytest.raises(ValueError, match="at least 2 rows"):  # an existing file: from_csv's own messages
        load(tmp_path / "bad.csv")


def test_point_to_point_moves_are_minimum_jerk_between_the_targets():
    P = np.array([[0, 0, 0.5], [0.05, 0, 0.48], [0.05, 0.05, 0.47]])
    traj = point_to_point(P, move_s=2.0, dwell_s=1.0)
    assert traj.duration_s == pytest.approx(6.0)
    np.testing.assert_allclose(traj.position([0.0, 2.0, 3.0, 5.0, 6.0]), P[[0, 1, 1, 2, 2]], atol=1e-12)
    np.testing.assert_allclose(traj.velocity([0.0, 2.0, 2.5, 5.0]), 0, atol=1e-12)
    peak = 1.875 * np.linalg.norm(P[1] - P[0]) / 2.0  # of a minimum-jerk move, at its middle
    assert np.linalg.norm(traj.velocity([1.0])[0]) == pytest.approx(peak)


def test_random_targets_are_reachable_and_seeded():
    robot = preset("rao2021")
    a = random_reachable_targets(robot, np.random.default_rng(3), 4)
    b = random_reachable_targets(robot, np.random.default_rng(3), 4)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (4, 3) and np.all(np.linalg.norm(a, axis=1) < robot.total_length_m + 1e-9)


def test_reachability_check_names_the_first_unreachable_time():
    solver = PCCStatics(preset("long"))
    check_reachable(eq17(), solver, max_tension_n=147, samples=4)  # reachable (bench/studies/workspace.py)
    with pytest.raises(UnreachablePathError, match=r"leaves the workspace at t = 0"):
        check_reachable(eq17(), PCCStatics(preset("default")), max_tension_n=147, samples=4)  # 0.4 m arm
    too_high = point_to_point(np.array([[0.0, 0.0, 0.5], [0.0, 0.0, 0.7]]), move_s=2.0, dwell_s=0.0)
    with pytest.raises(UnreachablePathError, match=r"leaves the workspace at t = ") as exc:
        check_reachable(too_high, solver, max_tension_n=147, samples=5)
    assert 0.0 < exc.value.time_s <= 2.0
