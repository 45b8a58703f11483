"""The tdcr-twin command line: one subcommand per job (``tdcr-twin COMMAND --help`` for each)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from . import robot as robot_mod
from .robot import RobotDescriptionError
from .statics import PCCStatics, StaticsConvergenceError

EXIT_BAD_INPUT = 2  # every command: bad arguments or input files
EXIT_NOT_SETTLED = 3  # twin-statics: the twin did not settle
EXIT_DID_NOT_TRACK = 4  # track: pre-roll timed out, diverged or saturated (evaluation module docstring)


def _vector(n: int | None, what: str):
    def parse(text: str) -> np.ndarray:
        try:
            values = np.array([float(x) for x in text.split(",")])
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what} must be comma-separated numbers, got {text!r}") from None
        if n is not None and values.size != n:
            raise argparse.ArgumentTypeError(f"{what} needs {n} numbers, got {values.size} in {text!r}")
        return values

    return parse


def _robot_from_args(args) -> robot_mod.Robot:
    if args.robot:
        return robot_mod.load_toml(args.robot)
    return robot_mod.preset(args.preset)


def cmd_statics(args) -> int:
    robot = _robot_from_args(args)
    if args.tensions.size != robot.n_tendons:
        raise ValueError(f"robot {robot.name!r} has {robot.n_tendons} tendons, got {args.tensions.size} tensions")
    res = PCCStatics(robot).solve(args.tensions, gravity_m_s2=args.gravity)
    limit = robot.tendons.working_limit_n
    if args.tensions.max() > limit:
        print(f"tdcr-twin: note: tensions above the working limit of {limit:g} N (the model allows up to the "
              f"tendon limit, {robot.tendons.tendon_limit_n:g} N); the twin and the controllers stop at "
              f"{limit:g} N", file=sys.stderr)
    gravity = robot.gravity_m_s2 if args.gravity is None else tuple(args.gravity)
    if args.json:
        print(json.dumps({
            "robot": robot.name,
            "tensions_n": res.tensions_n.tolist(),
            "gravity_m_s2": list(gravity),
            "tip_m": res.tip_m.tolist(),
            "disk_positions_m": res.disk_positions_m.tolist(),
            "tendon_lengths_m": res.tendon_lengths_m.tolist(),
            "residual_nm": res.residual_nm,
            "iterations": res.iterations,
        }))
        return 0
    print(f"robot {robot.name}, tensions {np.array2string(res.tensions_n, precision=3)} N, "
          f"gravity {gravity} m/s^2")
    print(f"tip [m]: {res.tip_m[0]: .6f} {res.tip_m[1]: .6f} {res.tip_m[2]: .6f}  "
          f"(residual {res.residual_nm:.1e} N m, {res.iterations} iterations)")
    print("disk positions [m] (base first):")
    for j, p in enumerate(res.disk_positions_m):
        print(f"  {j:3d}  {p[0]: .6f} {p[1]: .6f} {p[2]: .6f}")
    return 0


def cmd_twin_statics(args) -> int:
    from .twin import Twin

    robot = _robot_from_args(args)
    if args.gravity is not None:
        robot = robot.with_gravity(args.gravity)
    if args.tensions.size != robot.n_tendons:
        raise ValueError(f"robot {robot.name!r} has {robot.n_tendons} tendons, got {args.tensions.size} tensions")
    twin = Twin(robot)
    twin.set_tensions(args.tensions)
    res = twin.settle(tol_m_s=args.tol)
    tip, disks = twin.tip_position(), twin.disk_positions()
    if args.json:
        print(json.dumps({
            "robot": robot.name,
            "tensions_n": args.tensions.tolist(),
            "gravity_m_s2": list(robot.gravity_m_s2),
            "tip_m": tip.tolist(),
            "disk_positions_m": disks.tolist(),
            "tendon_lengths_m": twin.tendon_lengths().tolist(),
            "settled": res.converged,
            "settle_time_s": res.time_s,
            "max_speed_m_s": res.max_speed,
        }))
        return 0 if res.converged else EXIT_NOT_SETTLED
    print(f"twin of {robot.name}, tensions {np.array2string(args.tensions, precision=3)} N, "
          f"gravity {robot.gravity_m_s2} m/s^2")
    state = "settled" if res.converged else "NOT settled"
    print(f"tip [m]: {tip[0]: .6f} {tip[1]: .6f} {tip[2]: .6f}  ({state} after {res.time_s:.2f} s simulated, "
          f"max speed {res.max_speed:.1e} m/s)")
    print("disk positions [m] (base first):")
    for j, p in enumerate(disks):
        print(f"  {j:3d}  {p[0]: .6f} {p[1]: .6f} {p[2]: .6f}")
    return 0 if res.converged else EXIT_NOT_SETTLED


def cmd_render(args) -> int:
    from .render import tension_sweep_video

    robot = _robot_from_args(args)
    if args.tensions is not None and args.tensions.size != robot.n_tendons:
        raise ValueError(f"robot {robot.name!r} has {robot.n_tendons} tendons, got {args.tensions.size} tensions")
    if not args.seconds > 0:
        raise ValueError(f"--seconds must be > 0, got {args.seconds}")
    out = tension_sweep_video(robot, args.out, seconds=args.seconds, camera=args.camera,
                              tensions_n=args.tensions, width=args.width, height=args.height)
    print(f"wrote {out['path']}: {out['frames']} frames at {out['fps']:.1f} fps from camera {args.camera}")
    return 0


def cmd_track(args) -> int:
    from .control import Gains
    from .control.baselines import make_controller
    from .evaluation import run_tracking
    from .statics import PCCStatics
    from .trajectories import check_reachable, load as load_trajectory

    robot = _robot_from_args(args)
    traj = load_trajectory(args.trajectory)
    if not args.no_check:
        print(f"checking that {traj.name} is in the workspace of {robot.name} ...", file=sys.stderr)
        check_reachable(traj, PCCStatics(robot), max_tension_n=robot.tendons.working_limit_n, samples=12)
    gains = Gains.from_vector(args.gains) if args.gains is not None else None
    tuner, params = make_controller(args.controller, robot.name, args.plant, law=args.law, gains=gains,
                                    policy=args.policy, dt_s=args.dt, use_h=args.mtj)
    law = params.law
    label = f"{args.controller} MTJ, {law} law"
    run = run_tracking(robot, tuner, args.plant, traj, args.out, label=label, params=params,
                       duration_s=args.duration, from_rest=args.from_rest,
                       video=args.plant == "twin" and not args.no_video,
                       camera=args.camera)
    r = run["metrics"]["rmse_m"]
    print(f"RMSE x {r['x'] * 1e3:.2f} mm, y {r['y'] * 1e3:.2f} mm, z {r['z'] * 1e3:.2f} mm, "
          f"norm {r['norm'] * 1e3:.2f} mm; wrote {', '.join(str(f) for f in run['files'].values())}", file=sys.stderr)
    for message in run["metrics"]["problems"].values():
        print(f"tdcr-twin: warning: {message}", file=sys.stderr)
    if args.json:
        print(json.dumps({"controller": args.controller, "law": law, "plant": args.plant, "trajectory": traj.name,
                          "robot": robot.name, **run["metrics"]}))
    return 0 if run["metrics"]["tracked"] else EXIT_DID_NOT_TRACK


def cmd_validate_kinematics(args) -> int:
    """Section 5.3: harmonic inputs on the robot or the emulator (with --port), or an existing
    log (--log); FK and J dL/dt against the camera; table and Figure 12-style plot."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    from .kinematics_validation import from_log, plot_validation

    out = Path(args.out)
    log = Path(args.log) if args.log else out / "log.csv"
    run_code = 0
    if args.port:
        if not (args.cameras and args.camera_models):
            raise ValueError("with --port, --cameras and --camera-models are needed too")
        cmd = [sys.executable, "-m", "hardware.run", "--port", args.port, "--cameras", args.cameras,
               "--camera-models", args.camera_models, "--time-scale", str(args.time_scale),
               "--harmonic", args.harmonic, "--out", str(out), "--no-progress"]
        if args.steps:
            cmd += ["--steps", args.steps]
        if args.rig:
            cmd += ["--rig", args.rig]
        run_code = subprocess.call(cmd)
        if run_code not in (0, 4):  # 4: the recording is complete but has problems (hardware.run --help)
            print(f"the harmonic run ended with status {run_code} (see {out / 'summary.json'})", file=sys.stderr)
            return run_code
        if run_code == 4:
            status = json.loads((out / "summary.json").read_text())["status"]
            print(f"warning: the harmonic run ended {status}; validating it anyway (exit status 4)", file=sys.stderr)
    elif not args.log:
        raise ValueError("give --log FILE, or --port with --cameras and --camera-models to record one")
    robot = robot_mod.load(args.robot)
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
    """Fit the twin's uncertain parameters to a hardware log (tdcr_twin.identify)."""
    import sys
    import time

    from .identify import PARAMETERS, LogReplay, ServoDrive, identify, write_outputs

    robot = robot_mod.load(args.robot)
    fit = [f.strip() for f in args.fit.split(",") if f.strip()]
    bad = [f for f in fit if f not in PARAMETERS]
    if bad:
        raise ValueError(f"--fit: unknown parameter(s) {bad}; choose from {', '.join(PARAMETERS)}")
    replay = LogReplay(robot, ServoDrive.from_rig_toml(args.rig), args.log)
    t0 = time.time()
    print(f"{len(replay.t_cam)} camera samples over {replay.t_cam[-1] - replay.t_cam[0]:.1f} s; fitting "
          f"{', '.join(fit)} on the first {args.train_fraction:.0%}", file=sys.stderr)
    if "camera_delay_s" in fit and "damping_scale" in fit and "steps" not in replay.phases:
        print("note: the log has no step inputs; on harmonic inputs alone the camera delay and the damping "
              "trade off (record with python -m hardware.run --steps)", file=sys.stderr)
    ident = identify(replay, fit=fit, train_fraction=args.train_fraction, max_nfev=args.max_nfev)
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
    """The transfer report (tdcr_twin.report)."""
    from .report import main as report

    only = [s.strip() for s in args.only.split(",")] if args.only else None
    return report(args.out, only)


