"""The tracking protocol: pre-roll, counted path, metrics (eq. 16)."""

import numpy as np
import pytest

from tdcr_twin.control import FixedGains, Gains, MTJController, MTJParams
from tdcr_twin.tasks.evaluation import (
    DIVERGED_MIN_ERROR_M,
    DIVERGED_PATH_FRACTION,
    INACCURATE_MIN_RMSE_M,
    INACCURATE_PATH_FRACTION,
    SATURATED_SHARE,
    TrackingResult,
    track,
)
from tdcr_twin.tasks.plants import PCCPlant
from tdcr_twin.robot import preset
from tdcr_twin.pcc.statics import PCCStatics
from tdcr_twin.tasks.trajectories import point_to_point


def test_slow_moves_between_reachable_c_shapes_are_tracked():
    robot = preset("default")
    solver = PCCStatics(robot)
    targets = np.array([solver.solve(T).tip_m for T in ([10, 0, 0, 0, 5, 0], [12, 0, 0, 0, 8, 0], [8, 2, 0, 0, 5, 0])])
    path = point_to_point(targets, move_s=4.0, dwell_s=2.0)
    ctl = MTJController(robot, MTJParams(dt_s=0.05, use_h=False))
    res = track(ctl, FixedGains(Gains([2, 2, 2], [20, 20, 20], [0, 0, 0])), PCCPlant(robot), path)
    m = res.metrics
    assert m["preroll_converged"] and m["tensions_within_limits"]
    assert m["tracked"] and m["problems"] == {} and not (m["diverged"] or m["saturated"])
    assert set(m["rmse_m"]) == {"x", "y", "z", "norm"}
    e = res.reference_m - res.tip_m
    assert m["rmse_m"]["norm"] == pytest.approx(np.sqrt(np.mean(np.sum(e**2, axis=1))))
    assert m["rmse_m"]["norm"] < 0.01  # slow moves: within a centimetre throughout
    assert len(res.time_s) == round(path.duration_s / 0.05)
    assert res.gains.shape == (len(res.time_s), 9)


def test_controller_and_plant_periods_must_match():
    robot = preset("rao2021")
    with pytest.raises(ValueError, match="differs from the plant"):
        track(MTJController(robot, MTJParams(dt_s=0.02)), FixedGains(Gains(1, 1, 0)), PCCPlant(robot, dt_s=0.05),
              point_to_point(np.array([[0, 0, 0.4], [0, 0, 0.4]])))


def _result(n=100, *, error_m=0.0, at_limit=0, converged=True, from_sample=50, **kw):
    """A straight 0.2 m reference (bounding-box diagonal 0.2 m), the tip ``error_m`` off in z
    from ``from_sample`` on, and ``at_limit`` periods with one tension at the 147 N limit."""
    t = np.arange(1, n + 1) * 0.05
    ref = np.column_stack([np.linspace(0, 0.2, n), np.zeros(n), np.full(n, 0.35)])
    tip = ref.copy()
    tip[from_sample:, 2] += error_m
    T = np.full((n, 6), 5.0)
    T[:at_limit, 0] = 147.0
    return TrackingResult(t, ref, tip, T, np.zeros((n, 9)), 0.5, converged, **kw)


def test_verdict_thresholds_are_the_documented_ones():
    bound = max(DIVERGED_MIN_ERROR_M, DIVERGED_PATH_FRACTION * 0.2)
    # the error in the last sample only: an RMSE of a tenth of it, below the inaccurate bound
    ok = _result(error_m=0.99 * bound, at_limit=int(SATURATED_SHARE * 100), from_sample=99).compute_metrics(1.0, 147.0)
    assert ok["tracked"] and ok["problems"] == {}
    assert ok["path_size_m"] == pytest.approx(0.2) and ok["divergence_bound_m"] == pytest.approx(bound)
    assert ok["limit_share"] == pytest.approx(SATURATED_SHARE)  # at the threshold: not yet saturated
    bad = _result(error_m=1.01 * bound, at_limit=int(SATURATED_SHARE * 100) + 1, from_sample=99).compute_metrics(1.0, 147.0)
    assert not bad["tracked"] and set(bad["problems"]) == {"diverged", "saturated"}
    assert "beyond 100 mm" in bad["problems"]["diverged"] and "in 11% of the control periods" in \
        bad["problems"]["saturated"]
    # Holding a point (size 0): the 50 mm floor of the bound applies.
    for off, diverged in ((0.9 * DIVERGED_MIN_ERROR_M, False), (1.1 * DIVERGED_MIN_ERROR_M, True)):
        hold = _result(error_m=off)
        hold.reference_m[:] = hold.reference_m[0]
        hold.tip_m[:] = hold.reference_m
        hold.tip_m[99:, 2] += off
        m = hold.compute_metrics(1.0, 147.0)
        assert m["divergence_bound_m"] == DIVERGED_MIN_ERROR_M and m["diverged"] is diverged


