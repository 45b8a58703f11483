"""The room a plant-aware tuner has (training/gain_room.py): its plants, its record, its table."""

import json

import numpy as np
import pytest

from tdcr_twin.robot import preset
from training import gain_room


def args(**kw):
    return gain_room.parse_args([f"--{k.replace('_', '-')}={v}" for k, v in kw.items()])


def test_the_plants_are_the_validation_family_and_twins_outside_the_ranges():
    robot = preset("default")
    family = gain_room.plants(robot, args(twins=2, outside=3))
    names = [v.name for v in family]
    assert names[:3] == ["nominal", "USB camera", "150 ms"] and names[-3:] == ["outside 0", "outside 1", "outside 2"]
    assert len(family) == 3 + 2 + 2 + 3
    for v in family[-3:]:
        d = v.twin_parameters
        assert not 0.5 <= d["damping_scale"] <= 2.0 and np.all(d["tendon_friction_n"] > 2.0)
        assert 0.0 <= v.camera.latency_s <= 0.12
    # the validation family is seed + 1's: not the training family's twins
    training = gain_room.robust_family(robot, 2, 0)
    assert family[3].twin_parameters["damping_scale"] != training[3].twin_parameters["damping_scale"]


def test_a_short_room_search_records_each_plant_and_a_rerun_skips_it(tmp_path, capsys):
    argv = ["--robot", "default", "--evals", "2", "--paths", "1", "--val-paths", "1", "--twins", "0",
            "--outside", "0", "--plants", "0", "--workers", "1", "--out", str(tmp_path)]
    assert gain_room.main(argv) == 0
    record = json.loads((tmp_path / "room_default.json").read_text())
    (r,) = record["plants"]
    assert r["plant"] == "nominal" and r["evals"] == 2
    assert r["train_own_m"] <= r["train_robust_m"]  # the search starts at the robust set
    assert len(r["robust_runs_m"]) == len(r["own_runs_m"]) == 1 and r["robust_m"] == r["robust_runs_m"][0]
    assert "nominal" in capsys.readouterr().out
    before = (tmp_path / "room_default.json").read_text()
    assert gain_room.main(argv) == 0  # nothing left to do: the record is as it was
    assert (tmp_path / "room_default.json").read_text() == before
    assert gain_room.main(argv[:2] + ["--evals", "3"] + argv[4:]) == 2  # another search's record is refused
    assert "other options" in capsys.readouterr().err
    assert gain_room.main(["--summary", str(tmp_path / "room_default.json")]) == 0
    table = capsys.readouterr().out.splitlines()
    assert table[1].split()[:4] == ["plant", "robust", "own", "room"] and table[2].split()[0] == "nominal"


def test_bad_arguments_are_refused(capsys):
    for argv, message in ((["--evals", "0"], "--evals must be >= 1"), (["--outside", "-1"], "must be >= 0"),
                          (["--plants", "a"], "--plants takes plant indices")):
        with pytest.raises(SystemExit):
            gain_room.parse_args(argv)
        assert message in capsys.readouterr().err
    assert gain_room.main(["--plants", "99", "--out", "/nonexistent/x"]) == 2
    assert "there are" in capsys.readouterr().err
