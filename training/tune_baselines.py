"""Honest tuning of the two baselines, fixed-gain MTJ and Fuzzy-MTJ, on a training path that
is neither eq. 15 nor eq. 17 (issue 4, deliverable 7).

    .venv/bin/python training/tune_baselines.py [--robot default] [--seed 0] [--out training/results]

Training path: ``trajectories.random_moves`` (seed 0, 8 minimum-jerk moves of 1.5 s between
random one-plane bends, 0.5 s dwell), control period 0.05 s. Cost of a candidate: the worst
of three runs along the path, on the PCC plant (the paper's simulation plant) and on the
nominal MuJoCo twin with its gains, and on the PCC plant with its gains 1.5 times larger (a
gain margin); each run's cost is the RMSE of the tip-error norm (eq. 16), plus 1 m if a
tension reaches the working limit (a saturating controller is not a candidate), or 10 m if
the run fails. Without the twin and the margin, the quasi-static PCC plant rewards integral
gains at its stability edge, which then diverge on another path.

Fixed gains:
1. a grid over one K_P, K_I, K_D for all axes, with and without the MTJ term h (48 runs);
2. Nelder-Mead on the logarithms of six gains (x and y share theirs: the arm is symmetric
   about its axis to within its tendon pattern; K_D + 0.01 so that zero is reachable) from
   the best grid point, up to 150 runs.
Fuzzy-MTJ: Nelder-Mead on the logarithms of its range bounds (low and high factors on the
tuned fixed K_P and K_I of each axis, K_D low and high on all axes) and its two input scales,
from 0.8x to 1.2x the tuned fixed gains (``--fuzzy-start``), up to 120 runs.

Writes ``baselines.json`` (the tuned gains and ranges, the command, every evaluated point) and
``search.png`` (cost against run). ``training/write_baselines.py`` copies the result into ``tdcr_twin/control/paper_baselines.json``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

from training.threads import one_thread_by_default

if __name__ == "__main__":  # run as a script (not imported): before NumPy loads
    one_thread_by_default()

import numpy as np  # noqa: E402
from scipy.optimize import minimize  # noqa: E402

from tdcr_twin.control import FixedGains, FuzzyGainTuner, Gains, MTJController, MTJParams  # noqa: E402
from tdcr_twin.tasks.evaluation import track  # noqa: E402
from tdcr_twin.tasks.plants import PCCPlant, TwinPlant  # noqa: E402
from tdcr_twin.robot import load  # noqa: E402
from tdcr_twin.tasks.trajectories import random_moves  # noqa: E402

SATURATION_PENALTY_M = 1.0
FAILURE_COST_M = 10.0
N_MOVES = 8
GAIN_MARGIN = 1.5


def run_cost(robot, traj, tuner, use_h: bool, plant) -> float:
    try:
        res = track(MTJController(robot, MTJParams(use_h=use_h)), tuner, plant, traj)
    except Exception:  # a diverging run (statics failure): the worst candidate
        return FAILURE_COST_M
    m = res.metrics
    c = m["rmse_m"]["norm"]
    if not np.isfinite(c):
        return FAILURE_COST_M
    if m["tension_max_n"] >= robot.tendons.working_limit_n - 1e-9:
        c += SATURATION_PENALTY_M
    return float(c)


def cost(robot, traj, make_tuner, use_h: bool) -> float:
    """Worst of three training-path costs: on the PCC plant and on the nominal twin with the
    candidate's gains, and on the PCC plant with all its gains 1.5 times larger (a gain
    margin: the quasi-static PCC plant alone rewards gains at its stability edge, which
    then diverge on another path). ``make_tuner(scale)`` builds the candidate's tuner."""
    return max(run_cost(robot, traj, make_tuner(1.0), use_h, PCCPlant(robot)),
               run_cost(robot, traj, make_tuner(1.0), use_h, TwinPlant(robot)),
               run_cost(robot, traj, make_tuner(GAIN_MARGIN), use_h, PCCPlant(robot)))


def fuzzy_from(theta, fixed: np.ndarray, scale: float = 1.0) -> FuzzyGainTuner:
    """theta: log of (K_P low, K_P high, K_I low, K_I high factors on the tuned fixed gains of
    each axis, K_D low + 0.01, K_D high + 0.01 [same on all axes], e_scale [m], edot_scale [m/s]);
    every range bound times ``scale``."""
    v = np.exp(theta)
    kp = [fixed[0:3] * min(v[0:2]) * scale, fixed[0:3] * max(v[0:2]) * scale]
    ki = [fixed[3:6] * min(v[2:4]) * scale, fixed[3:6] * max(v[2:4]) * scale]
    kd = sorted(np.maximum(v[4:6] - 0.01, 0.0) * scale)
    return FuzzyGainTuner({"kp": kp, "ki": ki, "kd": kd}, e_scale_m=v[6], edot_scale_m_s=v[7])


