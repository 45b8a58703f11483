"""Robustness table: the installed controllers on the plants a real robot may be. Eq. 15 on
`default` and eq. 17 on `long`, on the twin: nominal; a camera 50, 100 and 150 ms late (a
frame every control period); a USB camera (30 fps, 60 ms late with 30 ms of jitter, 0.5 mm
of noise, 5 % of the frames dropped); a 20 g tip payload; twins inside the training ranges
(configs/randomization.toml: damping 0.5-2x, friction 0-2 N per tendon, stiffness and disk
mass 0.9-1.1x) and outside them (friction 2-3 N per tendon, damping 0.3-0.5x or 2-3x, either
side equally likely); the same inside twins with the 100 ms camera; on `long` (the rig's
robot), the rig's cascade (tdcr_twin.rig.cascade_plant: the tension PI at 10 ms, the servos' speed
and resolution, the series springs, the 40 N soft limit) with the emulator's cameras (20 fps,
50 ms late) on the emulator's robot as shipped (configs/emulator.toml) and with 1.5 N friction and
0.6x damping (configs/emulator_friction.toml). ``--workspace`` adds the
workspace benchmark's holds and paths (tdcr_twin.tasks.benchmark) on the nominal twin, with
the 100 ms camera and on the inside twins (hold i and path i on twin i).

    OMP_NUM_THREADS=1 .venv/bin/python -m bench.studies.robustness [--twins 20] [--arms default,long]
        [--controllers fixed,fuzzy,fixed-paper,online-jacobian] [--workspace] [--workers 2] [--out runs/robustness] [--save]
    OMP_NUM_THREADS=1 .venv/bin/python -m bench.studies.robustness --quick     # a smoke test: 2 twins, `default`

Per arm, controller and condition: mean and worst RMSE of the tip-error norm (eq. 16) and the
share of runs that tracked (evaluation.track's verdict: not diverged, not inaccurate, not
saturated, the pre-roll settled). The twins are drawn with this bench's own seed (ROBUSTNESS_SEED),
not the training's, the transfer table's or any tuning's. Writes robustness.png (RMSE against
camera delay and against the inside and outside twins' mean friction, per arm and
controller) and results.json into --out; ``--save`` keeps the table for the README.
"""

from __future__ import annotations

import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from functools import lru_cache
from pathlib import Path

import numpy as np

from bench.common import QUICK_SLOTS, Bench, comma_list, parser, split_controller
from tdcr_twin.control import build_controller
from tdcr_twin.control.baselines import make_controller
from tdcr_twin.rig.cascade_plant import variant_plant
from tdcr_twin.robot import preset
from tdcr_twin.sim.twin import RandomizationRanges
from tdcr_twin.tasks.camera import CameraModel
from tdcr_twin.tasks.plants import PlantVariant
from tdcr_twin.tasks.trajectories import eq15, eq17

ROBUSTNESS_SEED = 0x5EED25  # this bench's twins and cameras: nobody tunes on them
RIG_ARM = "long"  # configs/rig.toml's robot: the cascade rows run on it
PATHS = {"default": eq15, "long": eq17}
CONTROLLERS = ("fixed", "fuzzy", "fixed-paper", "fuzzy-paper", "drl", "online-jacobian")
USB_CAMERA = CameraModel(latency_s=0.06, jitter_s=0.03, fps=30.0, noise_m=0.0005, drop_rate=0.05)
DELAYS_MS = (50, 100, 150)
PAYLOAD_KG = 0.02
OUTSIDE_FRICTION_N = (2.0, 3.0)
OUTSIDE_DAMPING = ((0.3, 0.5), (2.0, 3.0))


def inside_draws(n_tendons: int, n: int, seed: int = ROBUSTNESS_SEED) -> list[dict]:
    """``n`` twins inside the training ranges (``Twin.set_parameters`` keywords)."""
    rng = np.random.default_rng([seed, 1])
    r = RandomizationRanges.from_toml(Path(__file__).resolve().parents[2] / "configs" / "randomization.toml")
    return [r.draw(rng, n_tendons) for _ in range(n)]


def outside_draws(n_tendons: int, n: int, seed: int = ROBUSTNESS_SEED) -> list[dict]:
    """``n`` twins outside the training ranges: friction 2-3 N per tendon, damping 0.3-0.5x or
    2-3x (either side equally likely), stiffness and disk mass nominal."""
    rng = np.random.default_rng([seed, 2])
    out = []
    for _ in range(n):
        low, high = OUTSIDE_DAMPING[int(rng.random() < 0.5)]
        out.append({"damping_scale": rng.uniform(low, high), "tendon_friction_n": rng.uniform(*OUTSIDE_FRICTION_N, n_tendons)})
    return out


