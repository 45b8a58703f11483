"""The transfer report (issue 7, deliverable 4): one Markdown page with plots gathering the
sim-to-real checks.

    tdcr-twin report --out docs/report          # runs every step (about 20 minutes on 2 cores)
    tdcr-twin report --out docs/report --only kinematics,identify

Steps, each a command of the project run in its own process (on purpose: a step that
crashes or hangs past its timeout loses no other step, and the emulator stands in for the
robot, whose physics and cameras must not share the controller's interpreter), its standard
output kept in ``OUT/parts/STEP.txt`` and its plots copied next to the page:

1. kinematics: the emulator (``python -m hardware.emulator``) with harmonic servo inputs and
   then steps of the bend, ``tdcr-twin validate-kinematics`` on the harmonic part of the
   recording (paper section 5.3, Figure 12);
2. identify: ``tdcr-twin identify`` on that recording (stiffness, damping, friction, camera
   delay; the steps separate damping from delay);
3. measured: ``python -m bench.studies.measured_data``, the twin against the real FTDCR v4 and v6 robots;
4. transfer: ``python -m bench.studies.transfer`` (PCC plant, nominal twin, 20 held-out twins) and
   ``python -m bench.timing.hardware`` (the emulated hardware along the full eq. 17 circle).

The two bench studies read the checkout (its ``bench/`` and ``robots/``, and the shared
data beside it): the report runs them from ``ROOT``, the checkout this package is installed
from (an editable install, as ``make`` makes).

A step that fails is reported on the page with its exit status and the end of its output;
the others still run. ``--only`` re-runs some steps and keeps the others' saved outputs.

Progress goes to stderr: each command of a step as it starts and ends (with its exit status
and seconds), and while it runs a line every ``PROGRESS_S`` seconds with the seconds elapsed
and the command's latest output line. ``MINUTES`` says about how long each step takes.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STEPS = ("kinematics", "identify", "measured", "transfer")
TIME_SCALE = 4.0  # of the emulator for the kinematics/identification recording
# About how long each step takes on a 2-core machine [min], from the "[exit 0, N s]" lines
# of the December 15 report (docs/report/parts/): kinematics 116 s, identify 92 s, measured
# 300 s (ftdcr_v4) + 174 s (ftdcr_v6), transfer 130 s (bench.studies.transfer) + 333 s
# (bench.timing.hardware): 19 minutes in all. Timed again on December 23 with the machine
# shared (load 3 on 2 cores): kinematics 122 s, identify 171 s.
MINUTES = {"kinematics": 2, "identify": 2, "measured": 8, "transfer": 8}
PROGRESS_S = 30.0  # while a command runs, a progress line on stderr this often [s]
MEASURED_ROBOTS = ("ftdcr_v4", "ftdcr_v6")  # the measured step: one bench.studies.measured_data run each
MEASURED_OPTIONS = ("--twin-nfev", "25")  # ... with these options
TITLES = {"kinematics": "Kinematics and Jacobian against the camera (emulator, harmonic inputs)",
          "identify": "Identification of the twin from the recording",
          "measured": "The twin against real robots (FTDCR v4 and v6 motion capture)",
          "transfer": "Transfer of fixed, fuzzy and DRL gains"}


def durations() -> str:
    """The steps with about how long each takes (``MINUTES``), for ``--help``:
    "kinematics (about 2 min), ..., transfer (about 8 min); all about 20 min on 2 cores"."""
    steps = ", ".join(f"{s} (about {MINUTES[s]:g} min)" for s in STEPS)
    return f"{steps}; all four about {5 * round(sum(MINUTES.values()) / 5):g} min on a 2-core machine"


def _latest_line(log: Path, start: int) -> str:
    """The last non-empty line (or carriage-return piece, "eq17:  40.0 %") written to ``log``
    after byte ``start``, at most 100 characters; "" if none."""
    with open(log, "rb") as f:
        f.seek(0, os.SEEK_END)
        f.seek(max(start, f.tell() - 4096))
        tail = f.read().decode("utf-8", errors="replace")
    pieces = [p.strip() for p in tail.replace("\r", "\n").split("\n") if p.strip()]
    return pieces[-1][:100] if pieces else ""


def _run(cmd, log: Path, *, step: str, label: str, timeout_s: float = 3600) -> int:
    """Run ``cmd`` from ``ROOT``, its output appended to ``log``; its exit status (-1 when it
    was stopped at ``timeout_s`` [s]). On stderr: "report: STEP: LABEL ..." when it starts,
    every ``PROGRESS_S`` seconds the seconds elapsed and its latest output line, and its exit
    status and seconds when it ends."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    t0 = time.monotonic()
    print(f"report: {step}: {label} ...", file=sys.stderr, flush=True)
    with open(log, "a", encoding="utf-8") as f:
        f.write(f"$ {' '.join(str(c) for c in cmd)}\n")
        f.flush()
        start = f.tell()
        proc = subprocess.Popen([str(c) for c in cmd], cwd=ROOT, env=env, stdout=f, stderr=subprocess.STDOUT)
        next_line = t0 + PROGRESS_S
        try:
            while True:
                try:
                    code = proc.wait(timeout=max(0.05, min(next_line, t0 + timeout_s) - time.monotonic()))
                    break
                except subprocess.TimeoutExpired:
                    pass
                now = time.monotonic()
                if now - t0 >= timeout_s:
                    code = -1
                    break
                if now >= next_line:
                    latest = _latest_line(log, start)
                    print(f"report: {step}: {label}, {now - t0:.0f} s; latest output: {latest or '(none yet)'}",
                          file=sys.stderr, flush=True)
                    next_line += PROGRESS_S
        finally:  # timed out, or the report was stopped (Ctrl-C): the command stops too
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        f.write(f"[exit {code}, {time.monotonic() - t0:.0f} s]\n\n")
    print(f"report: {step}: {label} exit {code} in {time.monotonic() - t0:.0f} s", file=sys.stderr, flush=True)
    return code


