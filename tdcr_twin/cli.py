"""The tdcr-twin command line: one subcommand per job (``tdcr-twin COMMAND --help`` for each).

The twin's commands are here; the sim-to-real ones (validate-kinematics, identify, report)
are added by ``sim2real.cli``, whose ``main`` is the installed ``tdcr-twin``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from . import robot as robot_mod
from .pcc.statics import PCCStatics, StaticsConvergenceError
from .robot import RobotDescriptionError

EXIT_BAD_INPUT = 2  # every command: bad arguments or input files
EXIT_NOT_SETTLED = 3  # twin-statics: the twin did not settle
EXIT_DID_NOT_TRACK = 4  # track: pre-roll timed out, diverged, inaccurate or saturated (evaluation module docstring)
SIM2REAL_COMMANDS = ("validate-kinematics", "identify", "report")  # added by sim2real.cli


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
    from .sim.twin import Twin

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
    from .sim.render import tension_sweep_video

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
    from .tasks.evaluation import run_tracking
    from .pcc.statics import PCCStatics
    from .tasks.trajectories import check_reachable, load as load_trajectory

    robot = _robot_from_args(args)
    traj = load_trajectory(args.trajectory)
    if not args.no_check:
        print(f"checking that {traj.name} is in the workspace of {robot.name} ...", file=sys.stderr)
        check_reachable(traj, PCCStatics(robot), max_tension_n=robot.tendons.working_limit_n, samples=12)
    gains = Gains.from_vector(args.gains) if args.gains is not None else None
    overrides = {} if args.dt is None else {"dt_s": args.dt}  # default: the controller's own period
    if args.mtj:
        if args.controller == "online-jacobian":
            raise ValueError("--mtj (the MTJ term h) applies to the MTJ controllers, not to online-jacobian")
        overrides["use_h"] = True
    tuner, params = make_controller(args.controller, robot.name, args.plant, law=args.law, gains=gains,
                                    policy=args.policy, **overrides)
    law = params.law
    label = "online-Jacobian (model-less)" if law == "online-jacobian" else f"{args.controller} MTJ, {law} law"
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


def build_parser(extensions=()) -> argparse.ArgumentParser:
    """The parser of the twin's commands; each of ``extensions`` (a callable taking the
    subparsers) adds commands of a layer above (``sim2real.cli.add_commands``)."""
    from .tasks.evaluation import (DIVERGED_MIN_ERROR_M, DIVERGED_PATH_FRACTION, INACCURATE_MIN_RMSE_M,
                                   INACCURATE_PATH_FRACTION, SATURATED_SHARE)
    from .control.baselines import CONTROLLERS
    from .tasks.trajectories import BUILT_IN

    p = argparse.ArgumentParser(prog="tdcr-twin", description=__doc__.split("\n\n")[0])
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
       preroll_timed_out  the tip had not settled within 1 mm of the path's first point (for 0.5 s)
                          after 20 s
       diverged           a non-finite tip or tension, a failed plant (simulation or statics),
                          or a tip error above max({DIVERGED_MIN_ERROR_M * 1e3:g} mm, {DIVERGED_PATH_FRACTION:g} x \
the path's bounding-box diagonal)
       inaccurate         an RMSE above max({INACCURATE_MIN_RMSE_M * 1e3:g} mm, {INACCURATE_PATH_FRACTION:g} x \
the path's bounding-box diagonal)
       saturated          a tension at the working limit in more than {SATURATED_SHARE:.0%} of the control \
periods""")
    src = tr.add_mutually_exclusive_group()
    src.add_argument("--preset", default="default", choices=sorted(robot_mod.PRESETS), help="built-in robot")
    src.add_argument("--robot", metavar="FILE.toml", help="robot description file")
    tr.add_argument("--controller", choices=list(CONTROLLERS), default="fixed",
                    help="fixed, fuzzy, drl: the MTJ laws' gain tuners; online-jacobian: the model-less peer "
                         "(tension-to-tip Jacobian estimated online; tdcr_twin/control/online_jacobian.py)")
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
    tr.add_argument("--dt", type=float, help="control period [s] (default: the controller's own as installed: "
                                             "10 ms for the compliance law's twin baselines, else 50 ms)")
    tr.add_argument("--out", required=True, help="output folder")
    tr.add_argument("--no-video", action="store_true", help="on the twin: skip the MP4 of the run")
    tr.add_argument("--camera", default="cam_iso")
    tr.add_argument("--json", action="store_true", help="last line of standard output: one JSON object")
    tr.add_argument("--no-check", action="store_true", help="skip the reachability check of the path")
    tr.set_defaults(func=cmd_track)

    rb = sub.add_parser("robot", help="robot descriptions")
    rsub = rb.add_subparsers(dest="robot_command", required=True)
    show = rsub.add_parser("show", help="print a robot description (preset name or TOML file)")
    show.add_argument("name", help=f"preset ({', '.join(sorted(robot_mod.PRESETS))}) or FILE.toml")
    show.set_defaults(func=cmd_robot_show)

    demo = sub.add_parser("demo", help="run the demo on the default robot")
    demo.add_argument("--out", default="runs/demo", help="output folder")
    demo.set_defaults(func=cmd_demo)
    for add_commands in extensions:
        add_commands(sub)
    return p


def main(argv=None, extensions=()) -> int:
    """Run one command; the installed ``tdcr-twin`` is ``sim2real.cli.main``, which adds the
    sim-to-real commands, and ``python -m tdcr_twin.cli`` runs the twin's alone."""
    words = sys.argv[1:] if argv is None else list(argv)
    if not extensions and words and words[0] in SIM2REAL_COMMANDS:
        print(f"tdcr-twin: {words[0]} moved to the sim-to-real commands: run `tdcr-twin {words[0]} ...` "
              f"(python -m sim2real.cli {words[0]}); python -m tdcr_twin.cli has the twin's commands only "
              "(a tdcr-twin that says this was installed before the move: make install)", file=sys.stderr)
        return EXIT_BAD_INPUT
    parser = build_parser(extensions)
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