def cmd_robot_show(args) -> int:
    robot = robot_mod.load(args.name)
    print(robot_mod.dumps_toml(robot), end="")
    bb = robot.backbone
    print("\n# derived")
    print(f"# total length {robot.total_length_m:.4g} m, {robot.n_segments} segments, "
          f"{robot.n_tendons} tendons, {robot.n_disks} disks above the base")
    print(f"# backbone I = {bb.second_moment_m4:.4g} m^4, EI = {bb.bending_stiffness_nm2:.4g} N m^2, "
          f"GJ = {bb.torsional_stiffness_nm2:.4g} N m^2")
    print(f"# tendon end disks {robot.tendon_end_disk.tolist()}")
    return 0


def cmd_demo(args) -> int:
    from .demo import run_demo

    run_demo(Path(args.out))
    return 0


def _robot_and_tensions(parser, *, tensions_required: bool, tensions_help: str, gravity: bool = True) -> None:
    """The arguments every shape command shares: which robot, its tensions, gravity."""
    src = parser.add_mutually_exclusive_group()
    src.add_argument("--preset", default="default", choices=sorted(robot_mod.PRESETS), help="built-in robot")
    src.add_argument("--robot", metavar="FILE.toml", help="robot description file")
    parser.add_argument("--tensions", required=tensions_required, type=_vector(None, "--tensions"),
                        metavar="T1,...,T6", help=tensions_help)
    if gravity:
        parser.add_argument("--gravity", type=_vector(3, "--gravity"), metavar="GX,GY,GZ",
                            help="gravity vector [m/s^2] overriding the robot's; 0,0,0 turns it off; "
                                 "write --gravity=-9.81,0,0 for a leading minus sign")


