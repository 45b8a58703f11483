"""The emulator's time scale: what a simulated second costs this machine (measured at start-up)
and the time scale it suggests from that (``needed_time_scale``, ``suggest_time_scale``); the
command it prints carries the scale it runs at, and an explicit --time-scale is kept."""

import json
import math
import signal

import numpy as np
import pytest

from hardware.bus.servos import ServoBus
from tdcr_twin.rig.config import RigConfig
from hardware.emulator.emulator import (MAX_BUSY, RUN_PER_LOAD, TIME_SCALE_STEP, Emulator, MachineCost, free_cores,
                                        needed_time_scale, suggest_time_scale)
from hardware.emulator.physics import EmulatorConfig

LOADS = np.linspace(0.0, 6.0, 601)


def test_the_needed_time_scale_is_the_margined_need_rounded_up_to_half_steps():
    assert TIME_SCALE_STEP == 0.5
    for load in LOADS:
        for cores in (1.0, 1.5, 2.0, 3.7):
            need = needed_time_scale(load, cores)
            raw = RUN_PER_LOAD * load / (MAX_BUSY * cores)
            assert need == round(need / 0.5) * 0.5  # a multiple of 0.5
            assert need >= 0.5 and need >= raw - 1e-9 and need < max(raw, 0.5) + 0.5, (load, cores, need)
    # closed form: 1.5 x 1.2 s / (0.6 x 1.5 cores) = 2 exactly (not 2.5 from rounding); a
    # little more load is the next half step
    assert (RUN_PER_LOAD, MAX_BUSY) == (1.5, 0.6)
    assert needed_time_scale(1.2, 1.5) == 2.0 and needed_time_scale(1.21, 1.5) == 2.5
    assert needed_time_scale(0.0, 2.0) == 0.5


def test_the_need_grows_with_the_load_and_falls_with_the_free_cores():
    for cores in (1.0, 1.5, 2.0):
        needs = [needed_time_scale(load, cores) for load in LOADS]
        assert np.all(np.diff(needs) >= 0) and needs[-1] > needs[0]
    by_cores = [needed_time_scale(1.6, c) for c in np.linspace(1.0, 4.0, 31)]
    assert np.all(np.diff(by_cores) <= 0) and by_cores[-1] < by_cores[0]


def test_the_suggestion_is_never_below_the_config_s_and_an_explicit_one_is_kept():
    for requested in (0.5, 1.0, 2.0, 4.0, 7.3):
        chosen = [suggest_time_scale(load, 1.5, requested) for load in LOADS]
        assert np.all(np.diff(chosen) >= 0)  # monotone in the load
        assert all(c == max(requested, needed_time_scale(load, 1.5)) for c, load in zip(chosen, LOADS))
        assert min(chosen) == requested  # a light load keeps the config's
        # explicit: the user's, even far below the need (the emulator warns)
        assert {suggest_time_scale(load, 1.5, requested, explicit=True) for load in LOADS} == {requested}
    assert suggest_time_scale(1.61, 1.0, 1.0) == 4.5  # 1.5 x 1.61 / 0.6 = 4.03


