"""The transfer report page: sections from the steps' saved outputs, failures shown with
their exit status, progress noise dropped, plots copied next to the page; the steps'
durations in --help and their progress on stderr."""

import re
import sys

import pytest

from sim2real.report import STEPS, TITLES, main, write_report
from tests.shared_data import DATA, missing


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


def test_the_page_leaves_out_the_progress_lines_of_identify(tmp_path):
    (tmp_path / "parts").mkdir()
    (tmp_path / "parts" / "identify.txt").write_text(
        "562 camera samples over 28.2 s; fitting stiffness_scale on the first 70%\n"
        "identify: 10 replays, best training tip RMSE 4.06 mm, 20 s\n"
        "tip RMSE, held-out part: nominal 5.64 mm -> identified 1.03 mm; 56 replays, 91 s\n[exit 0, 92 s]\n")
    page = write_report(tmp_path, {"identify": 0}).read_text()
    assert "best training tip RMSE" not in page
    assert "562 camera samples" in page and "identified 1.03 mm; 56 replays, 91 s" in page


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


def _flat(text: str) -> str:
    return " ".join(text.split())  # argparse wraps its help text at the terminal's width


def test_the_help_names_every_step_with_about_how_long_it_takes(capsys):
    from sim2real import cli

    with pytest.raises(SystemExit) as done:
        cli.main(["report", "--help"])
    assert done.value.code == 0
    text = _flat(capsys.readouterr().out)
    for step in STEPS:
        assert re.search(rf"\b{step} \(about \d+(\.\d+)? min\)", text), step
    assert "all four about 20 min on a 2-core machine" in text


def test_the_step_durations_agree_with_the_last_reports_timings():
    """MINUTES (the --help figures) against the '[exit 0, N s]' lines the report last wrote
    (docs/report/parts/STEP.txt, one a command): within a factor 1.5 each, 15-25 min in all."""
    from sim2real.report import MINUTES, ROOT

    seconds = {}
    for step in STEPS:
        text = (ROOT / "docs" / "report" / "parts" / f"{step}.txt").read_text(encoding="utf-8")
        seconds[step] = sum(int(s) for s in re.findall(r"^\[exit 0, (\d+) s\]$", text, flags=re.M))
        assert seconds[step] > 0, step
        assert 1 / 1.5 <= MINUTES[step] * 60 / seconds[step] <= 1.5, (step, MINUTES[step], seconds[step])
    assert 15 <= sum(seconds.values()) / 60 <= 25


def test_a_step_prints_its_progress_on_stderr_while_it_runs(tmp_path, monkeypatch, capsys):
    """The measured step in a cheap configuration (the first 20 rows of FTDCR v4, one step of
    the twin fit; 8 s): progress lines every PROGRESS_S seconds with the seconds elapsed and
    the study's latest output, then the command's exit status."""
    from sim2real import report

    if not (DATA / "sysid_ftdcr_v4").is_dir():
        missing(DATA / "sysid_ftdcr_v4", "the FTDCR v4 recordings")
    monkeypatch.setattr(report, "MEASURED_ROBOTS", ("ftdcr_v4",))
    monkeypatch.setattr(report, "MEASURED_OPTIONS", ("--data", str(DATA), "--rows", "20", "--twin-stride", "5",
                                                     "--twin-nfev", "1", "--spring-nfev", "2"))
    monkeypatch.setattr(report, "PROGRESS_S", 1.0)
    assert report.main(tmp_path, ["measured"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err[:2] == ["report: measured (about 8 min on 2 cores) ...", "report: measured: ftdcr_v4 (1 of 1) ..."]
    ticks = [m for m in (re.fullmatch(r"report: measured: ftdcr_v4 \(1 of 1\), (\d+) s; latest output: (.*)", ln)
                         for ln in err) if m]
    elapsed = [int(m[1]) for m in ticks]
    assert len(ticks) >= 3 and elapsed == sorted(elapsed) and elapsed[-1] > elapsed[0]
    end = re.fullmatch(r"report: measured: ftdcr_v4 \(1 of 1\) exit 0 in (\d+) s", err[-2])
    assert end and int(end[1]) >= elapsed[-1]
    assert err[-1].startswith("report: measured exit 0 in ")
    log = (tmp_path / "parts" / "measured.txt").read_text().splitlines()
    assert any(ln.startswith("| ftdcr_v4 | twin | identified") for ln in log)
    # each tick shows a line the study had printed by then (cut at 100 characters)
    shown = [m[2] for m in ticks if m[2] != "(none yet)"]
    assert shown and all(any(ln.strip().startswith(s) for ln in log[1:]) for s in shown)  # [0]: the command
    assert any(s.startswith("| ftdcr_v4 |") for s in shown)


def test_a_command_past_its_timeout_is_stopped(tmp_path):
    import os

    from sim2real.report import _run

    pid_file = tmp_path / "pid"
    code = _run([sys.executable, "-c", f"import os, time; open({str(pid_file)!r}, 'w').write(str(os.getpid())); "
                 "time.sleep(60)"], tmp_path / "log.txt", step="test", label="sleeper", timeout_s=2.0)
    assert code == -1 and "[exit -1, " in (tmp_path / "log.txt").read_text()
    with pytest.raises(ProcessLookupError):
        os.kill(int(pid_file.read_text()), 0)
