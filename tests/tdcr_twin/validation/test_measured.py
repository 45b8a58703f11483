"""Measured data of the FTDCR v4 / v6 (issue 7, deliverable 3): loader, robot files, replays,
identification.

Tests that need the recordings read them from ``../shared/data/opencr-ftdcr`` relative to the
repository and skip with the reason when it is absent.
"""

from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tdcr_twin.pcc.kinematics import Kinematics
from tdcr_twin.validation.measured import SERVO_ORDER, MeasuredDataError, load_recording, recording_files, tip_rmse
from tdcr_twin.validation.replay import ReplayParameters, fit_replay, play, replay_tips
from tdcr_twin.robot import RobotDescriptionError, load, loads_toml, save_toml, to_dict, from_dict

from tests.shared_data import DATA, missing

ROOT = Path(__file__).resolve().parents[3]
ROBOTS = ("ftdcr_v4", "ftdcr_v6")


@pytest.fixture
def measured_data():
    if not (DATA / "sysid_ftdcr_v4").is_dir():
        missing(DATA, "measured FTDCR data")


needs_data = pytest.mark.usefixtures("measured_data")

# Row counts from the data README.
COUNTS = {"ftdcr_v4": {"train": 1620, "val": 443, "tendon_pull": 134},
          "ftdcr_v6": {"train": 1019, "val": 274, "tendon_pull": 225}}
LENGTH_MM = {"ftdcr_v4": (60.0, 62.5, 64.0), "ftdcr_v6": (100.0, 100.0, 22.0)}


# --- loader ---------------------------------------------------------------------------------
@needs_data
@pytest.mark.parametrize("robot", ROBOTS)
def test_loader_reads_every_file(robot):
    files = recording_files(DATA, robot)
    for kind, path in files.items():
        rec = load_recording(path)
        n = len(rec)
        assert rec.robot == robot
        assert rec.displacements_m.shape == (n, 9) and rec.tip_m.shape == (n, 3) and rec.timestamps_s.shape == (n,)
        if kind in COUNTS[robot]:
            assert n == COUNTS[robot][kind]
        # units: displacements within +-13 mm, the tip at most the robot's length (+ marker) from the base
        assert np.abs(rec.displacements_m).max() < 0.013
        assert np.linalg.norm(rec.tip_m, axis=1).max() < sum(LENGTH_MM[robot]) * 1e-3 + 0.02
    # keypoints = train + val, in time order
    kp, tr, va = (load_recording(files[k]) for k in ("keypoints", "train", "val"))
    assert len(kp) == len(tr) + len(va)
    assert np.all(np.diff(kp.timestamps_s) >= 0)


@needs_data
@pytest.mark.parametrize("robot", ROBOTS)
def test_tendon_order_matches_the_pull_labels(robot):
    """In the single-tendon pulls (tendon{k}_id{servo}), column k of the tendon-ordered
    displacements is the one pulled above the others, in at least 3/4 of the rows (at the
    start of a pull the previous tendon is still on its way back, or all are at zero)."""
    rec = load_recording(recording_files(DATA, robot)["tendon_pull"])
    hits, rows = np.zeros(9), np.zeros(9)
    for label, d in zip(rec.labels, rec.displacements_m, strict=True):
        k, servo = map(int, re.search(r"tendon(\d+)_id(\d+)", label).groups())
        assert rec.servo_ids[k] == servo == SERVO_ORDER[robot][k]
        rows[k] += 1
        hits[k] += int(np.argmax(d)) == k
    assert np.all(rows > 5)
    assert np.all(hits >= 0.75 * rows), (hits, rows)


HEADER = "timestamp,pattern_label," + ",".join(f"servo_{s}_mm" for s in SERVO_ORDER["ftdcr_v4"]) + ",tip_x,tip_y,tip_z"
GOOD = "1778538602.5,rep1_x," + ",".join(["0.5"] * 9) + ",-2.0,9.0,187.9"


def _write(tmp_path, lines, name="rec.csv"):
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return p


