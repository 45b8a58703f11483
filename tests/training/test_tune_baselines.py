"""The baseline tuner's search steps on a stand-in cost (a closed-form bowl instead of three
tracking runs, so the test takes seconds): the grid's best is the grid point of least cost,
the fuzzy search starts at 0.8x and 1.2x the fixed gains it was given, and ``--fixed-from``
keeps an earlier search's fixed gains and log."""

import itertools
import json

import numpy as np
import pytest

from training import tune_baselines as tb

TARGET = np.log(np.array([5.0, 5.0, 3.0, 30.0, 30.0, 90.0, 0.1, 0.1, 0.0]) + 1e-3)


def bowl(robot, traj, make_tuner, use_h):
    """Cost [m] of a fixed-gain candidate: squared log distance of its gains from TARGET (+1 mm
    without h); of a fuzzy one: the same at the middle of its ranges; a failed run's cost if
    the gains overflow, as ``run_cost`` gives."""
    tuner = make_tuner(1.0)
    if isinstance(tuner, tb.FixedGains):
        g = tuner.gains(None, None).as_vector()
    else:
        g = np.concatenate([(tuner.low[k] + tuner.high[k]) / 2 for k in ("kp", "ki", "kd")])
    with np.errstate(over="ignore", invalid="ignore"):
        c = float(np.sum((np.log(g + 1e-3) - TARGET) ** 2) * 1e-3 + (0.0 if use_h else 1e-3))
    return c if np.isfinite(c) else tb.FAILURE_COST_M


@pytest.fixture
def stand_in_cost(monkeypatch):
    monkeypatch.setattr(tb, "cost", bowl)


def test_grid_only_picks_the_cheapest_grid_point_and_starts_the_fuzzy_ranges_around_it(tmp_path, stand_in_cost):
    assert tb.main(["--out", str(tmp_path), "--grid-only"]) == 0
    res = json.loads((tmp_path / "baselines.json").read_text())
    assert [r["stage"] for r in res["log"]] == ["grid"] * 48 + ["fuzzy"] and res["runs"] == 49
    costs = {(h, kp, ki, kd): bowl(None, None, lambda k: tb.FixedGains(tb.Gains([kp] * 3, [ki] * 3, [kd] * 3)), h)
             for h, kp, ki, kd in itertools.product([False, True], [2, 4, 8], [20, 40, 80, 160], [0.0, 0.1])}
    use_h, kp, ki, kd = min(costs, key=costs.get)
    assert sorted(costs.values())[1] > costs[use_h, kp, ki, kd]  # one best point
    assert res["fixed"] == {"use_h": use_h, "gains": [kp] * 3 + [ki] * 3 + [kd] * 3, "cost_m": costs[use_h, kp, ki, kd]}
    fuzzy = res["fuzzy"]
    assert fuzzy["use_h"] == use_h and fuzzy["cost_m"] == res["log"][-1]["cost_m"]
    np.testing.assert_allclose(fuzzy["kp"], [[0.8 * kp] * 3, [1.2 * kp] * 3])
    np.testing.assert_allclose(fuzzy["ki"], [[0.8 * ki] * 3, [1.2 * ki] * 3])
    np.testing.assert_allclose(fuzzy["kd"], [[0.0] * 3, [kd] * 3], atol=1e-12)  # K_D from 0 to the largest fixed K_D
    assert fuzzy["e_scale_m"] == pytest.approx(0.02) and fuzzy["edot_scale_m_s"] == pytest.approx(0.1)
    assert (tmp_path / "search.png").stat().st_size > 10_000


def test_fixed_from_keeps_the_earlier_fixed_gains_and_log_and_tunes_the_fuzzy_ranges(tmp_path, stand_in_cost):
    first, second = tmp_path / "first", tmp_path / "second"
    assert tb.main(["--out", str(first), "--grid-only"]) == 0
    earlier = json.loads((first / "baselines.json").read_text())
    assert tb.main(["--out", str(second), "--fixed-from", str(first / "baselines.json"), "--fuzzy-start", "0.7,1.4"]) == 0
    res = json.loads((second / "baselines.json").read_text())
    assert res["fixed"] == earlier["fixed"]
    assert res["log"][:48] == earlier["log"][:48]  # the grid kept, the earlier fuzzy point not
    fuzzy_runs = [r for r in res["log"][48:] if r["stage"] == "fuzzy"]
    assert len(fuzzy_runs) == len(res["log"]) - 48 > 1
    kp = earlier["fixed"]["gains"][0]
    np.testing.assert_allclose(fuzzy_runs[0]["params"]["kp"], [[0.7 * kp] * 3, [1.4 * kp] * 3])
    assert res["fuzzy"]["cost_m"] == min(r["cost_m"] for r in fuzzy_runs) <= fuzzy_runs[0]["cost_m"]
