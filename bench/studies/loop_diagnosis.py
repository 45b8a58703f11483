"""Why the paper's MTJ loop goes unstable away from its tuning paths: the evidence behind
``docs/workspace_control.md``.

    OMP_NUM_THREADS=1 .venv/bin/python -m bench.studies.loop_diagnosis [--out docs/workspace_control] [--no-twin]
        [--targets 25] [--bends 7]

1. The loop's plant gain: the task-space compliance Lambda (tip displacement per task force
   applied through -J^T), measured by central differences on the PCC statics and on the
   settled twin, against the model J_theta C_b J_theta^T (``control.compliance``), along
   same-direction bends and S-shapes of growing angle. With the paper's law on a quasi-static
   plant, one eigen-direction of gain lambda closes ``e' = (1 - a - b) e + a e_prev`` with
   a = lambda K_P, b = lambda K_I dt: stable iff a < 1 and b < 2 (1 - a), i.e.
   lambda < 2 / (K_I dt + 2 K_P) (Jury). The plot draws that bound for the baselines.
2. An ablation on seeded move-and-hold targets (tips of PCC equilibria, 3 s move from the
   straight arm, 4 s hold; PCC plant): the paper's law; its integral kept in tendon space;
   its gains normalized by Lambda; both (the ``compliance`` law). Held: final error <= 2 mm;
   ran away: a tension at the working limit or an error above 100 mm.
Prints the tables with wall time and peak memory; writes compliance.png and ablation.json.
"""

import json
import sys
from pathlib import Path

import numpy as np

from bench.common import Bench, parser
from tdcr_twin.control import FixedGains, Gains, MTJController
from tdcr_twin.control.baselines import BASELINES, baseline_params, compliance_params, make_tuner
from tdcr_twin.control.compliance import TaskCompliance
from tdcr_twin.pcc.inverse import tensions_for_bending
from tdcr_twin.pcc.kinematics import Kinematics
from tdcr_twin.pcc.sampling import random_tension_sets
from tdcr_twin.pcc.statics import PCCStatics
from tdcr_twin.robot import preset
from tdcr_twin.tasks.evaluation import track
from tdcr_twin.tasks.plants import PCCPlant
from tdcr_twin.tasks.trajectories import point_to_point

DF_N = 0.1  # task-force step of the central differences [N]
PRETENSION_N = 3.0  # on every tendon, so that T -/+ J^T dF stays >= 0


class TendonIntegralOnly(MTJController):
    """Ablation: the paper's gains and P/D terms, the integral kept in tendon space, no normalization."""

    def _compliance_step(self, J, lengths_m, e, edot, gains):
        p = self.params
        if not self.saturated:
            self.tension_integral = self.slack.without_common_mode(self.tension_integral - J.T @ (gains.ki * e) * p.dt_s)
        raw = -J.T @ (gains.kp * e + gains.kd * edot) + self.tension_integral
        T = self.slack.apply(raw, J)
        self.saturated = bool(T.max() >= self.slack.limit_n)
        return T


class NormalizedOnly(MTJController):
    """Ablation: the compliance law's normalization, the paper's task-space integral."""

    def _compliance_step(self, J, lengths_m, e, edot, gains):
        p = self.params
        lam_max, N = self.compliance.normalizers(lengths_m, p.compliance_floor)
        if not self.saturated:
            self.integral = self.integral + gains.ki * e * p.dt_s
        raw = -J.T @ ((gains.kp * e + gains.kd * edot) / lam_max + N @ self.integral)
        T = self.slack.apply(raw, J)
        self.saturated = bool(T.max() >= self.slack.limit_n)
        return T


def sweep_configs(robot, n=7):
    """Tension sets of same-direction bends and S-shapes of growing angle (total bend 0 to
    about 2.6 rad), plus a common pretension."""
    out = []
    for kind, sign in (("same", 1.0), ("S", -1.0)):
        for th in np.linspace(0.0, 1.3, n):
            bend = np.array([[th, 0.0], [sign * th, 0.0]])
            out.append((kind, 2 * th if sign > 0 else th, tensions_for_bending(robot, bend) + PRETENSION_N))
    return out


