"""The transfer report page: sections from the steps' saved outputs, failures shown with
their exit status, progress noise dropped, plots copied next to the page."""

import pytest

from tdcr_twin.report import STEPS, TITLES, main, write_report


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
