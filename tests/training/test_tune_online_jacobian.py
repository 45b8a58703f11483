"""The peer's search (training/tune_online_jacobian.py): what its entry carries and what its
command line refuses."""

import pytest

from tdcr_twin.control import OnlineJacobianParams
from tdcr_twin.control.baselines import make_controller
from training import tune_online_jacobian as toj


def summary(init: str) -> dict:
    """A finished search's summary as ``Search.save`` leaves it (the fields entry_of reads)."""
    return {"command": "c", "training_paths": [], "validation_paths": [], "twins": 3, "family": "robust",
            "fixed_params": toj.FIXED_PARAMS, "init": {"choices": [init], "chosen": init},
            "start_scale": {"choices": ["1"], "chosen": "1"},
            "chosen": {"gains": [1.0, 1.0, 2.0, 10.0, 10.0, 8.0, 0.1, 0.1, 0.0], "regressor_filter_s": 0.0812345,
                       "prior_n": 7.5, "validation_m": 0.01, "unsettled": 0}}


@pytest.mark.parametrize("init, refresh", [("compliance", toj.FIXED_PARAMS["prior_refresh_s"]), ("probe", 0.0)])
def test_the_entry_runs_the_chosen_init_with_its_prior(init, refresh, tmp_path, monkeypatch):
    """The model-assisted entry refreshes its prior from the PCC map; the probing one has no
    model to refresh it from (OnlineJacobianParams refuses that)."""
    assert toj.with_init(OnlineJacobianParams(**toj.FIXED_PARAMS), init).prior_refresh_s == refresh
    entry = toj.entry_of(summary(init))
    assert entry["params"]["init"] == init and entry["params"]["prior_refresh_s"] == refresh
    assert entry["params"]["regressor_filter_s"] == 0.08123  # four significant digits
    file = tmp_path / "oj.json"
    monkeypatch.setattr("tdcr_twin.control.baselines.ONLINE_JACOBIAN_FILE", file)
    toj.install("default", "twin", entry, file)
    params = make_controller("online-jacobian", "default", "twin")[1]
    assert (params.init, params.prior_refresh_s, params.prior_n) == (init, refresh, 7.5)


def test_bad_arguments_and_an_unfinished_search_are_refused(tmp_path, capsys):
    for argv, message in ((["--robot", "default"], "--plant pcc|twin is needed"),
                          (["--plant", "twin", "--inits", "guess"], "--inits takes"),
                          (["--plant", "twin", "--start-scales", "0"], "--start-scales takes factors > 0"),
                          (["--plant", "twin", "--evals", "0"], "--evals must be >= 1")):
        with pytest.raises(SystemExit):
            toj.parse_args(argv)
        assert message in capsys.readouterr().err
    unfinished = tmp_path / "s.json"
    unfinished.write_text('{"command": "c"}')
    with pytest.raises(SystemExit):
        toj.parse_args(["--install-from", str(unfinished)])
    assert "not finished" in capsys.readouterr().err
