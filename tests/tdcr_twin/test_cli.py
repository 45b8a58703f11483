"""The command line as a user runs it: a real process, its output parsed."""

import json
import subprocess
import sys

import numpy as np
import pytest

from tdcr_twin.control.baselines import make_controller
from tdcr_twin.robot import preset, save_toml
from tdcr_twin.pcc.statics import PCCStatics
from tdcr_twin.tasks.trajectories import eq15_path


def run(*args, timeout_s: float = 120):
    return subprocess.run([sys.executable, "-m", "tdcr_twin.cli", *args], capture_output=True, text=True,
                          timeout=timeout_s)


def test_statics_json_matches_the_library():
    out = run("statics", "--preset", "default", "--tensions", "12,0,0,0,5,0", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    res = PCCStatics(preset("default")).solve([12, 0, 0, 0, 5, 0])
    np.testing.assert_allclose(data["tip_m"], res.tip_m, atol=1e-9)
    assert len(data["disk_positions_m"]) == 21 and data["disk_positions_m"][0] == [0.0, 0.0, 0.0]
    assert data["gravity_m_s2"] == [0.0, 0.0, -9.81]


def test_gravity_with_a_leading_minus_sign_and_off():
    sideways = json.loads(run("statics", "--tensions=0,0,0,0,0,0", "--gravity=-9.81,0,0", "--json").stdout)
    assert sideways["tip_m"][0] < -0.01 and abs(sideways["tip_m"][1]) < 1e-9
    off = json.loads(run("statics", "--preset=rao2021", "--tensions=1,0,0,0,0,0", "--gravity=0,0,0", "--json").stdout)
    assert off["gravity_m_s2"] == [0.0, 0.0, 0.0]
    assert off["tip_m"][1] > 0  # tendon 1 sits at 90 deg: the arm bends towards +y


def test_statics_text_output_lists_tip_and_disks():
    out = run("statics", "--preset", "rao2021", "--tensions", "0,0,0,0,0,0")
    assert out.returncode == 0
    assert "tip [m]:  0.000000  0.000000  0.400000" in out.stdout
    assert out.stdout.count("\n  ") == 21  # base + 20 disks


def test_robot_file_and_show(tmp_path):
    path = tmp_path / "arm.toml"
    save_toml(preset("rao2021"), path)
    out = run("statics", "--robot", str(path), "--tensions", "0,0,0,0,0,0", "--json")
    assert json.loads(out.stdout)["robot"] == "rao2021"
    show = run("robot", "show", "default")
    assert show.returncode == 0 and "youngs_modulus_pa" in show.stdout and "EI =" in show.stdout
    show_file = run("robot", "show", str(path))
    assert 'name = "rao2021"' in show_file.stdout


@pytest.mark.parametrize(
    "args, message",
    [
        (["statics", "--tensions", "1,2,3"], "has 6 tendons, got 3"),
        (["statics", "--tensions", "1,2,3,4,5,-6"], "can only pull"),
        (["statics", "--tensions", "1,2,x,4,5,6"], "comma-separated numbers"),
        (["statics", "--tensions=0,0,0,0,0,0", "--gravity=1,2"], "needs 3 numbers"),
        (["statics", "--robot", "/nonexistent.toml", "--tensions=0,0,0,0,0,0"], "cannot read robot file"),
        (["robot", "show", "nonsense"], "neither a preset"),
        (["statics", "--tensions", "400,0,0,0,0,0"], "exceed the tendon limit of 394.0 N"),
        (["track", "--trajectory", "eq16", "--out", "/nonexistent/out"],
         "trajectory 'eq16' is neither a built-in path (eq15, eq17) nor an existing file"),
    ],
)
def test_bad_input_gives_a_clear_error_and_exit_code_2(args, message):
    out = run(*args)
    assert out.returncode == 2
    assert message in out.stderr
    assert "Traceback" not in out.stderr


def test_demo_writes_shapes_tracking_table_plots_and_videos(tmp_path):
    out = run("demo", "--out", str(tmp_path), timeout_s=300)  # three runs with videos, two of them at 10 ms
    assert out.returncode == 0, out.stderr
    png = tmp_path / "shapes.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    rows = json.loads((tmp_path / "shapes.json").read_text())
    assert all("twin_tip_m" in r for r in rows)
    # The two shapes labelled as on the eq. 15 path are on it (PCC, within 1 mm).
    tips = {r["label"]: np.array(r["tip_m"]) for r in rows}
    for t, label in ((np.pi / 2, "eq. 15 at t = pi/2 (0.175, 0, 0.346)"),
                     (3 * np.pi / 4, "eq. 15 at t = 3pi/4 (0.141, -0.1, 0.347)")):
        assert np.linalg.norm(tips[label] - eq15_path([t])[0]) < 1e-3
    metrics = json.loads((tmp_path / "results.json").read_text())
    assert set(metrics) == {"fixed", "fuzzy", "drl", "online-jacobian"}
    for name, m in metrics.items():
        assert m["tensions_within_limits"] and m["preroll_converged"] and m["tracked"], m["problems"]
        assert m["rmse_m"]["norm"] < 0.05, name  # eq. 15 on the twin: centimetres, not decimetres
        assert (tmp_path / name / "tracking.mp4").stat().st_size > 50_000
        assert (tmp_path / name / "tracking.png").stat().st_size > 20_000
    table = (tmp_path / "results.md").read_text()
    assert "| fixed (compliance law) |" in table and "| fuzzy (compliance law) |" in table
    assert "| drl (compliance law) |" in table and "| online-jacobian |" in table  # the shipped twin actor's law
    for name in ("fixed", "fuzzy", "drl", "online-jacobian"):  # each row carries its controller's own period
        _, params = make_controller(name, "default", "twin")
        row = next(line for line in table.splitlines() if line.startswith(f"| {name} "))
        assert row.split("|")[2].strip() == f"{params.dt_s * 1e3:.0f}", row
    assert (tmp_path / "comparison.png").stat().st_size > 20_000
    assert "Tracking eq. 15 on the MuJoCo twin" in out.stdout


def test_track_refuses_a_path_outside_the_workspace(tmp_path):
    out = run("track", "--preset", "default", "--trajectory", "eq17", "--out", str(tmp_path))
    assert out.returncode == 2
    assert "leaves the workspace at t = 0.000 s" in out.stderr and "farther than the arm is long" in out.stderr
    assert not (tmp_path / "timeseries.csv").exists()


def test_twin_statics_has_the_same_keys_and_agrees_with_pcc():
    out = run("twin-statics", "--preset", "default", "--tensions=12,0,0,0,0,0", "--gravity=0,0,0", "--json")
    assert out.returncode == 0, out.stderr
    twin = json.loads(out.stdout)
    pcc = json.loads(run("statics", "--preset", "default", "--tensions=12,0,0,0,0,0", "--gravity=0,0,0",
                         "--json").stdout)
    shared = {"robot", "tensions_n", "gravity_m_s2", "tip_m", "disk_positions_m", "tendon_lengths_m"}
    assert set(pcc) == shared | {"residual_nm", "iterations"}  # as the README lists them
    assert set(twin) == shared | {"settled", "settle_time_s", "max_speed_m_s"}
    assert twin["settled"] is True and twin["max_speed_m_s"] < 1e-6 and twin["settle_time_s"] > 0
    assert len(twin["disk_positions_m"]) == len(pcc["disk_positions_m"]) == 21
    assert np.linalg.norm(np.subtract(twin["tip_m"], pcc["tip_m"])) < 0.01 * 0.4


def test_twin_statics_refuses_tensions_above_the_working_limit_that_statics_notes():
    out = run("twin-statics", "--tensions", "12,0,0,0,0,200")
    assert out.returncode == 2 and "outside the working range [0, 147] N" in out.stderr
    pcc = run("statics", "--tensions", "12,0,0,0,0,200", "--json")  # the model goes up to the tendon limit
    assert pcc.returncode == 0 and json.loads(pcc.stdout)["tensions_n"][5] == 200
    assert "note: tensions above the working limit of 147 N" in pcc.stderr
    assert "note" not in run("statics", "--tensions", "12,0,0,0,0,147", "--json").stderr


def test_render_writes_an_mp4(tmp_path):
    path = tmp_path / "run.mp4"
    out = run("render", "--preset", "rao2021", "--tensions", "2,0,0,0,1,0", "--seconds", "0.5",
              "--out", str(path), "--camera", "cam_xz")
    assert out.returncode == 0, out.stderr
    assert path.stat().st_size > 10_000 and "frames" in out.stdout
    bad = run("render", "--seconds", "0.5", "--out", str(path), "--camera", "nope")
    assert bad.returncode == 2 and "no camera 'nope'" in bad.stderr


def test_track_writes_results_and_a_json_last_line(tmp_path):
    out = run("track", "--preset", "default", "--plant", "pcc", "--trajectory", "eq15", "--duration", "1",
              "--out", str(tmp_path), "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout.strip().splitlines()[-1])
    assert set(data["rmse_m"]) == {"x", "y", "z", "norm"} and data["tensions_within_limits"] is True
    assert data["tracked"] is True and data["problems"] == {} and "warning" not in out.stderr
    assert json.loads((tmp_path / "metrics.json").read_text())["tracked"] is True
    assert "Verdict: tracked." in (tmp_path / "results.md").read_text()
    assert (tmp_path / "tracking.png").stat().st_size > 20_000
    rows = np.loadtxt(tmp_path / "timeseries.csv", delimiter=",", skiprows=1)
    assert rows.shape == (20, 1 + 3 + 3 + 6 + 9)
    assert "RMSE" in out.stderr  # progress and summary go to standard error


def test_track_on_the_twin_writes_a_video(tmp_path):
    out = run("track", "--plant", "twin", "--controller", "fuzzy", "--duration", "0.5", "--out", str(tmp_path),
              "--json", "--no-check")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1])["plant"] == "twin"
    assert (tmp_path / "tracking.mp4").stat().st_size > 10_000
    # without --dt the controller runs at its own period (the installed baseline's), not a default of the CLI's
    _, params = make_controller("fuzzy", "default", "twin")
    t = np.loadtxt(tmp_path / "timeseries.csv", delimiter=",", skiprows=1)[:, 0]
    assert np.allclose(np.diff(t), params.dt_s)