CASCADE_CAMERA = CameraModel(latency_s=0.05, jitter_s=0.01, fps=20.0, noise_m=0.0003)  # the emulator's cameras


def _emulated(name: str) -> dict:
    """The twin parameters of an emulator config (configs/NAME)."""
    from hardware.emulator.physics import EmulatorConfig

    c = EmulatorConfig.load(Path(__file__).resolve().parents[2] / "configs" / name)
    return {"damping_scale": c.damping_scale, "stiffness_scale": c.stiffness_scale, "tendon_friction_n": c.tendon_friction_n}


def conditions(n_tendons: int, twins: int, cascade: bool = False) -> dict[str, list[PlantVariant]]:
    """The table's rows: condition name -> the plant variants it runs (one run each); with
    ``cascade``, the rig's inner loop and servos (``tdcr_twin.rig.cascade_plant``) on the emulator's
    robot as shipped (configs/emulator.toml) and on configs/emulator_friction.toml's."""
    delayed = {f"delay {ms} ms": [PlantVariant(f"delay {ms} ms", camera=CameraModel(latency_s=ms / 1e3))]
               for ms in DELAYS_MS}
    inside, outside = inside_draws(n_tendons, twins), outside_draws(n_tendons, twins)
    return {
        "nominal": [PlantVariant()],
        **delayed,
        "USB camera": [PlantVariant("USB camera", camera=USB_CAMERA, seed=ROBUSTNESS_SEED + i) for i in range(3)],
        f"payload {PAYLOAD_KG * 1e3:g} g": [PlantVariant("payload", tip_payload_kg=PAYLOAD_KG)],
        "inside": [PlantVariant(f"inside {i}", twin_parameters=d) for i, d in enumerate(inside)],
        "outside": [PlantVariant(f"outside {i}", twin_parameters=d) for i, d in enumerate(outside)],
        "inside + 100 ms": [PlantVariant(f"inside {i} + 100 ms", camera=CameraModel(latency_s=0.1), twin_parameters=d)
                            for i, d in enumerate(inside)],
        **({"cascade": [PlantVariant("cascade", camera=CASCADE_CAMERA, twin_parameters=_emulated("emulator.toml"),
                                     cascade=True)],
            "cascade 1.5 N 0.6x": [PlantVariant("cascade 1.5 N 0.6x", camera=CASCADE_CAMERA, cascade=True,
                                                twin_parameters=_emulated("emulator_friction.toml"))]}
           if cascade else {}),
    }


def _controller(name: str, arm: str, **overrides):
    base, law = split_controller(name)
    return make_controller(base, arm, "twin", law=law, **overrides)


def path_job(job) -> dict:
    """One run of ``PATHS[arm]`` (worker process): JSON-ready rmse_m, tracked, problems, wall_s.
    ``job``: (arm, controller, variant) or (arm, controller, variant, MTJParams overrides)."""
    from tdcr_twin.tasks.evaluation import track

    arm, name, variant, overrides = job if len(job) == 4 else (*job, {})
    robot = preset(arm)
    t0 = time.perf_counter()
    # the controller outside the try: a bad override (MTJParams refuses it) stops the bench, not a row of inf
    rig = None
    if variant.cascade:  # the rig's cascade: its soft limit bounds the tensions
        from tdcr_twin.rig.config import RigConfig

        rig = RigConfig.load()
        tuner, params = _controller(name, arm, limit_n=rig.safety.soft_limit_n, **overrides)
    else:
        tuner, params = _controller(name, arm, **overrides)
    try:
        plant = variant_plant(variant, robot, dt_s=params.dt_s, rig=rig)
        res = track(build_controller(robot, params), tuner, plant, PATHS[arm]())
        m = res.metrics
        out = {"rmse_m": m["rmse_m"]["norm"], "tracked": m["tracked"], "problems": sorted(m["problems"]),
               "tension_max_n": m["tension_max_n"]}
    except Exception as exc:  # a failed run counts, with its reason
        out = {"rmse_m": float("inf"), "tracked": False, "problems": [f"{type(exc).__name__}: {exc}"],
               "tension_max_n": float("nan")}
    return {**out, "wall_s": time.perf_counter() - t0}


def workspace_job(job) -> dict:
    """One hold or path run of the workspace benchmark (worker process)."""
    from tdcr_twin.tasks.benchmark import CONTROLLER_SPECS, hold_run, path_run

    arm, name, variant, kind, payload = job
    robot = preset(arm)
    base, law = split_controller(name)
    spec = CONTROLLER_SPECS[base if law == "paper" or base == "online-jacobian" else f"{base}-compliance"]
    if kind == "hold":
        start, target = payload
        return hold_run(robot, spec, "twin", start, target, variant=variant)
    index, quick = payload  # a path's reference is a closure: the worker draws the paths itself
    return path_run(robot, spec, "twin", _workspace_paths(arm, quick)[index], variant=variant)