def test_loader_converts_units_and_order(tmp_path):
    servos = SERVO_ORDER["ftdcr_v6"]
    shuffled = list(reversed(servos))  # columns in another order than the tendons
    header = "timestamp,pattern_label," + ",".join(f"servo_{s}_mm" for s in shuffled) + ",tip_x,tip_y,tip_z"
    values = {s: float(i) for i, s in enumerate(servos)}  # tendon i's servo commands i mm
    line = "1.0,lbl," + ",".join(str(values[s]) for s in shuffled) + ",1,2,3"
    rec = load_recording(_write(tmp_path, [header, line]))
    assert rec.robot == "ftdcr_v6"
    np.testing.assert_allclose(rec.displacements_m[0], np.arange(9) * 1e-3)
    np.testing.assert_allclose(rec.tip_m[0], [1e-3, 2e-3, 3e-3])
    assert rec.labels == ("lbl",)


@pytest.mark.parametrize("bad, what", [
    (GOOD + ",7", "has 15 columns"),
    (GOOD.replace("0.5", "abc", 1), "'abc' is not a number"),
    (GOOD.replace("0.5", "nan", 1), "not finite"),
    (GOOD.replace("187.9", "inf"), "not finite"),
    ("1.0,lbl,1,2", "has 4 columns"),
])
def test_loader_refuses_malformed_rows_with_the_row_number(tmp_path, bad, what):
    path = _write(tmp_path, [HEADER, GOOD, GOOD, bad, GOOD])
    with pytest.raises(MeasuredDataError) as exc:
        load_recording(path)
    msg = str(exc.value)
    assert str(path) in msg and "row 4" in msg and what in msg


def test_loader_refuses_a_header_without_required_columns(tmp_path):
    path = _write(tmp_path, [HEADER.replace(",tip_z", ""), GOOD[: GOOD.rindex(",")]])
    with pytest.raises(MeasuredDataError, match=r"row 1 \(header\) lacks the column\(s\) \['tip_z'\]"):
        load_recording(path)
    path = _write(tmp_path, [HEADER.replace("servo_7_mm", "servo_77_mm"), GOOD], "unknown.csv")
    with pytest.raises(MeasuredDataError, match="match no known robot"):
        load_recording(path)
    with pytest.raises(MeasuredDataError, match="no data rows"):
        load_recording(_write(tmp_path, [HEADER], "empty.csv"))


def test_tip_rmse_removes_the_mean_offset():
    rng = np.random.default_rng(0)
    measured = rng.normal(size=(50, 3))
    noise = rng.normal(scale=0.01, size=(50, 3))
    s = tip_rmse(measured + [1.0, 2.0, 2.0] + noise, measured, 2.0)
    assert s.rmse_raw_m == pytest.approx(3.0, abs=0.01)
    assert s.rmse_centered_m == pytest.approx(float(np.sqrt(np.mean(np.sum((noise - noise.mean(0)) ** 2, 1)))))
    assert s.centered_pct == pytest.approx(50.0 * s.rmse_centered_m)


# --- robot descriptions ---------------------------------------------------------------------
@pytest.mark.parametrize("robot", ROBOTS)
def test_robot_toml_round_trip_and_contents(robot, tmp_path):
    r = load(ROOT / "robots" / f"{robot}.toml")
    assert r.n_segments == 3 and r.n_tendons == 9
    assert [s.length_m * 1e3 for s in r.segments] == pytest.approx(LENGTH_MM[robot])
    assert all(s.pitch_radius_m == pytest.approx(4.5e-3) for s in r.segments)
    assert r.backbone.outer_radius_m == pytest.approx(0.5e-3)
    save_toml(r, tmp_path / "copy.toml")
    assert load(tmp_path / "copy.toml") == r
    # the generic layer handles 3 x 3: tendons 7-9 end at the tip disk, lengths = spanned segments
    kin = Kinematics(r)
    np.testing.assert_allclose(kin.straight_lengths_m, np.repeat(np.cumsum(LENGTH_MM[robot]) * 1e-3, 3))
    assert list(r.tendon_end_disk[-3:]) == [r.n_disks] * 3


