"""Measured data (issue 7, deliverable 3): PCC models and the twin against the real FTDCR v4 / v6.

For each robot: replay the validation split with nominal parameters, identify on the
training split, replay the validation split again; print one table (robot, model,
parameters, validation tip RMSE raw and offset-removed in mm and % of length, wall time,
peak memory). The score is the publishers': rows replayed quasi-statically in file order,
no reset between rows; "centered" = RMSE after removing the mean offset between model and
measurement. "raw" uses the nominal marker offset (0, 0, 8 mm) before identification and,
after it, the mean offset fitted on the training split (so raw stays a held-out number).

Identification (SciPy least squares on the offset-removed training error):
- pcc_kinematic: tendon length offsets (9), tendon-angle offsets per segment (3), marker
  extension along the tip axis;
- pcc_spring: the same plus the bending-stiffness scale, an angle offset per tendon (the
  routing holes) and a gain per tendon on its commanded displacement (pulley, transmission);
- twin: starts from the pcc_spring fit (the two models share every parameter) and refines
  stiffness scale, angle offsets and marker extension on every ``--twin-stride``-th training
  row (each twin evaluation replays them all; ``--twin-nfev`` least-squares steps, each with a
  finite-difference Jacobian: the twin takes a few seconds per replay), for gravity along -z
  and +z (the recordings do not document it), keeping the better on the training rows.

    OMP_NUM_THREADS=1 .venv/bin/python -m bench.studies.measured_data [--data ../shared/data/opencr-ftdcr]
        [--robots ftdcr_v4 ftdcr_v6] [--twin-nfev 8] [--rows N] [--save]

``--rows N``: the first N rows of each split only (a smoke test; not the publishers' score).
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from bench.common import Bench, parser, peak_mib
from tdcr_twin.robot import load
from tdcr_twin.validation.measured import load_recording, recording_files
from tdcr_twin.validation.replay import ReplayParameters, fit_replay, score_replay

ROOT = Path(__file__).resolve().parents[2]

BOUNDS = {"stiffness_scale": (0.05, 30.0), "tip_extension_m": (-0.02, 0.03), "angle_offsets_deg": (-20.0, 20.0),
          "tendon_angle_offsets_deg": (-20.0, 20.0), "displacement_gains": (0.5, 2.0),
          "length_offsets_m": (-0.005, 0.005)}


def describe(p: ReplayParameters, nominal: ReplayParameters) -> str:
    parts = []
    if p.stiffness_scale != nominal.stiffness_scale:
        parts.append(f"EI x{p.stiffness_scale:.2f}")
    if p.angle_offsets_deg != nominal.angle_offsets_deg:
        parts.append("dangle " + "/".join(f"{a:+.1f}" for a in p.angle_offsets_deg) + " deg")
    if p.tendon_angle_offsets_deg != nominal.tendon_angle_offsets_deg:
        a = np.array(p.tendon_angle_offsets_deg)
        parts.append(f"tendon dangle [{a.min():+.1f}, {a.max():+.1f}] deg")
    if p.displacement_gains != nominal.displacement_gains:
        g = np.array(p.displacement_gains)
        parts.append(f"gains [{g.min():.2f}, {g.max():.2f}]")
    if p.length_offsets_m != nominal.length_offsets_m:
        off = np.array(p.length_offsets_m) * 1e3
        parts.append(f"dL [{off.min():+.2f}, {off.max():+.2f}] mm")
    if p.tip_extension_m != nominal.tip_extension_m:
        parts.append(f"ext {p.tip_extension_m * 1e3:+.1f} mm")
    if p.gravity_m_s2 != nominal.gravity_m_s2:
        parts.append(f"g_z {p.gravity_m_s2[2]:+.2f}")
    return ", ".join(parts) or "nominal"


def row(robot_name, model, label, params, nominal, score, wall_s):
    return (f"| {robot_name} | {model} | {label}: {describe(params, nominal)} | "
            f"{score.rmse_raw_m * 1e3:.1f} | {score.raw_pct:.1f} | {score.rmse_centered_m * 1e3:.1f} | "
            f"{score.centered_pct:.1f} | {wall_s:.1f} | {peak_mib():.0f} |")


def held_out(robot, name, val, model, res, rows_fit: int, t_fit: float, nominal, lines, notes):
    """Score an identification on the validation split: its parameters, with the mean offset
    fitted on the training rows added to the marker offset (so the raw RMSE is held out too)."""
    p = replace(res.params, marker_offset_m=tuple(np.add(res.params.marker_offset_m, res.frame_offset_m)))
    t0 = time.perf_counter()
    stats = {}
    s = score_replay(robot, val, p, model, **({"stats": stats} if model == "twin" else {}))
    if stats.get("unsettled_rows"):
        notes.append(f"{name} {model}: {stats['unsettled_rows']} of {stats['rows']} validation rows did not settle")
    lines.append(row(name, model, "identified", res.params, nominal, s, t_fit + time.perf_counter() - t0))
    print(lines[-1], flush=True)
    notes.append(f"{name} {model}: train centered {res.before.rmse_centered_m * 1e3:.1f} -> "
                 f"{res.after.rmse_centered_m * 1e3:.1f} mm on {rows_fit} rows, "
                 f"{res.nfev} least-squares steps, {res.wall_s:.0f} s ({res.message})")
    return p


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "opencr-ftdcr"))
    ap.add_argument("--robots", nargs="+", default=["ftdcr_v4", "ftdcr_v6"])
    ap.add_argument("--twin-stride", type=int, default=10, help="twin identification on every n-th training row")
    ap.add_argument("--twin-nfev", type=int, default=8, help="least-squares steps of the twin fit")
    ap.add_argument("--spring-nfev", type=int, default=60, help="least-squares steps of the spring-PCC fit")
    ap.add_argument("--rows", type=int, help="only the first ROWS rows of each split (a smoke test)")
    args = ap.parse_args(argv)
    with Bench("measured_data", args) as bench:
        lines, notes = replay_and_identify(args)
        print()
        with bench.table():
            print("\n".join(lines))
        print()
        print("\n".join(f"- {n}" for n in notes))
    return 0


def replay_and_identify(args) -> tuple[list[str], list[str]]:
    """The table's rows (markdown, each printed as it is made) and the notes, for ``args.robots``."""
    lines = ["| robot | model | parameters | val raw mm | raw % | val centered mm | centered % | wall s | "
             "peak RSS MB |", "|---|---|---|---|---|---|---|---|---|"]
    notes = []
    for name in args.robots:
        robot = load(ROOT / "robots" / f"{name}.toml")
        files = recording_files(args.data, name)
        train, val = (load_recording(files[split]).subset(slice(0, args.rows)) for split in ("train", "val"))
        nominal = ReplayParameters()
        for model in ("pcc_kinematic", "pcc_spring", "twin"):
            t0 = time.perf_counter()
            stats = {}
            s = score_replay(robot, val, nominal, model, **({"stats": stats} if model == "twin" else {}))
            if stats.get("unsettled_rows"):
                notes.append(f"{name} {model} nominal: {stats['unsettled_rows']} of {stats['rows']} validation rows "
                             "did not settle")
            lines.append(row(name, model, "nominal", nominal, nominal, s, time.perf_counter() - t0))
            print(lines[-1], flush=True)

        out = (nominal, lines, notes)
        names_k = ("length_offsets_m", "angle_offsets_deg", "tip_extension_m")
        res = fit_replay(robot, train, names_k, nominal, "pcc_kinematic", bounds=BOUNDS)
        held_out(robot, name, val, "pcc_kinematic", res, len(train), res.wall_s, *out)

        names_s = ("stiffness_scale", "tendon_angle_offsets_deg", "displacement_gains") + names_k
        res_s = fit_replay(robot, train, names_s, nominal, "pcc_spring", bounds=BOUNDS, max_nfev=args.spring_nfev)
        held_out(robot, name, val, "pcc_spring", res_s, len(train), res_s.wall_s, *out)

        sub = train.subset(slice(0, None, args.twin_stride))
        best, t_twin = None, 0.0
        for gz in (-9.81, 9.81):
            start = replace(res_s.params, gravity_m_s2=(0.0, 0.0, gz))
            r = fit_replay(robot, sub, ("stiffness_scale", "angle_offsets_deg", "tip_extension_m"), start, "twin",
                         bounds=BOUNDS, max_nfev=args.twin_nfev)
            t_twin += r.wall_s
            notes.append(f"{name} twin, gravity z {gz:+.2f}: train-subsample centered "
                         f"{r.before.rmse_centered_m * 1e3:.1f} -> {r.after.rmse_centered_m * 1e3:.1f} mm, "
                         f"{r.wall_s:.0f} s")
            print(notes[-1], flush=True)
            if best is None or r.after.rmse_centered_m < best.after.rmse_centered_m:
                best = r
        held_out(robot, name, val, "twin", best, len(sub), t_twin, *out)
    return lines, notes


if __name__ == "__main__":
    raise SystemExit(main())