def _emulator(out: Path, log: Path, time_scale: float):
    """Start the emulator; (process, its emulator.json) once it is live."""
    info_path = out / "emulator.json"
    info_path.unlink(missing_ok=True)
    f = open(log, "a", encoding="utf-8")
    proc = subprocess.Popen([sys.executable, "-m", "hardware.emulator", "--out", str(out), "--time-scale",
                             str(time_scale)], cwd=ROOT, stdout=f, stderr=subprocess.STDOUT)
    t_end = time.time() + 120
    while time.time() < t_end and proc.poll() is None:
        if info_path.exists():
            try:
                return proc, json.loads(info_path.read_text())
            except json.JSONDecodeError:
                pass
        time.sleep(0.2)
    proc.kill()
    raise RuntimeError(f"the emulator did not start (see {log})")


def step_kinematics(out: Path, parts: Path) -> int:
    log = parts / "kinematics.txt"
    # Time scale 4: the virtual cameras' latency is wall-clock time, and its jitter in robot
    # seconds (which biases the damping fitted from the steps) shrinks with the time scale.
    print("report: kinematics: starting the emulator ...", file=sys.stderr, flush=True)
    proc, info = _emulator(out / "emulator", log, TIME_SCALE)
    try:
        return _run([sys.executable, "-m", "sim2real.cli", "validate-kinematics", "--robot", info["robot"],
                     "--port", info["port"], "--cameras", ",".join(info["cameras"]),
                     "--camera-models", ",".join(info["camera_models"]), "--time-scale", str(TIME_SCALE),
                     "--harmonic", "5,4,2", "--steps", "4,0.8,20", "--out", str(out / "kinematics")], log,
                    step="kinematics", label="validate-kinematics on the emulator (harmonic inputs, then steps)")
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=30)


def step_identify(out: Path, parts: Path) -> int:
    return _run([sys.executable, "-m", "sim2real.cli", "identify", "--log", str(out / "kinematics" / "log.csv"),
                 "--robot", "long", "--out", str(out / "identify")], parts / "identify.txt",
                step="identify", label="identify on the kinematics recording")


def step_measured(out: Path, parts: Path) -> int:
    log = parts / "measured.txt"
    code = 0
    for k, robot in enumerate(MEASURED_ROBOTS, start=1):
        code |= _run([sys.executable, "-m", "bench.studies.measured_data", "--robots", robot, *MEASURED_OPTIONS], log,
                     step="measured", label=f"{robot} ({k} of {len(MEASURED_ROBOTS)})")
    return code