def build_parser() -> argparse.ArgumentParser:
    from .evaluation import DIVERGED_MIN_ERROR_M, DIVERGED_PATH_FRACTION, SATURATED_SHARE
    from .identify import PARAMETERS as ID_PARAMETERS
    from .trajectories import BUILT_IN

    p = argparse.ArgumentParser(prog="tdcr-twin", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    st = sub.add_parser("statics", help="equilibrium shape for given tendon tensions (PCC model)")
    _robot_and_tensions(st, tensions_required=True,
                        tensions_help="tendon tensions [N], comma-separated, within [0, tendon limit]: the model "
                                      "goes up to the tendon's rated load (394 N by default), above the working "
                                      "limit (147 N) that bounds twin-statics and the controllers, with a note")
    st.add_argument("--json", action="store_true", help="print one JSON object")
    st.set_defaults(func=cmd_statics)

    ts = sub.add_parser("twin-statics", help="equilibrium shape of the MuJoCo twin (settled) for given tensions")
    _robot_and_tensions(ts, tensions_required=True,
                        tensions_help="tendon tensions [N], comma-separated, within [0, working limit]: "
                                      "the twin's motors stop there (147 N by default)")
    ts.add_argument("--tol", type=float, default=1e-6, help="settled when every disk is slower than this [m/s]")
    ts.add_argument("--json", action="store_true", help="print one JSON object")
    ts.set_defaults(func=cmd_twin_statics)

    rd = sub.add_parser("render", help="MP4 of the twin under constant tensions, or a tension sweep")
    _robot_and_tensions(rd, tensions_required=False, gravity=False,
                        tensions_help="constant tensions [N]; without it, each tendon is pulled in turn")
    rd.add_argument("--seconds", type=float, default=6.0, help="simulated (= video) duration [s]")
    rd.add_argument("--out", required=True, metavar="FILE.mp4", help="output video")
    rd.add_argument("--camera", default="cam_iso", help="cam_xz, cam_yz or cam_iso")
    rd.add_argument("--width", type=int, default=640)
    rd.add_argument("--height", type=int, default=480)
    rd.set_defaults(func=cmd_render)

    tr = sub.add_parser(
        "track", help="closed-loop tracking of a reference path, with table, plots and video",
        description="Closed-loop tracking of a reference path: pre-roll to the path's first point, then the "
                    "path; writes results.md, metrics.json, timeseries.csv, tracking.png (and tracking.mp4).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=f"""exit status:
  0  the run tracked
  {EXIT_BAD_INPUT}  bad input: arguments, robot or path file, or a path outside the workspace
  {EXIT_DID_NOT_TRACK}  the run did not track; a warning on standard error says why, and metrics.json,
     results.md and the --json line hold "tracked": false and "problems":
       preroll_timed_out  the tip was not within 1 mm of the path's first point after 20 s
       diverged           a non-finite tip or tension, a failed plant (simulation or statics),
                          or a tip error above max({DIVERGED_MIN_ERROR_M * 1e3:g} mm, {DIVERGED_PATH_FRACTION:g} x \
the path's bounding-box diagonal)
       saturated          a tension at the working limit in more than {SATURATED_SHARE:.0%} of the control \
periods""")
    src = tr.add_mutually_exclusive_group()
    src.add_argument("--preset", default="default", choices=sorted(robot_mod.PRESETS), help="built-in robot")
    src.add_argument("--robot", metavar="FILE.toml", help="robot description file")
    tr.add_argument("--controller", choices=["fixed", "fuzzy", "drl"], default="fixed")
    tr.add_argument("--policy", metavar="FILE.npz", help="with --controller drl: the actor file "
                    "(default: the one shipped for the robot, tdcr_twin/policies/drl_mtj_NAME.npz)")
    tr.add_argument("--gains", type=_vector(9, "--gains"), metavar="KPx,...,KDz",
                    help="fixed gains (eq. 14 order; default: the tuned baseline, per arm and plant for the compliance law, "
                         "per arm for the paper law; compliance law units: K_P [-], K_I [1/s], K_D [s])")
    tr.add_argument("--mtj", action="store_true", help="use the MTJ term h (default: plain transpose Jacobian, "
                    "which the baseline search chose)")
    tr.add_argument("--law", choices=["compliance", "paper"],
                    help="MTJ law. compliance (default for fixed and fuzzy): gains normalized by the arm's local "
                         "compliance, integral in tendon space (docs/workspace_control.md), with the baselines tuned "
                         "for the robot and --plant; paper: the paper's eqs. 6-11 with the paper law's baselines, for "
                         "the paper's tables. drl runs the law its actor file names (the actor shipped for the "
                         "robot and --plant, or --policy)")
    tr.add_argument("--plant", choices=["pcc", "twin"], default="pcc")
    tr.add_argument("--trajectory", default="eq15", help=f"built-in path ({', '.join(BUILT_IN)}) or FILE.csv (t,x,y,z)")
    tr.add_argument("--duration", type=float, help="path duration [s] (default: one period)")
    tr.add_argument("--from-rest", action="store_true", help="count the approach from the straight arm too")
    tr.add_argument("--dt", type=float, default=0.05, help="control period [s]")
    tr.add_argument("--out", required=True, help="output folder")
    tr.add_argument("--no-video", action="store_true", help="on the twin: skip the MP4 of the run")
    tr.add_argument("--camera", default="cam_iso")
    tr.add_argument("--json", action="store_true", help="last line of standard output: one JSON object")
    tr.add_argument("--no-check", action="store_true", help="skip the reachability check of the path")
    tr.set_defaults(func=cmd_track)

    kv = sub.add_parser("validate-kinematics", help="FK and Jacobian against the camera (harmonic inputs)")
    kv.add_argument("--robot", default="long", help="preset name or robot TOML (the rig's robot)")
    kv.add_argument("--log", help="an existing hardware log (log.csv)")
    kv.add_argument("--port", help="record first: the robot's (or the emulator's) serial device")
    kv.add_argument("--cameras", help="with --port: two camera sources A,B")
    kv.add_argument("--camera-models", help="with --port: their calibration files A.json,B.json")
    kv.add_argument("--rig", help="with --port: rig file (default configs/rig.toml)")
    kv.add_argument("--time-scale", type=float, default=1.0, help="with --port: as for hardware.run")
    kv.add_argument("--harmonic", default="5,6,2", help="with --port: AMP_MM,PERIOD_S,CYCLES of the inputs")
    kv.add_argument("--steps", help="with --port: then AMP_MM,HOLD_S,COUNT steps of the bend in the same log, "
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
    idf.add_argument("--rig", default=str(Path(__file__).resolve().parents[1] / "configs" / "rig.toml"),
                     help="rig file the log was recorded with (pulley, zero ticks, series stiffness)")
    idf.add_argument("--fit", default="stiffness_scale,damping_scale,tendon_friction_n,camera_delay_s",
                     help="comma-separated parameters to fit (others nominal), from: "
                          f"{', '.join(ID_PARAMETERS)}; damping and camera_delay_s separate only on a "
                          "log with steps (python -m hardware.run --steps)")
    idf.add_argument("--train-fraction", type=float, default=0.7, help="first part of the log that fits")
    idf.add_argument("--max-nfev", type=int, default=60,
                     help="most least-squares evaluations; the finite-difference Jacobian's replays come on top")
    idf.add_argument("--out", required=True, help="output folder")
    idf.set_defaults(func=cmd_identify)

    rp = sub.add_parser("report", help="the transfer report: kinematics, identification, measured data, transfer")
    rp.add_argument("--out", required=True, help="output folder (report.md, plots, parts/)")
    rp.add_argument("--only", help="re-run only these steps (kinematics,identify,measured,transfer)")
    rp.set_defaults(func=cmd_report)

    rb = sub.add_parser("robot", help="robot descriptions")
    rsub = rb.add_subparsers(dest="robot_command", required=True)
    show = rsub.add_parser("show", help="print a robot description (preset name or TOML file)")
    show.add_argument("name", help=f"preset ({', '.join(sorted(robot_mod.PRESETS))}) or FILE.toml")
    show.set_defaults(func=cmd_robot_show)

    demo = sub.add_parser("demo", help="run the demo on the default robot")
    demo.add_argument("--out", default="runs/demo", help="output folder")
    demo.set_defaults(func=cmd_demo)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (RobotDescriptionError, ValueError, StaticsConvergenceError, FileNotFoundError) as exc:
        print(f"tdcr-twin: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # the output went to a pipe that closed (| head): not an error of ours
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