def test_an_rmse_beyond_a_tenth_of_the_path_s_size_is_inaccurate():
    """65 mm on a 0.2 m path is not tracking although the tip never left the divergence bound:
    the RMSE bound is max(5 mm, 0.1 x the path's size); a hold (size 0) has the 5 mm floor."""
    bound = max(INACCURATE_MIN_RMSE_M, INACCURATE_PATH_FRACTION * 0.2)
    assert bound == pytest.approx(0.02)
    # half the samples off by e: RMSE = e / sqrt(2), every error below the 100 mm divergence bound
    for rmse, inaccurate in ((0.98 * bound, False), (1.02 * bound, True), (0.065, True)):
        m = _result(error_m=rmse * np.sqrt(2)).compute_metrics(1.0, 147.0)
        assert m["rmse_m"]["norm"] == pytest.approx(rmse) and m["rmse_bound_m"] == pytest.approx(bound)
        assert not m["diverged"] and m["inaccurate"] is inaccurate and m["tracked"] is not inaccurate
    assert "inaccurate: the RMSE was 65.0 mm, beyond 20.0 mm" in m["problems"]["inaccurate"]
    for rmse, inaccurate in ((0.9 * INACCURATE_MIN_RMSE_M, False), (1.1 * INACCURATE_MIN_RMSE_M, True)):
        hold = _result()
        hold.reference_m[:] = hold.reference_m[0]
        hold.tip_m[:] = hold.reference_m
        hold.tip_m[:, 2] += rmse
        m = hold.compute_metrics(1.0, 147.0)
        assert m["rmse_bound_m"] == INACCURATE_MIN_RMSE_M and m["inaccurate"] is inaccurate
    # a diverged run is called diverged only
    m = _result(error_m=0.2).compute_metrics(1.0, 147.0)
    assert m["diverged"] and not m["inaccurate"]


def test_non_finite_values_and_a_timed_out_preroll_are_reported():
    res = _result(converged=False, preroll_error_m=0.012)
    res.tip_m[70, 0] = np.nan
    m = res.compute_metrics(1.0, 147.0)
    assert set(m["problems"]) == {"preroll_timed_out", "diverged"} and m["diverged"]
    assert m["problems"]["diverged"] == "diverged: non-finite tip positions or tensions"
    assert "after 0.5 s the tip was still 12.0 mm from" in m["problems"]["preroll_timed_out"]


class _ScriptedTipPlant(PCCPlant):
    """A PCC plant whose true tip follows ``tips`` (one per period, then the last) whatever
    the tensions: the pre-roll's verdict in isolation."""

    def __init__(self, robot, tips):
        super().__init__(robot)
        self.tips, self.k = [np.asarray(t, float) for t in tips], 0

    def apply(self, tensions_n):
        self.k += 1
        return super().apply(tensions_n)

    @property
    def true_tip_m(self):
        return self.tips[min(self.k, len(self.tips)) - 1]