@lru_cache(maxsize=None)
def _workspace_paths(arm: str, quick: bool) -> list:
    """The workspace benchmark's paths of ``arm`` (seed 0, as its holds' targets)."""
    from tdcr_twin.tasks.benchmark import benchmark_paths

    return benchmark_paths(preset(arm), np.random.default_rng(0), **({"slots": QUICK_SLOTS} if quick else {}))


def run_all(fn, jobs: list, workers: int, label: str) -> list:
    """``fn`` over ``jobs`` on ``workers`` processes, in order; a progress line every 30 s."""
    t0, last, out = time.perf_counter(), time.perf_counter(), []
    if workers <= 1:
        it = map(fn, jobs)
        pool = None
    else:
        pool = ProcessPoolExecutor(workers)
        it = pool.map(fn, jobs)
    try:
        for r in it:
            out.append(r)
            if time.perf_counter() - last > 30:
                last = time.perf_counter()
                print(f"  {label}: {len(out)} of {len(jobs)} runs, {last - t0:.0f} s", file=sys.stderr, flush=True)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    return out


def summary(runs: list) -> dict:
    r = np.array([x["rmse_m"] for x in runs]) * 1e3
    return {"mean_mm": float(r.mean()), "worst_mm": float(r.max()),
            "tracked": int(sum(x["tracked"] for x in runs)), "n": len(runs)}


SUMMARY_COLUMNS = (("nominal", "nominal"), ("delay 50 ms", "50 ms"), ("delay 100 ms", "100 ms"),
                   ("USB camera", "USB camera"), ("inside", "inside: mean / worst"), ("outside", "outside: mean / worst"),
                   ("inside + 100 ms", "inside + 100 ms: mean"), ("cascade", "cascade (emulator)"),
                   ("cascade 1.5 N 0.6x", "cascade 1.5 N, 0.6x"))


def cell(s: dict | None, worst: bool) -> str:
    """A table cell of a condition's ``summary``: the mean RMSE [mm] (and the worst), and how
    many runs did not track; empty for None."""
    if s is None:
        return ""
    mark = "" if s["tracked"] == s["n"] else f" ({s['n'] - s['tracked']}/{s['n']} not tracked)"
    return (f"{s['mean_mm']:.1f} / {s['worst_mm']:.1f}" if worst else f"{s['mean_mm']:.1f}") + mark