def test_track_with_the_online_jacobian_peer_and_its_refusals(tmp_path):
    """The model-less peer on the twin: its law named, its period, tensions within the limits;
    the MTJ's options refused with a clear message."""
    out = run("track", "--plant", "twin", "--controller", "online-jacobian", "--duration", "1", "--out",
              str(tmp_path), "--json", "--no-check", "--no-video")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout.strip().splitlines()[-1])
    assert data["law"] == "online-jacobian" and data["tensions_within_limits"] and data["preroll_converged"]
    _, params = make_controller("online-jacobian", "default", "twin")
    t = np.loadtxt(tmp_path / "timeseries.csv", delimiter=",", skiprows=1)[:, 0]
    assert np.allclose(np.diff(t), params.dt_s)
    assert "online-Jacobian (model-less)" in (tmp_path / "results.md").read_text()
    for extra, message in ((["--law", "paper"], "has its own law"), (["--mtj"], "--mtj (the MTJ term h) applies")):
        fail = run("track", "--plant", "twin", "--controller", "online-jacobian", "--duration", "1", "--out",
                   str(tmp_path), "--no-check", "--no-video", *extra)
        assert fail.returncode == 2 and message in fail.stderr, fail.stderr


def test_track_with_the_shipped_drl_policy_and_a_bad_policy_file(tmp_path):
    out = run("track", "--controller", "drl", "--plant", "pcc", "--duration", "1", "--out", str(tmp_path), "--json",
              "--no-check")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout.strip().splitlines()[-1])
    assert data["controller"] == "drl" and data["tensions_within_limits"]
    assert data["law"] == "compliance"  # the actor shipped for the PCC plant (drl_mtj_default_pcc.npz) names it
    gains = np.loadtxt(tmp_path / "timeseries.csv", delimiter=",", skiprows=1)[:, -9:]
    assert np.all(gains > 0.0 - 1e-12)  # within the actor file's ranges (K_D from 0)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a policy")
    fail = run("track", "--controller", "drl", "--policy", str(bad), "--duration", "1", "--out", str(tmp_path),
               "--no-check")
    assert fail.returncode == 2 and "cannot read actor file" in fail.stderr