def test_robot_toml_validation_names_the_segment():
    d = to_dict(load(ROOT / "robots" / "ftdcr_v4.toml"))
    d["segments"][2]["pitch_radius_m"] = 0.01  # beyond the 7 mm disk
    with pytest.raises(RobotDescriptionError, match="segment 3: pitch_radius_m"):
        from_dict(d)
    text = (ROOT / "robots" / "ftdcr_v6.toml").read_text().replace("n_disks = 2", "n_disks = 0")
    with pytest.raises(RobotDescriptionError, match="segment 3: n_disks must be an integer >= 1"):
        loads_toml(text)


# --- replays --------------------------------------------------------------------------------
@needs_data
@pytest.mark.parametrize("robot", ROBOTS)
def test_replay_of_a_few_rows_gives_finite_tips(robot):
    r = load(ROOT / "robots" / f"{robot}.toml")
    rec = load_recording(recording_files(DATA, robot)["val"]).subset(slice(0, 6))
    tips = {m: replay_tips(r, rec.displacements_m, ReplayParameters(), m) for m in ("pcc_kinematic", "pcc_spring",
                                                                                    "twin")}
    for m, t in tips.items():
        assert t.shape == (6, 3) and np.all(np.isfinite(t)), m
        # within a few cm of the measurement (after the mean offset): the models are not random
        e = t - rec.tip_m
        assert np.abs(e - e.mean(0)).max() < 0.05, m
    # the twin and the spring-PCC model are the same physics (up to discretization and gravity)
    assert np.abs(tips["twin"] - tips["pcc_spring"]).max() < 0.01


def test_pcc_spring_single_tendon_closed_form():
    """One segment, one tendon pulled by d, the others slack: the tendon stretches by
    e = d - r theta and E I theta / s = k e r, so theta = k r d / (E I / s + k r^2), in the
    tendon's plane; and the straight arm stays straight with every tendon released."""
    r = load(ROOT / "robots" / "ftdcr_v4.toml")
    d = {"segments": [to_dict(r)["segments"][0]]}
    one = from_dict({**to_dict(r), **d})
    p = ReplayParameters(length_offsets_m=(0.0,) * 3, angle_offsets_deg=(0.0,), tendon_angle_offsets_deg=(0.0,) * 3,
                         backlash_m=(0.0,), displacement_gains=(1.0,) * 3, segment_stiffness_scales=(1.0,),
                         tip_extension_m=0.0, marker_offset_m=(0, 0, 0))
    pull = 2e-3
    tips = replay_tips(one, [[pull, -1e-3, -1e-3], [-1e-3, -1e-3, -1e-3]], p, "pcc_spring")
    seg = one.segments[0]
    ei, k, rad = one.backbone.bending_stiffness_nm2, p.series_stiffness_n_m, seg.pitch_radius_m
    theta = k * rad * pull / (ei / seg.length_m + k * rad**2)
    a = seg.tendon_angles_rad[0]
    s = seg.length_m
    expected = s / theta * np.array([(1 - math.cos(theta)) * math.cos(a), (1 - math.cos(theta)) * math.sin(a),
                                     math.sin(theta)])
    np.testing.assert_allclose(tips[0], expected, atol=1e-9)
    np.testing.assert_allclose(tips[1], [0, 0, s], atol=1e-12)
    # the pulled tendon's own angle offset turns the bending plane by it, the bend unchanged (the
    # others released far enough to stay slack)
    moved = replay_tips(one, [[pull, -5e-3, -5e-3]], replace(p, tendon_angle_offsets_deg=(25.0, -40.0, 0.0)),
                        "pcc_spring")[0]
    b = a + math.radians(25.0)
    np.testing.assert_allclose(moved, s / theta * np.array([(1 - math.cos(theta)) * math.cos(b),
                                                            (1 - math.cos(theta)) * math.sin(b), math.sin(theta)]),
                               atol=1e-9)


def test_play_operator():
    d = np.array([[0.0], [1.0], [0.5], [0.2], [-1.0]])
    np.testing.assert_allclose(play(d, [0.4])[:, 0], [0.0, 0.8, 0.7, 0.4, -0.8])
    np.testing.assert_array_equal(play(d, [0.0]), d)