@pytest.mark.parametrize("call, message", [
    (lambda: needed_time_scale(-0.1, 1.0), "load_s must be"), (lambda: needed_time_scale(math.nan, 1.0), "load_s"),
    (lambda: needed_time_scale(1.0, 0.0), "free_cores must be"), (lambda: needed_time_scale(1.0, math.inf), "free"),
    (lambda: suggest_time_scale(1.0, 1.0, 0.0), "requested time scale"),
    (lambda: suggest_time_scale(1.0, 1.0, math.nan), "requested time scale"),
])
def test_bad_measurements_and_scales_are_refused(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_free_cores_lie_between_one_and_the_cpus_of_this_process(monkeypatch):
    import os

    cpus = len(os.sched_getaffinity(0))
    assert 1.0 <= free_cores() <= cpus
    for others, free in ((0.0, cpus), (0.5, max(1.0, cpus - 0.5)), (50.0, 1.0)):  # 50: far busier than its cores
        monkeypatch.setattr(os, "getloadavg", lambda: (others, 0.0, 0.0))
        assert free_cores() == free, others


def test_start_measures_physics_cameras_and_bus_and_leaves_the_line_empty(tmp_path):
    rig = RigConfig.load()
    with Emulator(rig, EmulatorConfig.load(time_scale=2.0), out=tmp_path) as emu:
        info = emu.start()
        cost = emu.cost
        assert cost.physics_s > 0 and cost.bus_s > 0 and 1.0 <= cost.free_cores
        assert cost.cameras_s == pytest.approx(emu.cfg.camera_fps * emu.body.frame_cost_s) and cost.cameras_s > 0
        assert info["needed_time_scale"] == needed_time_scale(cost.load_s, cost.free_cores)
        assert info["time_scale"] == 2.0 == emu.cfg.time_scale  # the library keeps its config's
        saved = json.loads((tmp_path / "emulator.json").read_text())
        assert saved["measured"]["load_s"] == pytest.approx(cost.load_s)
        # the measurement's reads left nothing on the line: a host's PINGs get their answers
        bus = ServoBus(info["port"], baud=rig.baud, servo_ids=rig.servos.ids)
        bus.open()
        try:
            assert all(bus.ping(i) == 12 for i in rig.servos.ids)  # AX-12A model number
        finally:
            bus.close()


# --- python -m hardware.emulator -------------------------------------------------------------
@pytest.fixture
def run_main(tmp_path, monkeypatch, capsys):
    """``run_main(*args, load_s=None)``: ``python -m hardware.emulator`` in this process
    without cameras for 0.2 simulated seconds (the measured load replaced by ``load_s`` on one
    free core when given): (stdout, stderr, emulator.json)."""
    from hardware.emulator import __main__ as cli

    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    measure = Emulator.measure

    def run(*args, load_s=None):
        if load_s is not None:
            monkeypatch.setattr(Emulator, "measure", lambda self, physics_s: MachineCost(0.0, load_s, 0.0, 1.0))
        else:
            monkeypatch.setattr(Emulator, "measure", measure)
        out = tmp_path / "emulator"
        assert cli.main(["--no-cameras", "--duration", "0.2", "--out", str(out), *args]) == 0
        printed = capsys.readouterr()
        return printed.out, printed.err, json.loads((out / "emulator.json").read_text())

    yield run
    for s, h in handlers.items():
        signal.signal(s, h)


def printed_scale(out: str, info: dict) -> float:
    """The time scale the printed hardware.run command runs at: the printed command names the
    emulator's folder (``--emulator DIR``, whose emulator.json hardware.run reads), the
    explicit form in emulator.json carries the scale."""
    (line,) = [line for line in out.splitlines() if line.startswith("run:")]
    words = line.split()
    assert words[words.index("--emulator") + 1] == info["out"] and "--time-scale" not in words
    words = info["run_command_explicit"].split()
    return float(words[words.index("--time-scale") + 1])


def test_the_printed_command_carries_the_time_scale_the_emulator_runs_at(run_main):
    # a measured load this machine cannot keep at the config's time scale 1: raised
    out, err, info = run_main(load_s=1.61)
    assert printed_scale(out, info) == info["time_scale"] == 4.5 == info["needed_time_scale"]
    assert info["requested_time_scale"] == 1.0 and "--time-scale 4.5 " in info["run_command_explicit"]
    assert "time scale:     4.5 wall s per robot s (the config's 1 raised to what this machine keeps" in out
    assert "on 1.0 free cores: time scale 4.5 or more" in out and "warning" not in err
    # an explicit --time-scale below the need: kept, with a warning
    out, err, info = run_main("--time-scale", "1.5", load_s=1.61)
    assert printed_scale(out, info) == info["time_scale"] == 1.5 and info["needed_time_scale"] == 4.5
    assert "(as given; slower than real time)" in out
    assert "warning: --time-scale 1.5 is below the time scale this machine keeps (4.5, measured above)" in err
    # at or above the need: no warning
    _, err, info = run_main("--time-scale", "5", load_s=1.61)
    assert info["time_scale"] == 5.0 and "warning" not in err


def test_the_real_measurement_decides_the_printed_scale(run_main):
    out, _, info = run_main()
    m = info["measured"]
    assert m["cameras_s"] == 0.0 and m["physics_s"] > 0  # no cameras here
    expected = suggest_time_scale(m["load_s"], m["free_cores"], 1.0)
    assert printed_scale(out, info) == info["time_scale"] == expected