class SearchLog:
    """Every point the search evaluated, in order (``entries``: stage, params, cost_m), with a
    progress line on stderr per point; ``entries`` may start with an earlier search's."""

    def __init__(self, entries=()):
        self.t0 = time.perf_counter()
        self.entries = list(entries)

    def record(self, stage: str, params: dict, c: float) -> float:
        self.entries.append({"stage": stage, "params": params, "cost_m": c})
        best = self.best(stage)["cost_m"]
        print(f"\r{stage:<8} run {len(self.entries):4d}  cost {c * 1e3:9.2f} mm  best {best * 1e3:8.2f} mm  "
              f"{time.perf_counter() - self.t0:6.0f} s", end="", file=sys.stderr, flush=True)
        return c

    def best(self, stage: str | None = None) -> dict:
        """The cheapest entry (of ``stage``, or of all)."""
        return min((r for r in self.entries if stage is None or r["stage"] == stage), key=lambda r: r["cost_m"])


def main(argv=None) -> int:
    args = parse_args(argv)
    robot = load(args.robot)
    traj = random_moves(robot, np.random.default_rng(args.seed), N_MOVES)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    previous = json.loads(Path(args.fixed_from).read_text()) if args.fixed_from else None
    log = SearchLog(r for r in previous["log"] if r["stage"] in ("grid", "fixed")) if previous else SearchLog()
    if previous is not None:
        fixed = previous["fixed"]  # its fixed gains (and, above, their search log)
    else:
        fixed = grid_search(robot, traj, log)
        if not args.grid_only:
            fixed = tune_fixed(robot, traj, log, fixed)
    fuzzy = tune_fuzzy(robot, traj, log, fixed, args.fuzzy_start, start_only=args.grid_only)
    summary = {
        "command": "python training/tune_baselines.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "robot": robot.name,
        "training_path": {"kind": "random_moves", "seed": args.seed, "n_moves": N_MOVES, "move_s": 1.5, "dwell_s": 0.5,
                          "duration_s": traj.duration_s},
        "plant": "pcc", "dt_s": 0.05,
        "fixed": fixed,
        "fuzzy": fuzzy,
        "runs": len(log.entries),
        "wall_s": time.perf_counter() - log.t0,
        "log": log.entries,
    }
    (out / "baselines.json").write_text(json.dumps(summary, indent=1))
    plot_search(log.entries, f"{robot.name}, random_moves seed {args.seed}", out / "search.png")
    print(f"fixed: use_h={fixed['use_h']} gains {np.round(fixed['gains'], 3).tolist()} cost "
          f"{fixed['cost_m'] * 1e3:.2f} mm")
    print(f"fuzzy: {summary['fuzzy']}")
    print(f"{len(log.entries)} runs in {summary['wall_s']:.0f} s; wrote {out / 'baselines.json'} and {out / 'search.png'}")
    return 0


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", default="default", help="preset name or robot TOML file")
    ap.add_argument("--seed", type=int, default=0, help="seed of the training path")
    ap.add_argument("--out", default="training/results", help="output folder")
    ap.add_argument("--grid-only", action="store_true", help="skip the Nelder-Mead stages (quick look)")
    ap.add_argument("--fuzzy-start", default="0.8,1.2", metavar="LOW,HIGH", type=factor_pair,
                    help="initial range factors of the fuzzy search on the tuned fixed gains")
    ap.add_argument("--fixed-from", metavar="JSON", help="take the fixed gains from an earlier baselines.json "
                    "(its search log is kept) and tune only the fuzzy ranges")
    return ap.parse_args(argv)


def factor_pair(text: str) -> tuple[float, float]:
    """``--fuzzy-start`` ``LOW,HIGH``."""
    lo, hi = (float(v) for v in text.split(","))
    return lo, hi


def grid_search(robot, traj, log: SearchLog) -> dict:
    """1. A grid over one K_P, K_I, K_D for all axes, with and without the MTJ term h (48 runs):
    the best point (``use_h``, ``gains``, ``cost_m``)."""
    for use_h, kp, ki, kd in itertools.product([False, True], [2, 4, 8], [20, 40, 80, 160], [0.0, 0.1]):
        g = Gains([kp] * 3, [ki] * 3, [kd] * 3)
        log.record("grid", {"use_h": use_h, "gains": g.as_vector().tolist()},
                   cost(robot, traj, lambda k, g=g: FixedGains(g.scaled(k)), use_h))
    print(file=sys.stderr)
    best = log.best()
    return {"use_h": best["params"]["use_h"], "gains": best["params"]["gains"], "cost_m": best["cost_m"]}


