"""python -m hardware.emulator: the twin as the robot, on a pseudo-terminal and two MJPEG streams.

    python -m hardware.emulator [--rig configs/rig.toml] [--config configs/emulator.toml]
        [--time-scale F] [--seed N] [--fault SPEC ...] [--duration S] [--out DIR]

It prints the serial device, the camera sources and their calibration files to pass to
``python -m hardware.run`` (and writes them to ``DIR/emulator.json``), then runs until
Ctrl-C, SIGTERM or ``--duration`` seconds of simulated time.

Time scale: at start-up it measures what a simulated second costs this machine (physics,
cameras, bus; ``hardware.emulator.emulator``) and the time scale that keeps it with a margin
(``needed_time_scale``). Without ``--time-scale`` it runs at the larger of the config's and
that one, and the printed ``hardware.run`` command carries it; an explicit ``--time-scale``
is kept, with a warning on standard error when it is below the measured need. The
measurement and both scales are in emulator.json ("measured", "needed_time_scale",
"requested_time_scale", "time_scale").

Faults (``--fault``): see ``hardware.emulator.emulator`` (and ``--help``).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time

from tdcr_twin.rig.config import DEFAULT_RIG, RigConfig
from .emulator import FAULTS, Emulator, Fault
from .physics import DEFAULT_EMULATOR, EmulatorConfig

__all__ = ["Emulator", "Fault", "build_parser", "main"]  # Emulator and Fault: for imports of the old place

def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m hardware.emulator", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=FAULTS)
    p.add_argument("--rig", default=str(DEFAULT_RIG), help="rig file (the same as hardware.run's)")
    p.add_argument("--config", default=str(DEFAULT_EMULATOR), help="the emulated robot's unknowns")
    p.add_argument("--time-scale", type=float,
                   help="wall seconds per simulated second (default: the config's, raised to what this machine "
                        "keeps, measured at start-up)")
    p.add_argument("--seed", type=int)
    p.add_argument("--fault", action="append", default=[], help="fault injection, on the run's clock (see below)")
    p.add_argument("--duration", type=float, help="stop after SECONDS of simulated time")
    p.add_argument("--no-cameras", action="store_true", help="serial devices only")
    p.add_argument("--out", default="runs/emulator", help="where emulator.json and the camera models go")
    return p


def time_scale_lines(info: dict, *, explicit: bool) -> str:
    """The printed time scale and the measurement behind it (``Emulator.start``'s ``info``)."""
    scale, asked, need, m = info["time_scale"], info["requested_time_scale"], info["needed_time_scale"], info["measured"]
    why = ("as given" if explicit else "the config's" if scale == asked
           else f"the config's {asked:g} raised to what this machine keeps")
    return (f"time scale:     {scale:g} wall s per robot s ({why}"
            + ("; slower than real time)" if scale > 1 else ")") + "\n"
            f"measured:       {m['load_s']:.2f} s of work per robot s (physics {m['physics_s']:.2f}, cameras "
            f"{m['cameras_s']:.2f}, bus {m['bus_s']:.2f}) on {m['free_cores']:.1f} free cores: "
            f"time scale {need:g} or more")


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
    with Emulator(rig, cfg, faults=faults, cameras=not args.no_cameras, out=args.out,
                  choose_time_scale=args.time_scale is None) as emu:
        info = emu.start(args.duration)
        print(f"serial device:  {info['port']}")
        if "cameras" in info:
            print(f"cameras:        {','.join(info['cameras'])}")
            print(f"camera models:  {','.join(info['camera_models'])}")
        print(time_scale_lines(info, explicit=args.time_scale is not None))
        if args.time_scale is not None and args.time_scale < info["needed_time_scale"]:
            print(f"warning: --time-scale {args.time_scale:g} is below the time scale this machine keeps "
                  f"({info['needed_time_scale']:g}, measured above): expect late cycles, and hardware.run to end "
                  "\"done with problems\" (exit status 4)", file=sys.stderr)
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
