"""The command line as a user runs it: a real process, its output parsed."""

import json
import subprocess
import sys

import numpy as np
import pytest

from tdcr_twin.robot import preset, save_toml
from tdcr_twin.statics import PCCStatics
from tdcr_twin.trajectories import eq15_path


def run(*args):
    return subprocess.run([sys.executable, "-m", "tdcr_twin.cli", *args], capture_output=True, text=True, timeout=120)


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
    ],
)
def test_bad_input_gives_a_clear_error_and_exit_code_2(args, message):
    out = run(*args)
    assert out.returncode == 2
    assert message in out.stderr
    assert "Traceback" not in out.stderr


def test_demo_writes_shapes_tracking_table_plots_and_videos(tmp_path):
    out = run("demo", "--out", str(tmp_path))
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
    assert set(metrics) == {"fixed", "fuzzy", "drl"}
    for name, m in metrics.items():
        assert m["tensions_within_limits"] and m["preroll_converged"]
        assert m["rmse_m"]["norm"] < 0.05, name  # eq. 15 on the twin: centimetres, not decimetres
        assert (tmp_path / name / "tracking.mp4").stat().st_size > 50_000
        assert (tmp_path / name / "tracking.png").stat().st_size > 20_000
    table = (tmp_path / "results.md").read_text()
    assert "| fixed |" in table and "| fuzzy |" in table and "| drl |" in table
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
    assert {"tip_m", "disk_positions_m", "tendon_lengths_m"} <= set(twin)
    assert twin["settled"] is True
    assert len(twin["disk_positions_m"]) == len(pcc["disk_positions_m"]) == 21
    assert np.linalg.norm(np.subtract(twin["tip_m"], pcc["tip_m"])) < 0.01 * 0.4


def test_twin_statics_refuses_tensions_above_the_working_limit():
    out = run("twin-statics", "--tensions", "12,0,0,0,0,200")
    assert out.returncode == 2 and "outside the working range [0, 147] N" in out.stderr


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


def test_track_with_the_shipped_drl_policy_and_a_bad_policy_file(tmp_path):
    out = run("track", "--controller", "drl", "--plant", "pcc", "--duration", "1", "--out", str(tmp_path), "--json",
              "--no-check")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout.strip().splitlines()[-1])
    assert data["controller"] == "drl" and data["tensions_within_limits"]
    gains = np.loadtxt(tmp_path / "timeseries.csv", delimiter=",", skiprows=1)[:, -9:]
    assert np.all(gains > 0.0 - 1e-12)  # within the actor file's ranges (K_D from 0)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a policy")
    fail = run("track", "--controller", "drl", "--policy", str(bad), "--duration", "1", "--out", str(tmp_path),
               "--no-check")
    assert fail.returncode == 2 and "cannot read actor file" in fail.stderr