def test_track_exits_4_when_the_preroll_times_out_near_the_straight_arm(tmp_path):
    # The transpose-Jacobian law cannot pull the tip down the axis of the straight arm.
    path = tmp_path / "near.csv"
    path.write_text("t,x,y,z\n0,0,0,0.39\n2,0.01,0,0.39\n")
    out = run("track", "--trajectory", str(path), "--out", str(tmp_path / "run"), "--json", "--no-check")
    assert out.returncode == 4, out.stderr
    assert "tdcr-twin: warning: pre-roll timed out: after 20.0 s the tip was still 10.0 mm from" in out.stderr
    # the counted 2 s near the straight arm also miss by more than the 5 mm RMSE floor
    assert out.stderr.count("warning") == 2 and "tdcr-twin: warning: inaccurate: the RMSE was" in out.stderr
    data = json.loads(out.stdout.strip().splitlines()[-1])
    assert data["tracked"] is False and list(data["problems"]) == ["preroll_timed_out", "inaccurate"]
    assert data["preroll_converged"] is False and data["preroll_error_m"] == pytest.approx(0.01, abs=1e-4)
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["problems"] == data["problems"]
    assert "Verdict: **did not track**" in (tmp_path / "run" / "results.md").read_text()


def test_track_exits_4_when_the_loop_diverges_and_saturates(tmp_path):
    out = run("track", "--trajectory", "eq15", "--duration", "1", "--gains", "60,60,100,119,119,11,0.08,0.08,0.12",
              "--out", str(tmp_path), "--json", "--no-check")
    assert out.returncode == 4, out.stderr
    assert "tdcr-twin: warning: diverged: the tip error reached" in out.stderr
    assert "tdcr-twin: warning: saturated: a tension was at the working limit (147 N) in" in out.stderr
    data = json.loads(out.stdout.strip().splitlines()[-1])
    assert set(data["problems"]) == {"diverged", "saturated"} and data["diverged"] and data["saturated"]
    assert data["max_error_m"] > data["divergence_bound_m"] and data["limit_share"] > 0.1
    assert "- diverged: " in (tmp_path / "results.md").read_text()


