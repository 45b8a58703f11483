"""The hardware stack against the emulator: bus cycle time, and tracking along the full eq. 17
circle with fixed, fuzzy and DRL gains and the online-Jacobian peer.

    OMP_NUM_THREADS=1 .venv/bin/python -m bench.timing.hardware [--time-scale 1.5] [--skip-tracking]
        [--duration S] [--controllers fixed,fuzzy,drl,online-jacobian] [--config FILE] [--repeats N]
        [--quick] [--save]

1. Bus cycle (no cameras): one GroupSyncWrite of six goals, six present-position reads, one
   read of the load-cell sample block, through the unmodified dynamixel-sdk on the
   emulator's pseudo-terminal at 1 Mbps (the emulator adds each device's return delay and
   the bytes' wire time). Median and 99th percentile over 300 cycles, against the inner
   (10 ms) and outer (50 ms) periods.
2. Camera triangulation: the marker found in two rendered views and triangulated, against
   the twin's marker centre, over 20 seeded shapes, at 640x480 and 1280x960.
3. Tracking: ``python -m hardware.run`` in its own process against the emulator (``--config``,
   by default configs/emulator.toml: damping scale 1.8 and tendon friction 0.3 N, away from
   the training ranges' centre of 1.25 and 1 N; backlash, load-cell noise and drift, 20 fps
   cameras), the whole eq. 17 circle after the pre-roll (or its first ``--duration`` seconds),
   ``--repeats`` runs per controller. RMSE of the camera tip against the reference (eq. 16),
   as the run's own results.md reports it. Without ``--time-scale`` the emulator runs at the
   larger of 1.5 and what it measures this machine keeps (as ``python -m hardware.emulator``).

``--save`` keeps the whole printout (bench/results/hardware.txt, the README's block);
``--quick``: 20 bus cycles and 2 shapes (a smoke test; with ``--duration`` and one of
``--controllers``, a short tracking run too).
"""

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from bench.common import Bench, child_env, parser
from tdcr_twin.rig.config import RigConfig
from hardware.emulator import Emulator
from hardware.emulator.physics import DEFAULT_EMULATOR, EmulatorConfig

ROOT = Path(__file__).resolve().parents[2]
CONTROLLERS = ("fixed", "fuzzy", "drl", "online-jacobian")


def bus_cycle(rig: RigConfig, n: int, out: Path) -> dict:
    from hardware.bus.loadcells import LoadCellBoard
    from hardware.bus.servos import ServoBus

    with Emulator(rig, EmulatorConfig.load(), cameras=False, out=out / "emulator") as emu:
        emu.start()
        with ServoBus(emu.info["port"], baud=rig.baud, servo_ids=rig.servos.ids) as bus:
            bus.configure(return_delay=0, angle_limits=(rig.servos.min_ticks, rig.servos.max_ticks))
            board = LoadCellBoard(bus, board_id=rig.board_id)
            board.set_return_delay(0)
            goals = np.array(rig.servos.zero_ticks)
            times = {"sync-write 6 goals": [], "read 6 positions": [], "read board": [], "whole cycle": []}
            for _ in range(n):
                t0 = time.perf_counter()
                bus.write_goals(goals)
                t1 = time.perf_counter()
                bus.read_positions()
                t2 = time.perf_counter()
                board.read()
                t3 = time.perf_counter()
                for k, v in zip(times, (t1 - t0, t2 - t1, t3 - t2, t3 - t0), strict=True):
                    times[k].append(v)
            errors = dict(bus.error_counts)
    return {k: (float(np.median(v)), float(np.percentile(v, 99))) for k, v in times.items()} | {"errors": errors}


def camera_accuracy(n: int = 20, seed: int = 0) -> list[tuple]:
    """Triangulated marker against the twin's marker centre on rendered frames of ``n`` seeded
    shapes (two random tendons, 0-10 N, settled), at two resolutions."""
    from hardware.vision import detect_marker, triangulate
    from hardware.emulator.video import VirtualCameras
    from tdcr_twin.robot import preset
    from tdcr_twin.sim.twin import Twin

    rows = []
    twin = Twin(preset("default"), scene=True)  # reset per shape below
    for w, h in ((640, 480), (1280, 960)):
        rng = np.random.default_rng(seed)
        cams = VirtualCameras(twin, ("cam_xz", "cam_yz"), w, h)
        models = cams.models()
        errs, refused = [], 0
        for _ in range(n):
            T = np.zeros(6)
            T[rng.choice(6, 2, replace=False)] = rng.uniform(0, 10, 2)
            twin.reset()
            twin.set_tensions(T)
            twin.settle(max_time_s=5)
            images = cams.render()
            uv = [detect_marker(images[c]) for c in ("cam_xz", "cam_yz")]
            if any(u is None for u in uv):
                refused += 1
                continue
            xyz, _ = triangulate([models["cam_xz"], models["cam_yz"]], np.array(uv))
            errs.append(np.linalg.norm(xyz - cams.marker_position()))
        cams.close()
        e = np.array(errs)
        rows.append((w, h, float(np.sqrt(np.mean(e**2))), float(e.max()), refused))
    return rows


DEFAULT_TIME_SCALE = 1.5  # wall seconds per robot second of the tracking runs


