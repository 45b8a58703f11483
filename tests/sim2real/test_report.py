"""The transfer report page: sections from the steps' saved outputs, failures shown with
their exit status, progress noise dropped, plots copied next to the page."""

import pytest

from sim2real.report import STEPS, TITLES, main, write_report


def test_the_page_shows_each_steps_output_and_its_failures(tmp_path):
    parts = tmp_path / "parts"
    parts.mkdir()
    (parts / "kinematics.txt").write_text("$ tdcr-twin validate-kinematics ...\nFK RMSE [mm]   3.61\n"
                                          "  eq17:  40.0 %\n[exit 0, 37 s]\n")
    (parts / "identify.txt").write_text("Traceback ...\nValueError: no camera samples\n[exit 1, 2 s]\n")
    (tmp_path / "kinematics").mkdir()
    (tmp_path / "kinematics" / "kinematics.png").write_bytes(b"\x89PNG")
    page = write_report(tmp_path, {"kinematics": 0, "identify": 1}).read_text()
    assert [ln for ln in page.splitlines() if ln.startswith("## ")] == [f"## {TITLES[s]}" for s in STEPS]
    assert "FK RMSE [mm]   3.61" in page and "eq17:  40.0 %" not in page
    assert "![kinematics/kinematics.png](kinematics_kinematics.png)" in page
    assert (tmp_path / "kinematics_kinematics.png").exists()
    assert "This step failed (exit 1)" in page and "no camera samples" in page
    assert page.count("Not run.") == 2  # measured and transfer


def test_unknown_steps_are_refused(tmp_path):
    with pytest.raises(ValueError, match="unknown report step"):
        main(tmp_path, ["kinematic"])


def test_the_summary_judges_each_figure_against_its_target(tmp_path):
    import json

    from sim2real.report import _hidden, summary

    hidden = _hidden()  # the emulator's configured values the recording ran with
    (tmp_path / "kinematics").mkdir()
    (tmp_path / "kinematics" / "kinematics.json").write_text(json.dumps(
        {"fk_rmse_m": {"norm": 0.0021}, "fk_rmse_offset_removed_m": {"norm": 0.0012},
         "velocity_rmse_m_s": {"norm": 0.004}, "camera_speed_rms_m_s": 0.09}))
    (tmp_path / "identify").mkdir()
    (tmp_path / "identify" / "identified.json").write_text(json.dumps(
        {"values": {"stiffness_scale": hidden["stiffness_scale"] * 1.08,
                    "damping_scale": hidden["damping_scale"] * 1.5},
         "rmse_m": {"nominal": {"held_out": 0.006}, "fitted": {"held_out": 0.0031}}}))
    (tmp_path / "parts").mkdir()
    (tmp_path / "parts" / "measured.txt").write_text(
        "| ftdcr_v4 | pcc_kinematic | nominal: nominal | 21.3 | 11.4 | 19.0 | 10.2 | 0.0 | 80 |\n"
        "| ftdcr_v4 | twin | identified: EI x1.16 | 9.2 | 4.9 | 5.1 | 2.7 | 135.9 | 190 |\n")
    (tmp_path / "parts" / "transfer.txt").write_text(
        "eq17  long     drl           0.9mm    1.1mm         99.7mm         138.0mm      0 of 20\n"
        "drl        2.3mm    6.2mm    7094         9     45ms    109s  done\n")
    table = {ln.split("|")[1].strip(): [c.strip() for c in ln.split("|")[2:5]]
             for ln in summary(tmp_path) if ln.startswith("| ") and not ln.startswith("| check")}
    assert table["FK tip vs camera, emulator (RMSE)"][0] == "2.10 mm (1.20 mm offset removed)"
    assert table["identified stiffness scale (emulator)"][2] == "yes"  # 8 % off
    assert table["identified damping scale (emulator)"][2] == "no"  # 50 % off
    assert table["held-out tip RMSE, nominal -> identified twin"] == ["6.00 mm -> 3.10 mm", "halved", "no"]
    assert table["ftdcr_v4 validation, identified twin (offset removed)"] == ["5.1 mm (2.7 %)", "<= 3 % of length",
                                                                             "yes"]
    assert table["ftdcr_v4: identified twin vs nominal PCC"][2] == "yes"
    assert table["eq17 (long arm), drl gains: PCC / twin / held-out mean"][0] == "0.9mm / 1.1mm / 99.7mm"
    assert table["eq17 on the emulated hardware, drl gains"][0] == "2.3mm RMSE, 6.2mm max"
    assert summary(tmp_path / "nothing") == []


def test_a_step_that_completed_with_problems_shows_its_output_and_says_so(tmp_path):
    """Exit 4 (hardware.run, validate-kinematics after it: the run reached its end with problems)
    is not a failure: the output is shown, under a line that says so; the summary reads the
    hardware table's one-word status 'problems' too."""
    from sim2real.report import summary

    parts = tmp_path / "parts"
    parts.mkdir()
    (parts / "kinematics.txt").write_text("FK RMSE [mm]   3.61\n[exit 4, 37 s]\n")
    (parts / "transfer.txt").write_text("drl        2.3mm    6.2mm    7094       900     45ms    109s  problems\n")
    page = write_report(tmp_path, {"kinematics": 4}).read_text()
    assert "Completed with problems (exit 4)" in page and "FK RMSE [mm]   3.61" in page
    assert "This step failed" not in page
    assert any("eq17 on the emulated hardware, drl gains" in ln for ln in summary(tmp_path))