def test_track_help_lists_the_exit_statuses():
    from tdcr_twin.tasks.evaluation import DIVERGED_MIN_ERROR_M, SATURATED_SHARE

    text = run("track", "--help").stdout
    assert "exit status:" in text and "0  the run tracked" in text and "2  bad input" in text
    assert "4  the run did not track" in text
    for key in ("preroll_timed_out", "diverged", "saturated"):
        assert key in text
    assert f"max({DIVERGED_MIN_ERROR_M * 1e3:g} mm" in text and f"{SATURATED_SHARE:.0%}" in text


def test_track_with_the_compliance_law_holds_a_deep_bend_the_paper_law_loses(tmp_path):
    """A 3 s move from the straight arm to the tip of tendon 1 alone at 30.6 N, then a 4 s hold
    (PCC plant): the paper's law with its baseline diverges (exit 4); the compliance law, the
    fixed controller's default, tracks it (exit 0) and says so; the DRL actor, which sets the
    paper law's gains, refuses the compliance law (exit 2)."""
    from tdcr_twin.tasks.trajectories import point_to_point

    T = np.zeros(6)
    T[0] = 30.6
    tip = PCCStatics(preset("default")).solve(T).tip_m
    path = point_to_point(np.array([[0, 0, 0.4], tip]), move_s=3.0, dwell_s=4.0)
    t = np.linspace(0, path.duration_s, 141)
    csv = tmp_path / "deep.csv"
    np.savetxt(csv, np.column_stack([t, path.position(t)]), delimiter=",", header="t,x,y,z", comments="")
    common = ["track", "--trajectory", str(csv), "--no-check", "--plant", "pcc", "--json"]
    paper = run(*common, "--law", "paper", "--out", str(tmp_path / "paper"))
    assert paper.returncode == 4 and "diverged" in json.loads(paper.stdout.splitlines()[-1])["problems"]
    law = run(*common, "--out", str(tmp_path / "compliance"))
    assert law.returncode == 0, law.stderr
    line = json.loads(law.stdout.splitlines()[-1])
    assert line["law"] == "compliance" and line["rmse_m"]["norm"] < 0.01
    # the DRL actor shipped for the PCC plant sets the compliance law's gains: the paper law is refused
    bad = run(*common, "--law", "paper", "--controller", "drl", "--out", str(tmp_path / "bad"))
    assert bad.returncode == 2 and "sets the compliance law's gains" in bad.stderr
