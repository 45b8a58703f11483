"""The sim-to-real commands of ``tdcr-twin``: validate-kinematics, identify, report.

``main`` is the installed ``tdcr-twin`` command: the twin's commands (``tdcr_twin.cli``)
with these added. ``python -m sim2real.cli`` is the same command."""

from __future__ import annotations

import argparse
import sys

from tdcr_twin.rig.config import DEFAULT_RIG

DEFAULT_RIG_NAME = "configs/rig.toml"  # identify's --rig default: DEFAULT_RIG, named as the help shows it
from tdcr_twin import cli as twin_cli
from tdcr_twin.robot import load

from .identify import PARAMETERS as ID_PARAMETERS

PROGRESS_EVERY = 10  # identify: a progress line after every this many replays (about 16 s on one core)


def cmd_validate_kinematics(args) -> int:
    """Section 5.3: harmonic inputs on the robot (with --port) or the emulator (with
    --emulator DIR), recorded by ``python -m hardware.run``, or an existing log (--log); FK and
    J dL/dt against the camera; table and Figure 12-style plot."""
    import json
    import subprocess
    from pathlib import Path

    from .kinematics import from_log, plot_validation

    out = Path(args.out)
    log = Path(args.log) if args.log else out / "log.csv"
    run_code = 0
    if args.port and args.emulator:
        raise ValueError("give --port (the robot) or --emulator DIR (a running emulator), not both")
    if args.port or args.emulator:
        if args.port:
            if not (args.cameras and args.camera_models):
                raise ValueError("with --port, --cameras and --camera-models are needed too")
            where = ["--port", args.port, "--cameras", args.cameras, "--camera-models", args.camera_models,
                     "--time-scale", str(args.time_scale or 1.0)]
        else:  # hardware.run reads the rest from DIR/emulator.json and refuses what contradicts it
            where = ["--emulator", args.emulator] + (["--time-scale", str(args.time_scale)] if args.time_scale else [])
            where += [f for f, v in (("--cameras", args.cameras), ("--camera-models", args.camera_models)) if v
                      for f in (f, v)]
        cmd = [sys.executable, "-m", "hardware.run", *where, "--harmonic", args.harmonic, "--out", str(out),
               "--no-progress"]
        if args.steps:
            cmd += ["--steps", args.steps]
        if args.rig:
            cmd += ["--rig", args.rig]
        run_code = subprocess.call(cmd)
        if run_code == 2:  # hardware.run has said what is wrong with the arguments
            return run_code
        if run_code not in (0, 4):  # 4: the recording is complete but has problems (hardware.run --help)
            print(f"the harmonic run ended with status {run_code} (see {out / 'summary.json'})", file=sys.stderr)
            return run_code
        if run_code == 4:
            status = json.loads((out / "summary.json").read_text())["status"]
            print(f"warning: the harmonic run ended {status}; validating it anyway (exit status 4)", file=sys.stderr)
    elif not args.log:
        raise ValueError("give --log FILE, or --emulator DIR, or --port with --cameras and --camera-models to record one")
    robot = load(args.robot)
    res = from_log(robot, log, phase=None if args.all_phases else "harmonic", window=args.window)
    m = res.metrics
    out.mkdir(parents=True, exist_ok=True)
    plot_validation(res, out / "kinematics.png", title=f"{robot.name}: kinematics and Jacobian against the camera")
    (out / "kinematics.json").write_text(json.dumps(m, indent=2))
    fk, fk0, v = m["fk_rmse_m"], m["fk_rmse_offset_removed_m"], m["velocity_rmse_m_s"]
    print(f"{m['samples']} camera samples every {m['sample_period_s'] * 1e3:.0f} ms")
    print(f"{'':28} {'x':>8} {'y':>8} {'z':>8} {'norm':>8}")
    print(f"{'FK RMSE [mm]':28}" + "".join(f" {fk[a] * 1e3:8.2f}" for a in ("x", "y", "z", "norm")))
    print(f"{'FK RMSE, offset removed [mm]':28}" + "".join(f" {fk0[a] * 1e3:8.2f}" for a in ("x", "y", "z", "norm")))
    print(f"{'J dL/dt RMSE [mm/s]':28}" + "".join(f" {v[a] * 1e3:8.2f}" for a in ("x", "y", "z", "norm")))
    print(f"(camera speed RMS {m['camera_speed_rms_m_s'] * 1e3:.1f} mm/s); wrote {out / 'kinematics.png'}")
    return run_code