# --- identification ------------------------------------------------------------------------
def _synthetic_inputs(robot, rng: np.random.Generator, n: int) -> np.ndarray:
    """Each segment bent towards a rotating direction psi_k(t) with a varying amplitude, as the
    recordings' "dir" patterns: d_i = a_k(t) cos(alpha_i - psi_k(t)), so the tendons on the far
    side are released (slack) and every tendon is taut part of the time."""
    t = np.linspace(0, 1, n)[:, None]
    psi = 2 * np.pi * rng.integers(1, 4, size=(1, 3)) * t + rng.uniform(0, 2 * np.pi, size=(1, 3))
    amp = 2e-3 * (1.2 + np.sin(2 * np.pi * rng.integers(1, 3, size=(1, 3)) * t + rng.uniform(0, 6, size=(1, 3))))
    seg = robot.tendon_segment
    return amp[:, seg] * np.cos(robot.tendon_angles_rad[None, :] - psi[:, seg])


def test_identification_recovers_known_parameters():
    robot = load(ROOT / "robots" / "ftdcr_v4.toml")
    rng = np.random.default_rng(7)
    d = _synthetic_inputs(robot, rng, 150)
    truth = ReplayParameters(stiffness_scale=1.6, angle_offsets_deg=(4.0, -3.0, 6.0), tip_extension_m=0.006,
                             length_offsets_m=tuple(rng.uniform(-4e-4, 4e-4, size=9)))
    tips = replay_tips(robot, d, truth, "pcc_spring") + [0.003, -0.002, 0.01]  # plus a frame offset
    from tdcr_twin.validation.measured import Recording

    rec = Recording(Path("synthetic"), "ftdcr_v4", np.arange(150.0), ("syn",) * 150, d, tips,
                    SERVO_ORDER["ftdcr_v4"])
    names = ("stiffness_scale", "angle_offsets_deg", "tip_extension_m", "length_offsets_m")
    res = fit_replay(robot, rec, names, ReplayParameters(), "pcc_spring", bounds={"stiffness_scale": (0.1, 10)})
    p = res.params
    assert res.before.rmse_centered_m > 3e-3
    assert res.after.rmse_centered_m < 1e-5
    assert p.stiffness_scale == pytest.approx(1.6, rel=0.02)
    np.testing.assert_allclose(p.angle_offsets_deg, truth.angle_offsets_deg, atol=0.1)
    assert p.tip_extension_m == pytest.approx(0.006, abs=1e-4)
    np.testing.assert_allclose(p.length_offsets_m, truth.length_offsets_m, atol=2e-5)
    # the fitted frame offset is the one added
    np.testing.assert_allclose(res.frame_offset_m, [0.003, -0.002, 0.01], atol=1e-5)
    # and the nominal start is not already the answer
    assert replace(truth, stiffness_scale=1.0) != p


@pytest.mark.parametrize("stiffness_scale", [1.0, 10.0])
def test_twin_matches_spring_pcc_on_a_single_pull_with_slack_antagonists(stiffness_scale):
    """One tip tendon pulled, the eight others released (slack), no gravity: the twin settles
    (its damping follows the stiffness scale; with nominal damping a 10x stiffer backbone
    oscillated and never settled) onto the spring-PCC shape."""
    robot = load(ROOT / "robots" / "ftdcr_v6.toml")
    d = np.array([[-10.0, -9.9, -9.9, -9.9, -10.0, -10.0, -9.9, -10.0, 4.4]]) * 1e-3
    p = ReplayParameters(stiffness_scale=stiffness_scale, gravity_m_s2=(0.0, 0.0, 0.0))
    stats = {}
    twin = replay_tips(robot, d, p, "twin", tol_m_s=1e-6, max_time_s=20.0, stats=stats)
    pcc = replay_tips(robot, d, p, "pcc_spring")
    assert stats == {"rows": 1, "unsettled_rows": 0}
    assert np.linalg.norm(pcc[0, :2] - [0.0, 0.0]) > 0.05  # a large bend
    np.testing.assert_allclose(twin, pcc, atol=1.5e-3)