def test_the_preroll_settles_only_when_the_tip_stays_within_the_tolerance_for_the_hold_time():
    """A tip swinging through the path's first point is not settled there (``hardware.run``
    holds it 0.5 s too): 9 periods within 1 mm, then out, then 10 within: the pre-roll ends
    at the 10th of those; a tip that passes through once times out, reporting its distance."""
    robot = preset("default")
    path = point_to_point(np.array([[0, 0, 0.4], [0.05, 0, 0.395]]), move_s=1.0, dwell_s=0.0)
    start = path.sample([0.0])[0][0]
    off = start + np.array([0.005, 0, 0])

    def run(tips, **kw):
        return track(MTJController(robot, MTJParams(dt_s=0.05, use_h=False)), FixedGains(Gains(0, 0, 0)),
                     _ScriptedTipPlant(robot, tips), path, duration_s=0.1, preroll_timeout_s=3.0, **kw)

    res = run([start] * 9 + [off] + [start] * 20)
    assert res.preroll_converged and res.preroll_s == pytest.approx(1.0)  # 9 + 1 out + 10 in
    fly_by = run([off] * 5 + [start] + [off] * 100)
    assert not fly_by.preroll_converged and fly_by.preroll_s == pytest.approx(3.0)
    assert fly_by.preroll_error_m == pytest.approx(0.005) and "preroll_timed_out" in fly_by.metrics["problems"]
    assert run([off] * 5 + [start] + [off] * 100, settle_hold_s=0.0).preroll_s == pytest.approx(0.3)  # a crossing
    with pytest.raises(ValueError, match="settle_hold_s"):
        run([start], settle_hold_s=-1.0)


class _FailingPlant(PCCPlant):
    """A PCC plant whose simulation 'blows up' at its ``fail_at``-th period."""

    def __init__(self, robot, fail_at):
        super().__init__(robot)
        self.fail_at, self.calls = fail_at, 0

    def apply(self, tensions_n):
        self.calls += 1
        if self.calls == self.fail_at:
            raise FloatingPointError("the simulation diverged at t = 1.234 s")
        return super().apply(tensions_n)


@pytest.mark.parametrize("fail_at, samples, where", [(1, 0, "in the pre-roll at 0.05 s"),
                                                     (15, 4, "at t = 0.25 s of the path")])  # 10 periods settle
def test_a_failing_plant_ends_the_run_as_diverged(fail_at, samples, where):
    robot = preset("default")
    path = point_to_point(np.array([[0, 0, 0.4], [0.05, 0, 0.395]]), move_s=1.0, dwell_s=0.0)
    res = track(MTJController(robot, MTJParams(dt_s=0.05, use_h=False)), FixedGains(Gains(2, 20, 0)),
                _FailingPlant(robot, fail_at), path)
    m = res.metrics
    assert len(res.time_s) == samples and res.tensions_n.shape == (samples, 6) and res.gains.shape == (samples, 9)
    assert m["diverged"] and not m["tracked"] and "preroll_timed_out" not in m["problems"]
    assert m["problems"]["diverged"] == f"diverged: the _FailingPlant failed {where}: the simulation diverged at " \
                                        "t = 1.234 s"


def _verdict(path) -> str:
    """results.md from its "Verdict:" line to the end."""
    text = path.read_text()
    return text[text.index("Verdict:"):]


def test_results_md_verdict_is_track_s_by_default_and_the_callers_when_given(tmp_path):
    from tdcr_twin.tasks.evaluation import write_outputs

    ok = _result()
    ok.compute_metrics(1.0, 147.0)
    assert _verdict(write_outputs(ok, tmp_path / "ok", title="t")["md"]) == "Verdict: tracked.\n"
    bad = _result(converged=False, preroll_error_m=0.012)
    m = bad.compute_metrics(1.0, 147.0)
    assert _verdict(write_outputs(bad, tmp_path / "bad", title="t")["md"]) == (
        "Verdict: **did not track** (`tdcr-twin track` exits with status 4):\n\n"
        f"- {m['problems']['preroll_timed_out']}\n")
    # a caller's own sentence and problems: every one listed, in order, the tracking verdict's
    # replaced (the caller passes those it keeps)
    mine = {"late_cycles": "40 of the 300 cycles started late", "preroll_timed_out": "the pre-roll timed out"}
    md = write_outputs(bad, tmp_path / "run", title="t", problems=mine, verdict="**done with problems** (`x` 4)")["md"]
    assert _verdict(md) == ("Verdict: **done with problems** (`x` 4):\n\n- 40 of the 300 cycles started late\n"
                            "- the pre-roll timed out\n")
    assert "tdcr-twin track" not in md.read_text()
    assert _verdict(write_outputs(ok, tmp_path / "ok2", title="t", problems={}, verdict="tracked (`x` 0)")["md"]) \
        == "Verdict: tracked (`x` 0).\n"
