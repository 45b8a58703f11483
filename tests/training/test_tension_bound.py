"""The bound of the tendon damping adaptation (training/tension_bound.py): its plants, its record
and its choice on validation."""

import json

import numpy as np
import pytest

from tdcr_twin.control.baselines import make_controller
from tdcr_twin.robot import preset
from training import gain_room, tension_bound


def test_the_training_family_is_not_the_validation_family():
    robot = preset("default")
    train = tension_bound.training_plants(robot, 0, 1, 2)
    assert [v.name for v in train][:3] == ["nominal", "USB camera", "150 ms"] and train[-1].name == "outside 1"
    val = gain_room.plants(robot, gain_room.parse_args(["--twins", "1", "--outside", "2"]))
    for a, b in zip(train[-2:], val[-2:]):  # outside twins of their own seeds
        assert not np.allclose(a.twin_parameters["tendon_friction_n"], b.twin_parameters["tendon_friction_n"])
    assert train[3].twin_parameters["damping_scale"] != val[3].twin_parameters["damping_scale"]


def test_the_adaptation_is_the_installed_loop_with_it_on():
    _, params = make_controller("fixed", "default", "twin")
    assert tension_bound.adapted(params, None, None, 1000.0) is params
    p = tension_bound.adapted(params, 2.0, 4.0, 500.0)
    assert (p.tendon_damping_adaptation_per_s, p.tendon_damping_vibration_m_s, p.tendon_damping_max_n_s_m) == \
        (2.0, 0.004, 500.0) and p.tendon_damping_n_s_m == params.tendon_damping_n_s_m


def test_a_tiny_bound_validates_the_installed_loop_and_picks_the_lower_validation_cost(tmp_path, capsys, monkeypatch):
    """... and writes the result as an actor file that runs the chosen loop, which ship_policy
    --bound ships with its table."""
    from tdcr_twin.control.baselines import actor_params
    from tdcr_twin.control.drl import DRLGainTuner
    from training import ship_policy

    assert tension_bound.main(["--rates", "2", "--vibrations", "4", "--paths", "1", "--val-paths", "1", "--twins", "0",
                               "--outside", "0", "--validate", "1", "--out", str(tmp_path)]) == 0
    r = json.loads((tmp_path / "tension_bound_default.json").read_text())
    installed, candidate = r["candidates"]
    assert installed["rate_per_s"] is None and candidate["rate_per_s"] == 2.0
    assert len(installed["validation_runs_m"]) == len(r["validation_plants"]) == 5  # the family without twins
    assert r["best"]["validation_m"] == min(installed["validation_m"], candidate["validation_m"])
    assert "per validation plant" in capsys.readouterr().out
    tuner = DRLGainTuner.load(tmp_path / "tension_bound_default.npz")
    loop = actor_params(tuner)
    _, installed_loop = make_controller("fixed", "default", "twin")
    assert loop.tendon_damping_adaptation_per_s == (r["best"]["rate_per_s"] or 0.0)
    assert loop.tendon_damping_n_s_m == installed_loop.tendon_damping_n_s_m and loop.dt_s == installed_loop.dt_s
    state = np.r_[0.0, 0.0, 0.3, 0.002, 0.0, 0.001, np.full(6, 5.0)]
    assert np.allclose(tuner.gains(state).as_vector(), make_controller("fixed", "default", "twin")[0].gains(None, None).as_vector())
    monkeypatch.setattr(ship_policy, "POLICIES", tmp_path / "policies")
    assert ship_policy.main(["--bound", str(tmp_path / "tension_bound_default.json"), "--name", "drl_try"]) == 0
    notes = (tmp_path / "policies" / "drl_try.md").read_text()
    assert r["command"] in notes and "| installed loop (no adaptation) |" in notes
    assert (tmp_path / "policies" / "drl_try.npz").read_bytes() == (tmp_path / "tension_bound_default.npz").read_bytes()


def test_bad_arguments_are_refused(capsys):
    for argv, says in ((["--rates", "0"], "--rates takes numbers > 0"), (["--vibrations", "a"], "--vibrations takes"),
                       (["--paths", "0"], "--paths must be >= 1")):
        with pytest.raises(SystemExit):
            tension_bound.main(argv)
        assert says in capsys.readouterr().err