def tracking(rig: RigConfig, controller: str, time_scale: float | None, duration: float | None, out: Path,
             config: Path = DEFAULT_EMULATOR) -> dict:
    """One ``hardware.run`` of ``controller`` against the emulator of ``config`` (written to
    ``out``); ``time_scale`` None: the emulator's choice (at least DEFAULT_TIME_SCALE)."""
    cfg = EmulatorConfig.load(config, time_scale=time_scale if time_scale is not None else DEFAULT_TIME_SCALE)
    with Emulator(rig, cfg, out=out / "emulator", choose_time_scale=time_scale is None) as emu:
        info = emu.start()
        scale = info["time_scale"]
        cmd = [sys.executable, "-m", "hardware.run", "--port", info["port"], "--cameras", ",".join(info["cameras"]),
               "--camera-models", ",".join(info["camera_models"]), "--time-scale", str(scale),
               "--trajectory", "eq17", "--controller", controller, "--out", str(out), "--no-progress"]
        if duration is not None:
            cmd += ["--duration", str(duration)]
        t0 = time.time()
        proc = subprocess.run(cmd, cwd=ROOT, env=child_env(), capture_output=True, text=True)
        wall = time.time() - t0
        lag = emu.body.behind_s
    summary = json.loads((out / "summary.json").read_text())
    m = summary.get("metrics", {})
    return {"status": summary["status"], "rc": proc.returncode, "wall_s": wall, "lag_s": lag, "time_scale": scale,
            "rmse_mm": m.get("rmse_m", {}).get("norm", float("nan")) * 1e3,
            "max_mm": m.get("max_error_m", float("nan")) * 1e3, "overruns": summary.get("overruns"),
            "cycles": summary.get("cycles"), "stderr": proc.stderr[-2000:]}


def short_status(status: str) -> str:
    """One word for hardware.run's status: done, problems ("done with problems: ..."), tripped,
    interrupted or error (the whole status is in the run's summary.json)."""
    head = status.split(":")[0]
    return "problems" if head == "done with problems" else head.split()[0]


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--time-scale", type=float,
                    help=f"wall s per robot s of the tracking runs (default: at least {DEFAULT_TIME_SCALE:g}, raised to "
                         "what the emulator measures this machine keeps)")
    ap.add_argument("--config", default=str(DEFAULT_EMULATOR), help="the emulated robot of the tracking runs")
    ap.add_argument("--repeats", type=int, default=1, help="tracking runs per controller")
    ap.add_argument("--duration", type=float, help="track only the first SECONDS of eq. 17")
    ap.add_argument("--skip-tracking", action="store_true")
    ap.add_argument("--controllers", default=",".join(CONTROLLERS), help="tracking runs, comma-separated")
    ap.add_argument("--quick", action="store_true", help="20 bus cycles and 2 camera shapes (a smoke test)")
    ap.add_argument("--out", default="runs/bench_hardware")
    args = ap.parse_args(argv)
    controllers = [c for c in args.controllers.split(",") if c]
    for c in controllers:
        if c not in CONTROLLERS:
            ap.error(f"unknown controller {c!r}; available: {', '.join(CONTROLLERS)}")
    if args.repeats < 1:
        ap.error(f"--repeats must be at least 1, got {args.repeats}")
    if not Path(args.config).is_file():
        ap.error(f"no emulator config {args.config}")
    cycles, shapes = (20, 2) if args.quick else (300, 20)
    out = Path(args.out)
    with Bench("hardware", args) as bench:
        rig = RigConfig.load()
        cyc = bus_cycle(rig, cycles, out)
        print(f"bus cycle on the emulator at {rig.baud} bit/s ({cycles} cycles; inner period "
              f"{rig.inner.period_s * 1e3:.0f} ms; servo positions read at most once a period)")
        print(f"{'transaction':<22} {'median':>9} {'p99':>9}")
        for k, (med, p99) in ((k, v) for k, v in cyc.items() if k != "errors"):
            print(f"{k:<22} {med * 1e3:7.2f}ms {p99 * 1e3:7.2f}ms")
        print(f"bus errors: {cyc['errors'] or 'none'}\n")
        print(f"camera triangulation on rendered frames ({shapes} seeded shapes of the default arm)")
        for w, h, rms, worst, refused in camera_accuracy(shapes):
            print(f"  {w}x{h}: RMS {rms * 1e3:.2f} mm, max {worst * 1e3:.2f} mm, refused {refused}")
        print()
        if not args.skip_tracking:
            emu_cfg = EmulatorConfig.load(args.config)
            print(f"eq. 17 on the emulator ({Path(args.config).name}: damping {emu_cfg.damping_scale:g}x, friction "
                  f"{emu_cfg.tendon_friction_n:g} N; {args.repeats} run(s) each)")
            print(f"{'gains':<16} {'RMSE':>8} {'max':>8} {'cycles':>7} {'overruns':>9} {'emu lag':>8} {'scale':>6} "
                  f"{'wall':>7}  status")
            for controller in controllers:
                for k in range(args.repeats):
                    r = tracking(rig, controller, args.time_scale, args.duration, out / f"{controller}_{k}",
                                 Path(args.config))
                    print(f"{controller:<16} {r['rmse_mm']:6.1f}mm {r['max_mm']:6.1f}mm {r['cycles'] or 0:7d} "
                          f"{r['overruns'] or 0:9d} {r['lag_s'] * 1e3:6.0f}ms {r['time_scale']:>6g} "
                          f"{r['wall_s']:6.0f}s  {short_status(r['status'])}", flush=True)
                    if r["rc"] != 0:  # the whole status (e.g. "done with problems: ...") and the run's messages
                        print(r["stderr"])
        print()
        bench.footer(" (this process; the controller runs in its own)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
