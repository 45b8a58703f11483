"""python -m hardware.emulator: the twin as the robot, on a pseudo-terminal and two MJPEG streams.

    python -m hardware.emulator [--rig configs/rig.toml] [--config configs/emulator.toml]
        [--time-scale F] [--seed N] [--fault SPEC ...] [--duration S] [--out DIR]

It prints the serial device, the camera sources and their calibration files to pass to
``python -m hardware.run`` (and writes them to ``DIR/emulator.json``), then runs until
Ctrl-C, SIGTERM or ``--duration`` seconds of simulated time.

Faults (``--fault``): see ``hardware.emulator.emulator`` (and ``--help``).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time

from ..config import DEFAULT_RIG, RigConfig
from .emulator import FAULTS, Emulator, Fault
from .physics import DEFAULT_EMULATOR, EmulatorConfig

__all__ = ["Emulator", "Fault", "build_parser", "main"]  # Emulator and Fault: for imports of the old place

def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m hardware.emulator", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=FAULTS)
    p.add_argument("--rig", default=str(DEFAULT_RIG), help="rig file (the same as hardware.run's)")
    p.add_argument("--config", default=str(DEFAULT_EMULATOR), help="the emulated robot's unknowns")
    p.add_argument("--time-scale", type=float, help="wall seconds per simulated second (default: the config's)")
    p.add_argument("--seed", type=int)
    p.add_argument("--fault", action="append", default=[], help="fault injection, on the run's clock (see below)")
    p.add_argument("--duration", type=float, help="stop after SECONDS of simulated time")
    p.add_argument("--no-cameras", action="store_true", help="serial devices only")
    p.add_argument("--out", default="runs/emulator", help="where emulator.json and the camera models go")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        rig = RigConfig.load(args.rig)
        cfg = EmulatorConfig.load(args.config, time_scale=args.time_scale, seed=args.seed)
        faults = [Fault.parse(f) for f in args.fault]
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: stop.set())
    with Emulator(rig, cfg, faults=faults, cameras=not args.no_cameras, out=args.out) as emu:
        info = emu.start(args.duration)
        print(f"serial device:  {info['port']}")
        if "cameras" in info:
            print(f"cameras:        {','.join(info['cameras'])}")
            print(f"camera models:  {','.join(info['camera_models'])}")
        print(f"time scale:     {cfg.time_scale:g} wall s per robot s"
              + (" (slower than real time)" if cfg.time_scale > 1 else ""))
        print(f"robot:          {info['robot']}; faults: {', '.join(args.fault) or 'none'}"
              + (" (seconds from the run's torque-on)" if args.fault else ""))
        print(f"run:            {info['run_command']}", flush=True)
        while not stop.is_set() and emu.alive() and emu.error is None:
            time.sleep(0.1)
        if emu.error is not None:
            print(f"error: the emulator stopped: {emu.error!r}", file=sys.stderr)
            return 1
        print(f"emulator stopped at t = {emu.body.twin.time_s:.2f} s; "
              f"largest lag behind the time scale {emu.body.behind_s * 1e3:.0f} ms", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