def cmd_identify(args) -> int:
    """Fit the twin's uncertain parameters to a hardware log (sim2real.identify)."""
    import time

    from .identify import LogReplay, ServoDrive, identify, write_outputs

    robot = load(args.robot)
    fit = [f.strip() for f in args.fit.split(",") if f.strip()]
    bad = [f for f in fit if f not in ID_PARAMETERS]
    if bad:
        raise ValueError(f"--fit: unknown parameter(s) {bad}; choose from {', '.join(ID_PARAMETERS)}")
    rig = DEFAULT_RIG if args.rig == DEFAULT_RIG_NAME else args.rig  # the help names it relative to the checkout
    replay = LogReplay(robot, ServoDrive.from_rig_toml(rig), args.log)
    t0 = time.time()
    print(f"{len(replay.t_cam)} camera samples over {replay.t_cam[-1] - replay.t_cam[0]:.1f} s; fitting "
          f"{', '.join(fit)} on the first {args.train_fraction:.0%}", file=sys.stderr)
    if "camera_delay_s" in fit and "damping_scale" in fit and "steps" not in replay.phases:
        print("note: the log has no step inputs; on harmonic inputs alone the camera delay and the damping "
              "trade off (record with python -m hardware.run --steps)", file=sys.stderr)
    ident = identify(replay, fit=fit, train_fraction=args.train_fraction, max_nfev=args.max_nfev,
                     progress_every=0 if args.no_progress else PROGRESS_EVERY)
    summary = write_outputs(ident, replay, args.out, command="tdcr-twin " + " ".join(sys.argv[1:]))
    v, r = summary["values"], summary["rmse_m"]
    for name in fit:
        print(f"  {name:<20} {v[name]:.4g}")
    print(f"tip RMSE, held-out part: nominal {r['nominal']['held_out'] * 1e3:.2f} mm -> identified "
          f"{r['fitted']['held_out'] * 1e3:.2f} mm (training part {r['nominal']['train'] * 1e3:.2f} -> "
          f"{r['fitted']['train'] * 1e3:.2f} mm); {ident.evaluations} replays, {time.time() - t0:.0f} s")
    print(f"wrote {args.out}/identified.json, robot.toml, emulator.toml, identify.png")
    return 0


def cmd_report(args) -> int:
    """The transfer report (sim2real.report)."""
    from .report import main as report

    only = [s.strip() for s in args.only.split(",")] if args.only else None
    return report(args.out, only)


def add_commands(sub) -> None:
    """Add validate-kinematics, identify and report to the subparsers ``sub``."""
    kv = sub.add_parser("validate-kinematics", help="FK and Jacobian against the camera (harmonic inputs)")
    kv.add_argument("--robot", default="long", help="preset name or robot TOML (the rig's robot)")
    kv.add_argument("--log", help="an existing hardware log (log.csv)")
    kv.add_argument("--port", help="record first: the robot's serial device")
    kv.add_argument("--emulator", metavar="DIR",
                    help="record first, on the running emulator of DIR (as hardware.run --emulator)")
    kv.add_argument("--cameras", help="with --port: two camera sources A,B")
    kv.add_argument("--camera-models", help="with --port: their calibration files A.json,B.json")
    kv.add_argument("--rig", help="when recording: rig file (default configs/rig.toml)")
    kv.add_argument("--time-scale", type=float,
                    help="when recording: as for hardware.run (default 1; with --emulator the emulator's)")
    kv.add_argument("--harmonic", default="5,6,2", help="when recording: AMP_MM,PERIOD_S,CYCLES of the inputs")
    kv.add_argument("--steps", help="when recording: then AMP_MM,HOLD_S,COUNT steps of the bend in the same log, "
                    "for tdcr-twin identify (e.g. 4,0.8,20)")
    kv.add_argument("--window", type=int, default=9, help="Savitzky-Golay window [camera samples]")
    kv.add_argument("--all-phases", action="store_true", help="use every logged row, not only the harmonic phase")
    kv.add_argument("--out", required=True, help="output folder")
    kv.set_defaults(func=cmd_validate_kinematics)

    idf = sub.add_parser("identify", help="fit the twin's uncertain parameters to a hardware log",
                         description="Fit the twin's uncertain parameters to a hardware log; writes identified.json, "
                                     "robot.toml (fitted Young's modulus), emulator.toml (fitted damping and "
                                     "friction) and identify.png into --out.",
                         formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    idf.add_argument("--log", required=True, help="hardware log (log.csv of python -m hardware.run)")
    idf.add_argument("--robot", default="long", help="preset name or robot TOML (the rig's robot)")
    idf.add_argument("--rig", default=DEFAULT_RIG_NAME,
                     help="rig file the log was recorded with (pulley, zero ticks, series stiffness; the default is "
                          "the checkout's)")
    idf.add_argument("--fit", default="stiffness_scale,damping_scale,tendon_friction_n,camera_delay_s",
                     help="comma-separated parameters to fit (others nominal), from: "
                          f"{', '.join(ID_PARAMETERS)}; damping and camera_delay_s separate only on a "
                          "log with steps (python -m hardware.run --steps)")
    idf.add_argument("--train-fraction", type=float, default=0.7, help="first part of the log that fits")
    idf.add_argument("--max-nfev", type=int, default=60,
                     help="most least-squares evaluations; the finite-difference Jacobian's replays come on top")
    idf.add_argument("--out", required=True, help="output folder")
    idf.add_argument("--no-progress", action="store_true",
                     help=f"no progress line on stderr every {PROGRESS_EVERY} replays of the fit")
    idf.set_defaults(func=cmd_identify)

    from .report import PROGRESS_S, durations

    rp = sub.add_parser("report", help="the transfer report: kinematics, identification, measured data, transfer "
                                       "(about 20 min)",
                        description="The transfer report: runs the steps, each in its own process, and writes "
                                    f"OUT/report.md. Steps: {durations()}. Progress goes to stderr: each command "
                                    f"as it starts and ends, and while it runs a line every {PROGRESS_S:g} s with "
                                    "the seconds elapsed and its latest output line.")
    rp.add_argument("--out", required=True, help="output folder (report.md, plots, parts/)")
    rp.add_argument("--only", metavar="STEPS", help=f"re-run only these steps, comma-separated, from: {durations()}; "
                                                    "the others' saved outputs are kept")
    rp.set_defaults(func=cmd_report)


def main(argv=None) -> int:
    return twin_cli.main(argv, extensions=(add_commands,))


if __name__ == "__main__":
    sys.exit(main())