def measured_compliance(solve_tip, J, T):
    """(3, 3) central differences of the tip under T -/+ J^T dF, one task axis at a time."""
    C = np.zeros((3, 3))
    for a in range(3):
        dF = np.zeros(3)
        dF[a] = DF_N
        C[:, a] = (solve_tip(T - J.T @ dF) - solve_tip(T + J.T @ dF)) / (2 * DF_N)
    return C


def compliance_table(robot, twin: bool, n_bends: int = 7):
    st, kin, comp = PCCStatics(robot), Kinematics(robot), TaskCompliance(robot)
    tw = None
    if twin:
        from tdcr_twin.sim.twin import Twin

        tw = Twin(robot)

    def twin_tip(T):
        tw.reset()
        tw.set_tensions(T)
        tw.settle(tol_m_s=1e-6)
        return tw.tip_position()

    rows = []
    for kind, angle, T in sweep_configs(robot, n_bends):
        base = st.solve(T)
        J = kin.bending_jacobian(base.tendon_lengths_m)
        pcc = np.sort(np.linalg.eigvals(measured_compliance(lambda X: st.solve(X, warm_start=base).tip_m, J, T)).real)
        model = np.linalg.eigvalsh(comp.matrix(base.tendon_lengths_m))
        tws = np.sort(np.linalg.eigvals(measured_compliance(twin_tip, J, T)).real) if tw is not None else None
        rows.append({"kind": kind, "bend_rad": float(angle), "tip_m": base.tip_m.tolist(), "pcc": pcc.tolist(),
                     "model": model.tolist(), "twin": None if tws is None else tws.tolist()})
    return rows


def hold_targets(robot, n, seed=1, max_tension_n=60.0):
    st = PCCStatics(robot)
    sets = [s for s in random_tension_sets(robot, np.random.default_rng(seed), 2 * n, max_bend_rad=np.pi / 2)
            if s.tensions_n.max() <= max_tension_n][:n]
    return [(s.kind, st.solve(s.tensions_n).tip_m) for s in sets]


def ablation(robot, n):
    straight = np.array([0.0, 0.0, robot.total_length_m])
    variants = {
        "paper": (MTJController, baseline_params(), make_tuner("fixed", robot.name)),
        "tendon integral": (TendonIntegralOnly, compliance_params(error_limit_m=None, null_leak_s=0.0), make_tuner("fixed", robot.name)),
        "normalized": (NormalizedOnly, compliance_params(error_limit_m=None, null_leak_s=0.0), FixedGains(Gains(0.2, 8.0, 0.0))),
        "compliance law": (MTJController, compliance_params(error_limit_m=None, null_leak_s=0.0), FixedGains(Gains(0.2, 8.0, 0.0))),
    }
    out = {}
    wl = robot.tendons.working_limit_n
    targets = hold_targets(robot, n)  # the same seeded targets for every variant
    for name, (cls, params, tuner) in variants.items():
        finals, ran_away = [], 0
        for _, tip in targets:
            path = point_to_point(np.array([straight, tip]), move_s=3.0, dwell_s=4.0)
            res = track(cls(robot, params), tuner, PCCPlant(robot), path, preroll_timeout_s=0.05)
            e = np.linalg.norm(res.reference_m - res.tip_m, axis=1)
            finals.append(float(e[-1]))
            ran_away += bool(res.tensions_n.max() >= wl - 1e-9 or e.max() > 0.1)
        f = np.array(finals)
        out[name] = {"held": int((f <= 2e-3).sum()), "n": len(f), "median_final_m": float(np.median(f)),
                     "max_final_m": float(f.max()), "ran_away": ran_away}
        print(f"  {robot.name:<8} {name:<16} held {out[name]['held']:>2}/{len(f):<3} median final "
              f"{np.median(f) * 1e3:7.2f} mm  max final {f.max() * 1e3:7.1f} mm  ran away {ran_away}",
              file=sys.stderr, flush=True)
    return out