KD_OFFSET_S = 0.01  # [s]: K_D + this is searched in log-coordinates, so that K_D = 0 is reachable


def to_gains(theta) -> Gains:
    """theta: log of K_P xy, K_P z, K_I xy, K_I z, K_D xy + offset, K_D z + offset (x and y
    share theirs, the arm being symmetric about its axis to within its tendon pattern)."""
    v = np.exp(np.asarray(theta, dtype=float))
    v[4:6] = np.maximum(v[4:6] - KD_OFFSET_S, 0.0)
    return Gains.from_vector(v[[0, 0, 1, 2, 2, 3, 4, 4, 5]])


def to_theta(six) -> np.ndarray:
    """The log-coordinates of six gains (K_P xy, K_P z, K_I xy, K_I z, K_D xy, K_D z): ``to_gains``' inverse."""
    six = np.asarray(six, dtype=float)
    return np.log(np.where(np.arange(6) >= 4, six + KD_OFFSET_S, six))


def tune_fixed(robot, traj, log: SearchLog, start: dict) -> dict:
    """2. Nelder-Mead on the logarithms of six gains from ``start`` (the grid's best; its
    ``use_h`` kept): the result (``use_h``, ``gains``, ``cost_m``)."""
    use_h, g0 = start["use_h"], np.array(start["gains"])

    def f_fixed(theta):
        g = to_gains(theta)
        return log.record("fixed", {"use_h": use_h, "gains": g.as_vector().tolist()},
                          cost(robot, traj, lambda k: FixedGains(g.scaled(k)), use_h))

    theta0 = to_theta(g0[[0, 2, 3, 5, 6, 8]])
    res = minimize(f_fixed, theta0, method="Nelder-Mead", options={"maxfev": 150, "xatol": 0.02, "fatol": 1e-5})
    print(file=sys.stderr)
    return {"use_h": use_h, "gains": to_gains(res.x).as_vector().tolist(), "cost_m": float(res.fun)}


def tune_fuzzy(robot, traj, log: SearchLog, fixed: dict, factors: tuple[float, float], start_only: bool) -> dict:
    """3. Nelder-Mead on the Fuzzy-MTJ ranges around the tuned ``fixed`` gains, per axis
    (``fuzzy_from``), from ``factors`` (low, high) on them (``start_only``: that point alone):
    the best point (``use_h``, ``kp``, ``ki``, ``kd``, ``e_scale_m``, ``edot_scale_m_s``, ``cost_m``)."""
    use_h, gf = fixed["use_h"], np.array(fixed["gains"])
    lo, hi = factors
    kd_hi = float(np.max(gf[6:9]))  # K_D from 0 to the largest tuned fixed K_D
    theta0 = np.log([lo, hi, lo, hi, 0.01, kd_hi + 0.01, 0.02, 0.1])

    def f_fuzzy(theta):
        tuner = fuzzy_from(theta, gf)
        params = {k: [tuner.low[k].tolist(), tuner.high[k].tolist()] for k in ("kp", "ki", "kd")}
        params.update(e_scale_m=float(tuner.e_scale[0]), edot_scale_m_s=float(tuner.edot_scale[0]))
        return log.record("fuzzy", {"use_h": use_h, **params},
                          cost(robot, traj, lambda k: fuzzy_from(theta, gf, k), use_h))

    if start_only:
        f_fuzzy(theta0)
    else:
        minimize(f_fuzzy, theta0, method="Nelder-Mead", options={"maxfev": 120, "xatol": 0.02, "fatol": 1e-5})
    best = log.best("fuzzy")
    print(file=sys.stderr)
    return {"use_h": use_h, **{k: best["params"][k] for k in ("kp", "ki", "kd", "e_scale_m", "edot_scale_m_s")},
            "cost_m": best["cost_m"]}


def plot_search(log: list[dict], title: str, path: Path) -> Path:
    """Cost against run, a colour per stage (``search.png``)."""
    from tdcr_twin.plots import subplots

    fig, ax = subplots(figsize=(8, 4), constrained_layout=True)
    for stage, color in (("grid", "0.6"), ("fixed", "C0"), ("fuzzy", "C1")):
        idx = [i for i, r in enumerate(log) if r["stage"] == stage]
        ax.semilogy(idx, [min(log[i]["cost_m"], 2.0) * 1e3 for i in idx], ".", ms=3, color=color, label=stage)
    ax.set_xlabel("run")
    ax.set_ylabel("cost: RMSE on the training path [mm] (+1000 if saturated)")
    ax.set_title(f"Baseline gain search on {title}, PCC plant")
    ax.legend()
    ax.grid(alpha=0.3, which="both")
    fig.savefig(path, dpi=100)
    return path


if __name__ == "__main__":
    raise SystemExit(main())
