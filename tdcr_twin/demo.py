"""``make demo``: the default arm, its statics and twin, and the three controllers of the
paper, fixed-gain MTJ, Fuzzy-MTJ and DRL-MTJ (the shipped DDPG actor), with the model-less
peer (the online-Jacobian controller) beside them, tracking the paper's eq. 15 path on the
MuJoCo twin.

Everything goes under one output folder (``runs/demo``):

- ``shapes.png`` / ``shapes.json``: PCC equilibrium shapes under a few tension sets, and the
  settled twin's tips against them;
- ``results.md`` / ``results.json``: the tracking table (eq. 16 RMSE per axis and norm, max
  error, tension range) of the four controllers, and ``comparison.png`` (error over time,
  top view);
- ``fixed/``, ``fuzzy/``, ``drl/`` and ``online-jacobian/``: each run's plots (paper Figures 9
  and 13), time series and MP4.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from .pcc.statics import PCCStatics
from .robot import preset
from .sim.render import plot_shapes
from .tasks.trajectories import eq15, eq15_path

# (label, tensions T1..T6 [N]): tendons 1-3 end at disk 10, tendons 4-6 at disk 20.
TENSION_SETS = [
    ("no tension", [0, 0, 0, 0, 0, 0]),
    ("T1 = 12 N", [12, 0, 0, 0, 0, 0]),
    ("T2 = 20, T6 = 12 N", [0, 20, 0, 0, 0, 12]),
    # Found by tdcr_twin.pcc.inverse.reach: the tip on the eq. 15 path at t = pi/2 and 3 pi/4.
    ("eq. 15 at t = pi/2 (0.175, 0, 0.346)", [0, 1.2, 4.5, 16.0, 0, 5.9]),
    ("eq. 15 at t = 3pi/4 (0.141, -0.1, 0.347)", [0, 0, 2.6, 13.0, 0, 14.7]),
]


def shapes_and_twin(robot, out: Path) -> list[dict]:
    """PCC shapes of TENSION_SETS (plot and table) and the settled twin under the same tensions."""
    from .sim.twin import Twin

    solver = PCCStatics(robot)
    shapes, rows = [], []
    print(f"{'tension set':<44} {'tip x [m]':>10} {'tip y [m]':>10} {'tip z [m]':>10} {'solve [ms]':>11}")
    for label, T in TENSION_SETS:
        t0 = time.perf_counter()
        res = solver.solve(T)
        dt = (time.perf_counter() - t0) * 1e3
        shapes.append(res)
        rows.append({"label": label, "tensions_n": list(map(float, T)), "tip_m": res.tip_m.tolist()})
        print(f"{label:<44} {res.tip_m[0]:>10.4f} {res.tip_m[1]:>10.4f} {res.tip_m[2]:>10.4f} {dt:>11.2f}")
    png = plot_shapes(robot, shapes, [lbl for lbl, _ in TENSION_SETS], out / "shapes.png",
                      title="Default arm: PCC equilibrium shapes under gravity, with the eq. 15 path",
                      targets=eq15_path(np.linspace(0, 2 * np.pi, 400)))
    print(f"wrote {png}")

    twin = Twin(robot)
    simpson = PCCStatics(robot, moment_point="simpson")
    L = robot.total_length_m
    print()
    print("MuJoCo twin (settled) vs PCC (Rao's CCsub; the Simpson variant), tip distance in mm and %:")
    print(f"{'tension set':<44} {'twin tip [m]':>26} {'vs CCsub':>15} {'vs Simpson':>15}")
    for (label, T), res, row in zip(TENSION_SETS, shapes, rows):
        twin.reset()
        twin.set_tensions(T)
        settled = twin.settle().converged
        tip = twin.tip_position()
        e_start = np.linalg.norm(tip - res.tip_m)
        e_mid = np.linalg.norm(tip - simpson.solve(T).tip_m)
        row["twin_tip_m"], row["twin_settled"] = tip.tolist(), settled
        tip_text = "[" + " ".join(f"{x:7.4f}" for x in tip) + "]"
        print(f"{label:<44} {tip_text:>26} "
              f"{e_start * 1e3:>6.1f} ({e_start / L * 100:4.1f}%) {e_mid * 1e3:>6.1f} ({e_mid / L * 100:4.1f}%)"
              + ("" if settled else "  NOT settled"))
    (out / "shapes.json").write_text(json.dumps(rows, indent=2))
    return rows


def comparison_plot(runs: dict, path: Path, title: str) -> Path:
    """Tip error over time of each run, and the top view of the reference and the tips."""

    from .plots import subplots

    fig, ax = subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    ref = None
    for name, run in runs.items():
        res = run["result"]
        err = np.linalg.norm(res.reference_m - res.tip_m, axis=1) * 1e3
        ax[0].plot(res.time_s, err, lw=1.2, label=f"{name}: RMSE {run['metrics']['rmse_m']['norm'] * 1e3:.1f} mm")
        ax[1].plot(res.tip_m[:, 0] * 1e3, res.tip_m[:, 1] * 1e3, lw=1.2, label=name)
        ref = res.reference_m
    ax[1].plot(ref[:, 0] * 1e3, ref[:, 1] * 1e3, "k--", lw=1, label="reference")
    ax[0].set_xlabel("t [s]")
    ax[0].set_ylabel("tip error [mm]")
    ax[1].set_xlabel("x [mm]")
    ax[1].set_ylabel("y [mm]")
    ax[1].set_aspect("equal", adjustable="datalim")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle(title)
    fig.savefig(path, dpi=100)
    return path


def run_demo(out: Path, *, video: bool = True) -> dict:
    from .control.baselines import CONTROLLERS, make_controller
    from .tasks.evaluation import run_tracking

    robot = preset("default")
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    print(f"tdcr-twin demo: robot '{robot.name}', {robot.n_segments} segments x "
          f"{robot.segments[0].n_disks} disks, {robot.total_length_m:.2f} m, gravity {robot.gravity_m_s2} m/s^2")
    rows = shapes_and_twin(robot, out)

    print()
    traj = eq15()
    runs, params_of = {}, {}
    for name in CONTROLLERS:  # each with its default law and the twin's baseline or actor; and the peer
        tuner, params = make_controller(name, robot.name, "twin")
        params_of[name] = params
        label = "online-Jacobian (model-less)" if name == "online-jacobian" else f"{name} MTJ, {params.law} law"
        runs[name] = run_tracking(robot, tuner, "twin", traj, out / name, label=label, params=params, video=video)
    table = ["| controller | control period [ms] | RMSE x [mm] | RMSE y [mm] | RMSE z [mm] | RMSE norm [mm] | "
             "max error [mm] | tensions [N] |", "|---|---|---|---|---|---|---|---|"]
    print(f"\nTracking eq. 15 on the MuJoCo twin ({traj.duration_s:.2f} s; pre-roll from the straight arm not counted):")
    print(f"{'controller':<16} {'period':>7} {'RMSE x':>8} {'RMSE y':>8} {'RMSE z':>8} {'RMSE':>8} {'max':>8} "
          f"{'tensions [N]':>14}")
    for name, run in runs.items():
        m = run["metrics"]
        r = {k: v * 1e3 for k, v in m["rmse_m"].items()}
        p = params_of[name]
        print(f"{name:<16} {p.dt_s * 1e3:>5.0f}ms {r['x']:>6.1f}mm {r['y']:>6.1f}mm {r['z']:>6.1f}mm "
              f"{r['norm']:>6.1f}mm {m['max_error_m'] * 1e3:>6.1f}mm {m['tension_min_n']:>5.1f}-{m['tension_max_n']:<6.1f}")
        table.append(f"| {name if p.law == 'online-jacobian' else f'{name} ({p.law} law)'} | {p.dt_s * 1e3:.0f} | {r['x']:.2f} | {r['y']:.2f} | "
                     f"{r['z']:.2f} | {r['norm']:.2f} | "
                     f"{m['max_error_m'] * 1e3:.2f} | {m['tension_min_n']:.1f} - {m['tension_max_n']:.1f} |")
    (out / "results.md").write_text(
        f"# Eq. 15 on the MuJoCo twin of the `{robot.name}` arm\n\n" + "\n".join(table) + "\n\n"
        "Fixed and fuzzy: the compliance law with the twin's baselines (`tdcr_twin/control/compliance_baselines.json`, "
        "tuned by `training/tune_compliance.py` on the training path generator, never on eq. 15); "
        "DRL-MTJ: the paper's law with the shipped actor `tdcr_twin/policies/drl_mtj_default.npz` "
        "(`tdcr_twin/policies/drl_mtj_default.md`); online-jacobian: the model-less peer, its tension-to-tip Jacobian "
        "estimated online (`tdcr_twin/control/online_jacobian.py`; gains and parameters in "
        "`tdcr_twin/control/online_jacobian_baselines.json`, tuned by `training/tune_online_jacobian.py` on the same "
        "training paths).\n")
    (out / "results.json").write_text(json.dumps({k: v["metrics"] for k, v in runs.items()}, indent=2))
    comparison_plot(runs, out / "comparison.png", f"Eq. 15 on the twin of the {robot.name} arm")
    print(f"\nwrote {out / 'results.md'}, {out / 'comparison.png'} and, per controller, "
          f"{', '.join(p.name for p in runs['fixed']['files'].values())} in {', '.join(str(out / k) for k in runs)}")
    print(f"demo done in {time.perf_counter() - t_start:.1f} s")
    return {"rows": rows, "runs": {k: v["metrics"] for k, v in runs.items()}, "out": out}