def plot(tables, out: Path):

    from tdcr_twin.plots import subplots

    fig, axes = subplots(1, len(tables), figsize=(6.5 * len(tables), 4.8), constrained_layout=True, squeeze=False)
    for ax, (arm, rows) in zip(axes[0], tables.items()):
        g = BASELINES[arm]["fixed"]
        bound = 2 / (g[3] * 0.05 + 2 * g[0])  # x/y gains of the paper-law baseline, dt 50 ms
        for kind, marker in (("same", "o"), ("S", "s")):
            rs = [r for r in rows if r["kind"] == kind]
            x = [r["bend_rad"] for r in rs]
            for j, colour in zip(range(3), ("C0", "C1", "C2")):
                ax.semilogy(x, [max(r["pcc"][j], 1e-7) for r in rs], marker, color=colour, mfc="none",
                            label=f"PCC, eig {j + 1}" if kind == "same" else None)
                ax.semilogy(x, [max(r["model"][j], 1e-7) for r in rs], "-" if kind == "same" else "--", color=colour,
                            lw=1, label=f"model, eig {j + 1}" if kind == "same" else None)
                if rs[0]["twin"] is not None:
                    ax.semilogy(x, [max(r["twin"][j], 1e-7) for r in rs], marker, color=colour, ms=3,
                                label=f"twin, eig {j + 1}" if kind == "same" else None)
        ax.axhline(bound, color="k", ls=":", lw=1)
        ax.text(0.02, bound * 1.15, "paper-law baseline: stable below (x, y gains)", fontsize=8)
        ax.set_xlabel("total bend [rad] (circles/solid: same direction; squares/dashed: S-shape)")
        ax.set_ylabel("eigenvalues of the task compliance [m/N]")
        ax.set_title(f"{arm}: tip motion per task force, -J^T")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, ncol=3)
    fig.savefig(out / "compliance.png", dpi=100)


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--out", default="docs/workspace_control", help="folder for compliance.png and ablation.json")
    ap.add_argument("--no-twin", action="store_true", help="skip the twin's finite differences")
    ap.add_argument("--targets", type=int, default=25, help="hold targets per arm in the ablation")
    ap.add_argument("--bends", type=int, default=7, help="bend angles per shape in the compliance sweep")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with Bench("loop_diagnosis", args):
        tables, abl = {}, {}
        print(f"{'arm':<8} {'shape':<5} {'bend':>5} {'tip z':>6}   {'PCC eigenvalues [m/N]':<30} {'model':<30} twin")
        for arm in ("default", "long"):
            robot = preset(arm)
            tables[arm] = rows = compliance_table(robot, twin=not args.no_twin, n_bends=args.bends)
            for r in rows:
                fmt = lambda v: " ".join(f"{x:9.2e}" for x in v)  # noqa: E731
                print(f"{arm:<8} {r['kind']:<5} {r['bend_rad']:5.2f} {r['tip_m'][2]:6.3f}   {fmt(r['pcc']):<30} "
                      f"{fmt(r['model']):<30} {fmt(r['twin']) if r['twin'] else '-'}")
        print()
        print(f"{'arm':<8} {'law':<16} {'held':>6} {'median final':>13} {'max final':>10} {'ran away':>9}")
        for arm in ("default", "long"):
            abl[arm] = a = ablation(preset(arm), args.targets)
            for name, r in a.items():
                print(f"{arm:<8} {name:<16} {r['held']:>2}/{r['n']:<3} {r['median_final_m'] * 1e3:>10.2f} mm "
                      f"{r['max_final_m'] * 1e3:>7.1f} mm {r['ran_away']:>9}")
        plot(tables, out)
        (out / "ablation.json").write_text(json.dumps({"compliance": tables, "ablation": abl}, indent=2))
        print(f"wrote {out / 'compliance.png'}, {out / 'ablation.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
