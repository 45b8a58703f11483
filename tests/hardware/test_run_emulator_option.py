"""``python -m hardware.run --emulator DIR``: the port, cameras, camera models and time scale
come from the DIR/emulator.json of a running emulator; anything that contradicts it, or an
emulator that is not running, is refused with a line that says how to start one."""

import json
import os
import subprocess
import sys

import pytest

from hardware.run import BadInput, build_parser, connect
from tests.hardware.emulated_runs import ROOT, torque_enabled


def write_info(folder, **info):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "emulator.json").write_text(json.dumps(info))
    return folder


@pytest.fixture
def pty_port():
    """A serial device that exists while the test runs (a pseudo-terminal's slave end)."""
    master, slave = os.openpty()
    yield os.ttyname(slave)
    os.close(master)
    os.close(slave)


def parse(*argv):
    return build_parser().parse_args(list(argv))


def test_the_emulator_json_gives_port_cameras_models_and_time_scale(tmp_path, pty_port):
    folder = write_info(tmp_path / "emu", port=pty_port, time_scale=2.5, pid=os.getpid(), running=True,
                        cameras=["http://h/cam_xz.mjpg", "http://h/cam_yz.mjpg"],
                        camera_models=["a/cam_xz.json", "a/cam_yz.json"])
    args = parse("--emulator", str(folder))
    connect(args)
    assert args.port == pty_port and args.time_scale == 2.5
    assert args.cameras == "http://h/cam_xz.mjpg,http://h/cam_yz.mjpg"
    assert args.camera_models == "a/cam_xz.json,a/cam_yz.json"
    # the emulator's own time scale, given again, is accepted
    args = parse("--emulator", str(folder), "--time-scale", "2.5")
    connect(args)
    assert args.time_scale == 2.5


@pytest.mark.parametrize("extra, message", [
    (["--port", "/dev/ttyUSB0"], "leave out --port"),
    (["--cameras", "0,1", "--camera-models", "a.json,b.json"], "leave out --cameras, --camera-models"),
    (["--time-scale", "1"], "--time-scale 1 differs from the emulator's 2.5"),
])
def test_what_contradicts_the_emulator_is_refused(tmp_path, pty_port, extra, message):
    folder = write_info(tmp_path / "emu", port=pty_port, time_scale=2.5, pid=os.getpid(), running=True)
    with pytest.raises(BadInput, match=message):
        connect(parse("--emulator", str(folder), *extra))


def test_an_emulator_that_is_not_running_is_refused_with_how_to_start_one(tmp_path, pty_port):
    start = "python -m hardware.emulator --out "
    with pytest.raises(BadInput, match=f"no emulator is running in .*: start it .*{start}"):
        connect(parse("--emulator", str(tmp_path / "none")))
    stopped = write_info(tmp_path / "stopped", port=pty_port, time_scale=2.0, pid=os.getpid(), running=False)
    with pytest.raises(BadInput, match="is no longer running"):
        connect(parse("--emulator", str(stopped)))
    gone = write_info(tmp_path / "gone", port="/dev/pts/does-not-exist", time_scale=2.0, pid=os.getpid(), running=True)
    with pytest.raises(BadInput, match="its port /dev/pts/does-not-exist is gone"):
        connect(parse("--emulator", str(gone)))
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    crashed = write_info(tmp_path / "crashed", port=pty_port, time_scale=2.0, pid=dead.pid, running=True)
    with pytest.raises(BadInput, match="is no longer running"):
        connect(parse("--emulator", str(crashed)))
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "emulator.json").write_text("{not json")
    with pytest.raises(BadInput, match="cannot be read"):
        connect(parse("--emulator", str(tmp_path / "broken")))
    with pytest.raises(BadInput, match="--port DEVICE .* or --emulator DIR"):
        connect(parse())


def test_a_refused_emulator_run_exits_2_with_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "hardware.run", "--emulator", str(tmp_path / "none"),
                           "--out", str(tmp_path / "run")], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"error: no emulator is running in {tmp_path / 'none'} ({tmp_path / 'none' / 'emulator.json'} does not "
        f"exist): start it in another terminal: python -m hardware.emulator --out {tmp_path / 'none'}"]
    assert not (tmp_path / "run").exists()


def test_estop_through_the_emulators_folder_and_a_stopped_emulator_is_refused(emulator):
    emu = emulator()
    folder = emu.info["out"]
    info = json.loads((emu.out / "emulator.json").read_text())
    assert info["running"] is True and info["pid"] == os.getpid() and info["port"] == emu.info["port"]
    with emu.lock:
        for s in emu.servos:
            s.set("torque_enable", 1)
    proc = subprocess.run([sys.executable, "-m", "hardware.run", "--emulator", folder, "--estop"], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert not any(torque_enabled(emu))
    emu.stop()
    assert json.loads((emu.out / "emulator.json").read_text())["running"] is False
    proc = subprocess.run([sys.executable, "-m", "hardware.run", "--emulator", folder, "--estop"], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "is no longer running" in proc.stderr