def summary_markdown(results: dict) -> str:
    """The README's table: per arm and controller, the RMSE [mm] of each condition (mean /
    worst over the twins inside and outside the ranges; how many runs did not track)."""
    head = [c for c, _ in SUMMARY_COLUMNS if any(c in rows for arm in results.values() for n, rows in arm.items()
                                                   if n != "workspace")]
    label = dict(SUMMARY_COLUMNS)
    lines = ["| path, arm | controller | " + " | ".join(label[c] for c in head) + " |",
             "|---|---|" + "---|" * len(head)]
    for arm, by_name in results.items():
        for name, rows in by_name.items():
            if name == "workspace":
                continue
            cells = [cell(rows.get(c), worst=c in ("inside", "outside")) for c in head]
            lines.append(f"| {PATHS[arm]().name}, `{arm}` | {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(results: dict, conds: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    arms = list(results)
    fig, axes = plt.subplots(len(arms), 2, figsize=(11, 4 * len(arms)), squeeze=False)
    for row, arm in zip(axes, arms):
        for name, rows in results[arm].items():
            delays = [0] + list(DELAYS_MS)
            y = [rows["nominal"]["runs"][0]["rmse_m"] * 1e3] + \
                [rows[f"delay {ms} ms"]["runs"][0]["rmse_m"] * 1e3 for ms in DELAYS_MS]
            row[0].plot(delays, np.minimum(y, 1e3), "o-", label=name)
            for cond, marker in (("inside", "o"), ("outside", "^")):
                fr = [np.mean(v.twin_parameters["tendon_friction_n"]) for v in conds[cond]]
                rm = [min(x["rmse_m"] * 1e3, 1e3) for x in rows[cond]["runs"]]
                row[1].scatter(fr, rm, marker=marker, s=18, label=f"{name}, {cond}")
        row[0].set(title=f"{arm} ({PATHS[arm]().name}): camera delay", xlabel="camera delay [ms]",
                   ylabel="RMSE [mm]", yscale="log")
        row[1].set(title=f"{arm}: twins inside / outside the training ranges", xlabel="mean tendon friction [N]",
                   ylabel="RMSE [mm]", yscale="log")
        for ax in row:
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--twins", type=int, default=20, help="twins inside and outside the training ranges (each)")
    ap.add_argument("--arms", default="default,long", help="eq. 15 on `default`, eq. 17 on `long` (comma-separated)")
    ap.add_argument("--controllers", default="fixed,fuzzy,fixed-paper,online-jacobian",
                    help=f"comma-separated, of {', '.join(CONTROLLERS)} (-paper: the paper's law)")
    ap.add_argument("--workspace", action="store_true", help="add the workspace benchmark's holds and paths")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="processes (default 2)")
    ap.add_argument("--out", default="runs/robustness", help="robustness.png and results.json go here")
    ap.add_argument("--quick", action="store_true", help="a smoke test: 2 twins, `default`, fixed")
    args = ap.parse_args(argv)
    if args.quick:
        args.twins, args.arms, args.controllers = 2, "default", "fixed"
    arms = comma_list(ap, args.arms, PATHS, "arm")
    names = comma_list(ap, args.controllers, CONTROLLERS, "controller")
    if args.twins < 1 or args.workers < 1:
        ap.error("--twins and --workers must be >= 1")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results: dict = {}
    with Bench("robustness", args) as bench:
        for arm in arms:
            conds = conditions(preset(arm).n_tendons, args.twins, cascade=arm == RIG_ARM)
            jobs = [(arm, name, v) for name in names for vs in conds.values() for v in vs]
            runs = iter(run_all(path_job, jobs, args.workers, f"{arm} {PATHS[arm]().name}"))
            results[arm] = {name: {c: {"runs": [next(runs) for _ in vs]} for c, vs in conds.items()} for name in names}
            for name in names:
                for c in conds:
                    results[arm][name][c].update(summary(results[arm][name][c]["runs"]))
            if args.workspace:
                results[arm]["workspace"] = workspace(arm, names, conds, args)
        with bench.table():
            print(f"{'path':<5} {'robot':<8} {'controller':<12} {'condition':<16} {'mean':>9} {'worst':>9} {'tracked':>8}")
            for arm in arms:
                for name in names:
                    for c, s in results[arm][name].items():
                        print(f"{PATHS[arm]().name:<5} {arm:<8} {name:<12} {c:<16} {s['mean_mm']:>7.1f}mm "
                              f"{s['worst_mm']:>7.1f}mm {s['tracked']:>3}/{s['n']:<4}")
                if args.workspace:
                    for name, rows in results[arm]["workspace"].items():
                        for c, s in rows.items():
                            print(f"{'ws':<5} {arm:<8} {name:<12} {c:<16} holds {s['held']:>2}/{s['holds']:<3} "
                                  f"paths median {s['path_median_mm']:.2f} mm, tracked {s['paths_tracked']}/{s['paths']}")
        bench.keep(summary_markdown(results), "summary")
        plot({a: {n: results[a][n] for n in names} for a in arms},
             conditions(preset(arms[0]).n_tendons, args.twins), out / "robustness.png")
        (out / "results.json").write_text(json.dumps(results, indent=1, default=float))
        print(f"wrote {out / 'robustness.png'} and {out / 'results.json'}", file=sys.stderr)
        bench.footer()
    return 0


def workspace(arm: str, names: list, conds: dict, args) -> dict:
    """Holds (from the straight arm and from the previous target) and paths of the workspace
    benchmark on the nominal twin, with the 100 ms camera and on the inside twins."""
    from tdcr_twin.tasks.benchmark import benchmark_targets

    robot = preset(arm)
    targets = [t.tip_m for t in benchmark_targets(robot, np.random.default_rng(0), 24 if not args.quick else 2)]
    paths = _workspace_paths(arm, bool(args.quick))
    variants = {"nominal": lambda i: PlantVariant(), "delay 100 ms": lambda i: conds["delay 100 ms"][0],
                "inside": lambda i: conds["inside"][i % len(conds["inside"])]}
    out = {}
    for name in names:
        out[name] = {}
        for c, variant in variants.items():
            holds = [(arm, name, variant(i), "hold", (None, t)) for i, t in enumerate(targets)] + \
                    [(arm, name, variant(i), "hold", (targets[i - 1], t)) for i, t in enumerate(targets)]
            ps = [(arm, name, variant(i), "path", (i, bool(args.quick))) for i in range(len(paths))]
            r = run_all(workspace_job, holds + ps, args.workers, f"{arm} workspace {name} {c}")
            h, p = r[:len(holds)], r[len(holds):]
            out[name][c] = {"held": int(sum(x["held"] for x in h)), "holds": len(h),
                            "path_median_mm": float(np.median([x["rmse_m"] for x in p]) * 1e3),
                            "paths_tracked": int(sum(x["tracked"] for x in p)), "paths": len(p)}
    return out


if __name__ == "__main__":
    raise SystemExit(main())
