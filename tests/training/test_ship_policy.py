"""ship_policy.py never overwrites a shipped policy without --force (exit 2, one line naming the
files and --force, nothing written), refuses a run folder without its files and a --name that
is not a plain file name the same way, and with --force ships the run. The shipped files are
copied into a temporary policies folder first: the tracked ones are never written."""

import json
import shutil

import pytest

from training import ship_policy

SHIPPED = "drl_mtj_default_pcc"  # the README's command: ship_policy.py runs/ddpg_pcc --name drl_mtj_default_pcc


@pytest.fixture
def policies(tmp_path, monkeypatch):
    """A copy of the shipped policies folder, which ship_policy.py then writes into."""
    dest = tmp_path / "policies"
    shutil.copytree(ship_policy.POLICIES, dest)
    monkeypatch.setattr(ship_policy, "POLICIES", dest)
    return dest


@pytest.fixture
def run(tmp_path):
    """A finished run folder: the shipped PCC actor (it carries its envelope) as its best actor."""
    run = tmp_path / "run"
    run.mkdir()
    shutil.copyfile(ship_policy.ROOT / "tdcr_twin" / "policies" / f"{SHIPPED}.npz", run / "actor_best.npz")
    (run / "training.png").write_bytes(b"new curves")
    (run / "config.json").write_text(json.dumps({"seed": 3, "env": {"robot": "default", "plant": "pcc"},
                                                 "eval": {"trajectory": "eq15"}}))
    (run / "summary.json").write_text(json.dumps({"frames": 400, "updates": 300}))
    (run / "eval.csv").write_text("episode,frames,rmse_mm\n4,400,9.876\n")
    return run


def snapshot(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("ship_policy.py: error: "), err
    return err.strip()


def test_the_readme_command_refuses_to_overwrite_the_shipped_policy_without_force(policies, run, capsys):
    assert ship_policy.POLICIES == policies and (policies / f"{SHIPPED}.npz").exists()
    before = snapshot(policies)
    assert ship_policy.main([str(run), "--name", SHIPPED]) == 2
    line = one_error_line(capsys)
    assert str(policies / f"{SHIPPED}.npz") in line and "--force" in line, line
    assert snapshot(policies) == before  # nothing written
    assert ship_policy.main([str(run), "--name", SHIPPED, "--force"]) == 0
    after = snapshot(policies)
    assert after[f"{SHIPPED}_training.png"] == b"new curves"
    notes = after[f"{SHIPPED}.md"].decode()
    assert "seed 3" in notes and "9.876" in notes and "eq15 RMSE on the nominal PCC plant" in notes
    assert set(after) == set(before)


def test_a_new_name_ships_and_a_second_time_is_refused(policies, run, capsys):
    assert ship_policy.main([str(run), "--name", "trial_a"]) == 0
    shipped = snapshot(policies)
    assert {"trial_a.npz", "trial_a_training.png", "trial_a.md"} <= set(shipped)
    capsys.readouterr()
    (run / "training.png").write_bytes(b"other curves")
    assert ship_policy.main([str(run), "--name", "trial_a"]) == 2
    assert "--force" in one_error_line(capsys)
    assert snapshot(policies) == shipped


@pytest.mark.parametrize("name, says", [
    ("../escape", "--name '../escape': expected a plain file name"),
    ("", "--name '': expected a plain file name"),
])
def test_a_name_that_is_not_a_file_name_is_refused(policies, run, capsys, name, says):
    before = snapshot(policies)
    assert ship_policy.main([str(run), "--name", name, "--force"]) == 2
    assert says in one_error_line(capsys)
    assert snapshot(policies) == before and not (policies.parent / "escape.npz").exists()


def test_a_run_folder_without_its_files_is_refused_before_anything_is_written(policies, run, capsys):
    (run / "actor_best.npz").unlink()
    (run / "eval.csv").unlink()
    before = snapshot(policies)
    assert ship_policy.main([str(run), "--name", "trial_b"]) == 2
    assert one_error_line(capsys).endswith(f"{run} is not a finished training run: it has no actor_best.npz, eval.csv")
    assert snapshot(policies) == before


def test_a_direct_searchs_result_ships_with_its_record_and_is_not_overwritten(tmp_path, policies, capsys):
    from training import schedule_bound

    out = tmp_path / "bound"
    assert schedule_bound.main(["--plant", "pcc", "--paths", "1", "--val-paths", "1", "--evals", "2", "--popsize", "2",
                                "--window-s", "1", "--val-every", "1", "--fixed-only", "--out", str(out)]) == 0
    record = out / "bound_default_pcc_fixed_installed.json"
    assert ship_policy.main(["--bound", str(record), "--name", "drl_mtj_try"]) == 0
    assert (policies / "drl_mtj_try.npz").read_bytes() == record.with_suffix(".npz").read_bytes()
    notes = (policies / "drl_mtj_try.md").read_text()
    rec = json.loads(record.read_text())
    assert rec["command"] in notes and f"{rec['best']['validation_m'] * 1e3:.2f} mm" in notes
    assert ("is the start" in notes) == (rec["best"]["generation"] == 0)
    assert (policies / "drl_mtj_try_training.png").stat().st_size > 0
    before = snapshot(policies)
    capsys.readouterr()
    assert ship_policy.main(["--bound", str(record), "--name", "drl_mtj_try"]) == 2  # shipped already
    assert "--force" in capsys.readouterr().err and snapshot(policies) == before
    assert ship_policy.main(["--bound", str(tmp_path / "none.json"), "--name", "x"]) == 2
    assert "is not a direct search's record" in capsys.readouterr().err
    assert ship_policy.main([str(tmp_path), "--bound", str(record)]) == 2  # a run and a record: which?
    assert "one of them" in capsys.readouterr().err