def step_transfer(out: Path, parts: Path) -> int:
    log = parts / "transfer.txt"
    code = _run([sys.executable, "-m", "bench.studies.transfer"], log, step="transfer",
                label="bench.studies.transfer, PCC, twin and 20 held-out twins (1 of 2)")
    return code | _run([sys.executable, "-m", "bench.timing.hardware", "--time-scale", "1.5", "--out",
                        str(out / "hardware")], log, step="transfer",
                       label="bench.timing.hardware, eq. 17 on the emulated hardware (2 of 2)")


RUNNERS = {"kinematics": step_kinematics, "identify": step_identify, "measured": step_measured,
           "transfer": step_transfer}


def _progress(line: str) -> bool:
    """Whether a line of a step's output is progress, which the page leaves out: tracking's
    ("eq17:  40.0 %") and identify's ("identify: 20 replays, best training tip RMSE ...")."""
    ln = line.strip()
    return (ln.startswith(("eq15:", "eq17:")) and ln.endswith("%")) or (
        ln.startswith("identify: ") and " replays, best training tip RMSE " in ln)


def _section(step: str, out: Path, parts: Path, status: dict) -> str:
    text = (parts / f"{step}.txt").read_text(encoding="utf-8") if (parts / f"{step}.txt").exists() else ""
    lines = [f"## {TITLES[step]}", ""]
    code = status.get(step)
    if code == 4:  # hardware.run (and validate-kinematics after it): finished, but with problems
        lines += ["**Completed with problems (exit 4)**: see the run's status in the output below.", ""]
    elif code not in (0, None):
        lines += [f"**This step failed (exit {code}).** The end of its output:", "", "```",
                  *text.splitlines()[-25:], "```", ""]
        return "\n".join(lines)
    if not text:
        return "\n".join(lines + ["Not run.", ""])
    keep = [ln for ln in text.splitlines() if not _progress(ln)]
    lines += ["```", *keep, "```", ""]
    images = {"kinematics": ["kinematics/kinematics.png"], "identify": ["identify/identify.png"],
              "transfer": [f"hardware/{c}/tracking.png" for c in ("fixed", "fuzzy", "drl")]}.get(step, [])
    for rel in images:
        src = out / rel
        if src.exists():
            name = rel.replace("/", "_")
            shutil.copyfile(src, out / name)
            lines += [f"![{rel}]({name})", ""]
    return "\n".join(lines)


def _json(path: Path) -> dict:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return {}


def _mm(v) -> str:
    return f"{1e3 * v:.2f} mm" if isinstance(v, (int, float)) else "-"


def _hidden() -> dict:
    """The emulator's hidden parameters the kinematics recording ran with (its default
    configuration, which ``step_kinematics`` starts it with), as the emulator reads them."""
    from dataclasses import asdict

    from hardware.emulator.physics import EmulatorConfig

    try:
        return asdict(EmulatorConfig.load())
    except (OSError, ValueError):
        return {}


