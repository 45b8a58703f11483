"""The hardware log (hardware/log.py): the one definition of its columns, a row survives a crash
(flushed as written), and the readers the sim-to-real tools use: columns, groups, camera
samples and the track phase as a tracking result."""

import numpy as np
import pytest

from hardware.log import COLUMNS, GROUPS, TEXT, CycleLog, camera_samples, group, load_log, missing, named, \
    read_columns, stacked, tracking_result


def test_columns_are_unique_and_hold_every_group_in_channel_order():
    assert len(COLUMNS) == len(set(COLUMNS))
    assert group("tip") == ["tip_x_m", "tip_y_m", "tip_z_m"]
    assert group("gains") == [f"k{i}" for i in range(1, 10)]  # eq. 14 order
    assert group("lengths", 3) == ["L1_m", "L2_m", "L3_m"]
    for kind in GROUPS:
        names = group(kind)
        start = COLUMNS.index(names[0])
        assert COLUMNS[start:start + len(names)] == names, kind
    assert TEXT <= set(COLUMNS)
    with pytest.raises(ValueError, match="no column group 'tips'"):
        group("tips")
    assert named("goals", np.array([511.0, 12.0]), int) == {"goal1": 511, "goal2": 12}
    with pytest.raises(ValueError):
        named("tip", [0.0, 0.0, 0.4, 1.0])  # a fourth axis has no column


def _row(k: int, **over) -> dict:
    row = {c: 0.0 for c in COLUMNS if c not in TEXT}
    row.update(t_s=0.01 * k, cycle=k, phase="track", flags="", tip_valid=1,
               tip_x_m=0.001 * k, tip_y_m=0.0, tip_z_m=0.4, ref_x_m=0.0, ref_y_m=0.0, ref_z_m=0.4)
    row.update({f"T{i}_n": float(i) for i in range(1, 7)}, **over)
    return row


def test_a_row_is_on_disk_before_the_log_is_closed_and_reads_back(tmp_path):
    log = CycleLog(tmp_path / "run" / "log.csv")
    log.write(**_row(0, phase="preroll"))
    log.write(**_row(1, flags="late|stale", tip_age_s=""))
    cols = load_log(log.path)  # not closed yet: what a crash would leave
    log.close()
    assert cols["phase"] == ["preroll", "track"] and cols["flags"] == ["", "late|stale"]
    assert cols["cycle"].tolist() == [0.0, 1.0] and np.isnan(cols["tip_age_s"][1])
    assert stacked(cols, "tensions").shape == (2, 6) and stacked(cols, "tensions")[1, 5] == 6.0
    assert missing(cols, ["t_s", "nope"]) == ["nope"]


def test_a_file_that_is_not_a_log_is_refused_by_name(tmp_path):
    bad = tmp_path / "other.csv"
    bad.write_text("t_s,tip_x_m\n0,1\n")
    with pytest.raises(ValueError, match="other.csv: not a hardware log"):
        load_log(bad)
    log = CycleLog(tmp_path / "log.csv")
    log.write(**_row(0, t_s="soon"))
    log.close()
    with pytest.raises(ValueError, match="column t_s holds values that are not numbers"):
        load_log(log.path)
    assert read_columns(log.path)["t_s"] == ["soon"]  # the plain reader keeps what does not parse
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(ValueError, match="empty file"):
        read_columns(empty)


def test_camera_samples_skip_invalid_and_repeated_tips_and_date_each_by_its_frames():
    n = 6
    cols = {"t_s": 0.01 * np.arange(n), "tip_valid": np.array([1, 1, 1, 0, 1, 1.0]),
            "tip_x_m": np.array([0.0, 0.0, 1.0, 2.0, np.nan, 3.0]), "tip_y_m": np.zeros(n), "tip_z_m": np.zeros(n),
            "tip_age_s": np.full(n, 0.004)}
    idx, t = camera_samples(cols, np.ones(n, bool))
    # row 1 repeats row 0's sample, row 3 is invalid, row 4 has no tip
    assert idx.tolist() == [0, 2, 5]
    np.testing.assert_allclose(t, [-0.004, 0.016, 0.046])
    idx, _ = camera_samples(cols, np.arange(n) >= 2)
    assert idx.tolist() == [2, 5]
    late = dict(cols, tip_age_s=np.array([0.0, 0.0, 0.03, 0.0, 0.0, 0.0]))  # row 2's frames older than row 0's
    idx, t = camera_samples(late, np.ones(n, bool))
    assert idx.tolist() == [2, 0, 5] and np.all(np.diff(t) > 0)


def test_tracking_result_is_the_track_phase_with_valid_tips_from_its_start(tmp_path):
    log = CycleLog(tmp_path / "log.csv")
    for k in range(3):
        log.write(**_row(k, phase="preroll"))
    for k in range(3, 9):
        log.write(**_row(k, tip_valid=0 if k == 5 else 1))
    log.close()
    res = tracking_result(load_log(log.path), floor_n=0.5, limit_n=100.0)
    np.testing.assert_allclose(res.time_s, [0.0, 0.01, 0.03, 0.04, 0.05])
    np.testing.assert_allclose(res.tip_m[:, 0], [0.003, 0.004, 0.006, 0.007, 0.008])
    assert res.tensions_n.shape == (5, 6) and res.gains.shape == (5, 9)
    assert res.preroll_s == pytest.approx(0.02)
    with pytest.raises(ValueError, match="no track-phase cycle"):
        tracking_result({**load_log(log.path), "phase": ["preroll"] * 9}, floor_n=0.5, limit_n=100.0)
