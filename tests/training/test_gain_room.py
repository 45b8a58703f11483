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


def test_cross_runs_every_plants_gains_on_every_plant_row_by_plant(tmp_path, capsys):
    """--cross: row i is plant i, column j plant j's own gains; the diagonal is the record's."""
    robot = preset("default")
    a = args(twins=0, outside=0)
    variants = gain_room.plants(robot, a)
    tuner, params = gain_room.make_controller("fixed", "default", "twin")
    robust = tuner.gains(None, None)
    val = gain_room.training_paths(robot, np.random.default_rng(1), 1)
    twin = gain_room.Twin(robot, gain_room.ModelOptions().for_period(params.dt_s))
    robust_m = [gain_room.mean_cost(robot, params, robust, v, twin, val)[0] for v in variants]
    gentle = robust.scaled(0.5).as_vector().tolist()
    plants = [{"plant": v.name, "index": i, "robust_m": robust_m[i], "own_m": 0.123 if i == 1 else robust_m[i],
               "robust_unsettled": 0, "own_unsettled": 0, "robust_gains": robust.as_vector().tolist(),
               "own_gains": gentle if i == 1 else robust.as_vector().tolist()} for i, v in enumerate(variants)]
    record = {"robot": "default", "seed": 0, "evals": 1, "training_paths": ["x"], "validation_paths": [val[0].name],
              "plant_names": [v.name for v in variants], "plants": plants[::-1]}  # any order in the file
    path = tmp_path / "room_default.json"
    path.write_text(json.dumps({**record, "plants": plants[:2]}))
    assert gain_room.main(["--cross", str(path), "--twins", "0", "--outside", "0", "--workers", "1"]) == 2
    assert "not finished" in capsys.readouterr().err
    path.write_text(json.dumps(record))
    assert gain_room.main(["--cross", str(path), "--twins", "1", "--outside", "0", "--workers", "1"]) == 2
    assert "other plants" in capsys.readouterr().err
    assert gain_room.main(["--cross", str(path), "--twins", "0", "--outside", "0", "--workers", "1"]) == 0
    C = np.asarray(json.loads(path.read_text())["cross_m"])
    assert C.shape == (5, 5)
    np.testing.assert_allclose(C[:, 0], robust_m, rtol=1e-9)  # the robust set's column: the same runs again
    assert C[1, 1] == 0.123  # the diagonal is the record's own cost, not rerun
    assert not np.allclose(C[[0, 2, 3, 4], 1], np.asarray(robust_m)[[0, 2, 3, 4]])  # the gentle set differs
    out = capsys.readouterr().out
    assert "plant-aware against one set" in out and "mean" in out
    assert (tmp_path / "room_default.png").stat().st_size > 10_000


def test_the_tension_terms_round_trip_and_a_short_search_records_them(tmp_path, capsys):
    from tdcr_twin.control.baselines import make_controller

    _, params = make_controller("fixed", "default", "twin")
    back = gain_room.with_tension(params, gain_room.tension_theta(params))
    assert back.tendon_damping_n_s_m == pytest.approx(params.tendon_damping_n_s_m)
    assert back.friction_compensation_max_n == pytest.approx(params.friction_compensation_max_n)
    low = gain_room.with_tension(params, np.log([5.0, 0.5]))  # below the offset: no damping; the start capped
    assert low.tendon_damping_n_s_m == 0.0 and low.friction_compensation_n == 0.5
    argv = ["--robot", "default", "--evals", "3", "--paths", "1", "--val-paths", "1", "--twins", "0",
            "--outside", "0", "--plants", "0", "--workers", "1", "--knobs", "gains+tension", "--out", str(tmp_path)]
    assert gain_room.main(argv) == 0
    (r,) = json.loads((tmp_path / "room_default.json").read_text())["plants"]
    assert r["robust_params"]["tendon_damping_n_s_m"] == params.tendon_damping_n_s_m
    assert set(r["own_params"]) == set(gain_room.TENSION_KEYS)
    assert gain_room.own_law(params, r).tendon_damping_n_s_m == pytest.approx(r["own_params"]["tendon_damping_n_s_m"])
    assert gain_room.own_law(params, {"own_gains": []}) is params  # a gains-only row runs the robust law
    assert "friction ceiling" in capsys.readouterr().out
    assert gain_room.main(argv[:-4] + ["--out", str(tmp_path)]) == 2  # a gains-only search is not this record