def summary(out: Path) -> list[str]:
    """The headline figures of every step against the issue's targets, read from the steps'
    outputs (``kinematics/kinematics.json``, ``identify/identified.json``, ``parts/*.txt``);
    a figure whose output is missing is shown as '-'."""
    rows = []
    k = _json(out / "kinematics" / "kinematics.json")
    if k:
        fk, fk0 = k.get("fk_rmse_m", {}), k.get("fk_rmse_offset_removed_m", {})
        rows.append(("FK tip vs camera, emulator (RMSE)", f"{_mm(fk.get('norm'))} ({_mm(fk0.get('norm'))} offset "
                     "removed)", "camera accuracy on the nominal emulator (test)", ""))
        v = k.get("velocity_rmse_m_s", {}).get("norm")
        c = k.get("camera_speed_rms_m_s")
        if v is not None and c is not None:
            rows.append(("J dL/dt vs camera velocity (RMSE)", f"{1e3 * v:.1f} mm/s at {1e3 * c:.0f} mm/s RMS", "-", ""))
    ident = _json(out / "identify" / "identified.json")
    if ident:
        hidden, vals = _hidden(), ident.get("values", {})
        for name in ("stiffness_scale", "damping_scale"):
            h, f = hidden.get(name), vals.get(name)
            if isinstance(h, (int, float)) and isinstance(f, (int, float)):
                err = abs(f / h - 1)
                rows.append((f"identified {name.replace('_', ' ')} (emulator)", f"{f:.2f} (hidden {h:g}, "
                             f"{100 * (f / h - 1):+.0f} %)", "within 10 %", "yes" if err <= 0.1 else "no"))
        r = ident.get("rmse_m", {})
        a, b = r.get("nominal", {}).get("held_out"), r.get("fitted", {}).get("held_out")
        if isinstance(a, (int, float)) and isinstance(b, (int, float)):
            rows.append(("held-out tip RMSE, nominal -> identified twin", f"{_mm(a)} -> {_mm(b)}", "halved",
                         "yes" if b <= a / 2 else "no"))
    measured = out / "parts" / "measured.txt"
    if measured.exists():
        cells = [[c.strip() for c in ln.strip().strip("|").split("|")]
                 for ln in measured.read_text(encoding="utf-8").splitlines() if ln.startswith("| ftdcr_")]
        for robot in sorted({c[0] for c in cells}):
            twin = [c for c in cells if c[0] == robot and c[1] == "twin" and c[2].startswith("identified")]
            pcc = [c for c in cells if c[0] == robot and c[1] == "pcc_kinematic" and c[2].startswith("nominal")]
            if twin and pcc:
                t_mm, t_pct, p_mm = float(twin[-1][5]), float(twin[-1][6]), float(pcc[-1][5])
                rows.append((f"{robot} validation, identified twin (offset removed)", f"{t_mm:.1f} mm ({t_pct:.1f} %)",
                             "<= 3 % of length", "yes" if t_pct <= 3.0 else "no"))
                rows.append((f"{robot}: identified twin vs nominal PCC", f"{t_mm:.1f} vs {p_mm:.1f} mm",
                             "better", "yes" if t_mm < p_mm else "no"))
    transfer = out / "parts" / "transfer.txt"
    if transfer.exists():
        for ln in transfer.read_text(encoding="utf-8").splitlines():
            f = ln.split()
            if len(f) >= 6 and f[0] in ("eq15", "eq17") and f[2] in ("fixed", "fuzzy", "drl"):
                rows.append((f"{f[0]} ({f[1]} arm), {f[2]} gains: PCC / twin / held-out mean",
                             f"{f[3]} / {f[4]} / {f[5]}", "-", ""))
            elif len(f) >= 8 and f[0] in ("fixed", "fuzzy", "drl") and f[-1] in ("done", "problems", "tripped", "failed"):
                rows.append((f"eq17 on the emulated hardware, {f[0]} gains", f"{f[1]} RMSE, {f[2]} max", "-", ""))
    if not rows:
        return []
    lines = ["## Summary", "", "| check | measured | target | met |", "|---|---|---|---|"]
    lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows]
    return lines + ["", "The sections below hold the outputs these figures come from.", ""]


def write_report(out: Path, status: dict) -> Path:
    parts = out / "parts"
    page = ["# tdcr-twin transfer report", "",
            f"Generated by `tdcr-twin report --out {out}` on {time.strftime('%Y-%m-%d')}; each section is "
            "the printed output of the command shown in it (`parts/`).", ""]
    page += summary(out)
    for step in STEPS:
        page.append(_section(step, out, parts, status))
    path = out / "report.md"
    path.write_text("\n".join(page), encoding="utf-8")
    return path


def main(out: str | Path, only=None) -> int:
    out = Path(out)
    parts = out / "parts"
    parts.mkdir(parents=True, exist_ok=True)
    steps = list(STEPS) if not only else list(only)
    bad = [s for s in steps if s not in STEPS]
    if bad:
        raise ValueError(f"unknown report step(s) {bad}; steps: {', '.join(STEPS)}")
    status_path = parts / "status.json"
    status = json.loads(status_path.read_text()) if status_path.exists() else {}
    for step in steps:
        (parts / f"{step}.txt").unlink(missing_ok=True)
        print(f"report: {step} (about {MINUTES[step]:g} min on 2 cores) ...", file=sys.stderr, flush=True)
        t0 = time.time()
        try:
            status[step] = RUNNERS[step](out, parts)
        except Exception as exc:  # noqa: BLE001 - one failed step must not lose the others
            with open(parts / f"{step}.txt", "a", encoding="utf-8") as f:
                f.write(f"{exc!r}\n")
            status[step] = 1
        print(f"report: {step} exit {status[step]} in {time.time() - t0:.0f} s", file=sys.stderr, flush=True)
        status_path.write_text(json.dumps(status, indent=2))
    path = write_report(out, status)
    print(f"wrote {path}")
    return 0 if all(v == 0 for v in status.values()) else 1
