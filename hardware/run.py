"""Run the cascade controller on the robot (or on the emulator, which is the same to it).

    python -m hardware.run --port /dev/ttyUSB0 --cameras /dev/video0,/dev/video2 \\
        --camera-models cam_xz.json,cam_yz.json --trajectory eq17 --controller drl [--policy FILE]
    python -m hardware.run --emulator runs/emulator --trajectory eq17 --controller drl

``--emulator DIR`` takes the port, the cameras, their models and the time scale from the
DIR/emulator.json of a running ``python -m hardware.emulator`` (``connect``).

One fixed-period cycle at the load-cell rate (``inner.period_s`` of the rig file, times
``--time-scale`` against an emulator that runs slower than real time):

    read the board -> check (safety) -> [every outer_every cycles (the controller's period, in
    inner periods: ``cascade.outer_every``): read servos and the
    camera tip, MTJ step with the gain tuner -> desired tensions, clamped] -> tension PI ->
    sync-write six goal positions -> log

Phases: pretension (every tendon to the minimum pretension), pre-roll (hold the path's start
until the tip is there, at most ``--preroll-s``), track (the path, its time from the board's
clock so that a slow emulator or a late cycle does not shift the reference). A cycle that
starts more than one period late is counted as an overrun and flagged in the log.

Whatever ends the run (the end of the path, a safety trip, Ctrl-C, SIGTERM, an exception):
torque off on every servo, port closed, log flushed; then the plots and the RMSE table of
the track phase (paper Figure 13) are written to ``--out``, with ``summary.json`` (status,
problems, trips, the checks' numbers); ``results.md`` ends with the run's verdict (the exit
status below) and every problem of summary.json. ``--estop`` only turns the torque off on
every servo and exits. Numbers out of range (a --duration, --preroll-s or --time-scale that
is not > 0, a --max-late-fraction outside 0-1) are refused before anything is opened.

Exit status (``status`` in summary.json and the last line on stderr, "run STATUS; torque off ...", say it):

  0    done: the run reached its end and every check below passed
  4    done with problems: it reached its end, but its log is not to be trusted; summary.json
       lists the problems (``problems``), the status line says each one:
         late_cycles             more than --max-late-fraction (default 5 %) of the cycles of
                                 the measured phase (track, harmonic, steps) started late
         preroll_timed_out       (tracking) the tip was not within 3 mm of the path's start
                                 when --preroll-s ran out
         tensions_out_of_limits  (tracking) in more than 1 % of the track cycles a measured
                                 tension left [min_pretension_n, soft_limit_n] by more than
                                 the tension loop's resolution (0.46 N with configs/rig.toml)
         diverged, inaccurate,   (tracking) as ``tdcr-twin track`` judges them
         saturated
  3    tripped: a safety trip stopped the run (the reason follows)
  130  interrupted: SIGINT (Ctrl-C) or SIGTERM
  1    error: an exception, or --estop could not confirm the torque off of every servo
  2    bad input: arguments or rig file
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tdcr_twin.rig.ax12a import TICKS_PER_RAD
from tdcr_twin.rig.config import DEFAULT_RIG, RigConfig
from .log import CycleLog, load_log, named, stacked, tracking_result
from .safety import Trip

__all__ = ["FLOOR_MARGIN_N", "MAX_LATE_FRACTION", "MAX_TENSION_OUT_FRACTION", "CascadeRun", "RunVerdict", "judge", "main",
           "results_verdict", "run_problems", "step_windings", "tension_tolerance_n", "write_tracking_results"]

GOLDEN_ANGLE_RAD = np.pi * (3 - np.sqrt(5))  # 137.5 degrees: successive step directions never repeat

EXIT_DONE, EXIT_ERROR, EXIT_BAD_INPUT, EXIT_TRIPPED, EXIT_PROBLEMS, EXIT_INTERRUPTED = 0, 1, 2, 3, 4, 130
MEASURED_PHASES = ("track", "harmonic", "steps")  # the phases whose log is the run's result
# late_cycles: a late cycle (one that started more than a period late) left the tension loop
# two periods or more without a correction and stretched its outer MTJ step; the loops were
# designed (the PI) and trained (the DRL tuner) at fixed periods. At 5 % they run on average
# within about 5 % of those rates. A computer that keeps up misses far fewer (the report's
# eq. 17 runs: 1-9 of 7000 cycles), one that cannot, far more (27 % of a run at time scale 1
# on a loaded 2-core machine).
MAX_LATE_FRACTION = 0.05
# The MTJ's pretension floor sits this far above the rig's min_pretension_n [N]: the inner loop
# (3 Hz) lags a desired tension that moves quickly (the tendon damping moves it every period),
# and a tendon held at the floor itself dipped below min_pretension_n by more than the
# tolerance in 6-15 % of the cycles on the emulator (configs/emulator.toml, eq. 17; 0 % on the
# cascade plant with a 1 N margin, 5 % without).
FLOOR_MARGIN_N = 1.0

# tensions_out_of_limits: desired tensions are clamped to [min_pretension_n, soft_limit_n]
# and the tension PI, a first-order loop on the series spring without overshoot at its
# design period, holds a measured tension within ``tension_tolerance_n`` of the desired one.
# Disturbances faster than its bandwidth (an MTJ step, the arm's swing) push a tension past
# that for a cycle or two; in more than 1 % of the cycles the loop did not hold its limits
# (late cycles: at twice the period and one more cycle of delay the PI overshoots by 25 %;
# a snag; a servo at its torque limit).
MAX_TENSION_OUT_FRACTION = 0.01


def tension_tolerance_n(cfg: RigConfig) -> float:
    """How closely the tension loop holds a tension [N]: the larger of 0.3 N, 30 % of the
    minimum pretension and two servo ticks' worth of tension (k r / ticks per rad: a position
    servo stops within its compliance margin of a tick from a goal that is itself rounded to
    a tick). The pretension is reached within it, and a run's tensions must stay within it of
    their limits (``run_problems``); 0.46 N with configs/rig.toml."""
    per_tick = cfg.inner.series_stiffness_n_m * cfg.servos.pulley_radius_m / TICKS_PER_RAD
    return max(0.3, 0.3 * cfg.safety.min_pretension_n, 2 * per_tick)


def run_problems(log: dict, cfg: RigConfig, *, tracking: bool, preroll_converged: bool | None = None,
                 preroll_s: float | None = None, preroll_tol_m: float = 0.003,
                 max_late_fraction: float = MAX_LATE_FRACTION,
                 max_tension_out_fraction: float = MAX_TENSION_OUT_FRACTION) -> tuple[dict, dict]:
    """The checks of a run's log (``load_log``; module docstring, exit status 4):
    ({problem: message}, {the checks' numbers}). Late cycles count in ``MEASURED_PHASES``; the
    pre-roll (``preroll_converged`` False: timed out after ``preroll_s``) and the tensions
    only when ``tracking``, the tensions over every track cycle."""
    problems: dict[str, str] = {}
    phase = np.asarray(log["phase"])
    measured = np.isin(phase, MEASURED_PHASES)
    names = [p for p in MEASURED_PHASES if np.any(phase == p)]
    late = int(np.sum(log["overrun"][measured] == 1))
    n = int(measured.sum())
    checks: dict = {"measured_cycles": n, "late_cycles": late, "late_fraction": late / n if n else 0.0,
                    "max_late_fraction": max_late_fraction}
    if n and late / n > max_late_fraction:
        problems["late_cycles"] = (f"{late} of the {n} cycles ({100 * late / n:.1f} %) of the {'/'.join(names)} "
                                   f"phase started late, more than {100 * max_late_fraction:g} % (a busy computer or "
                                   "a slow bus: the log's overrun column)")
    if tracking and preroll_converged is False:
        problems["preroll_timed_out"] = (f"the pre-roll timed out after {preroll_s or 0:.1f} s: tracking started with "
                                         f"the tip more than {preroll_tol_m * 1e3:g} mm from the path's start")
    track = phase == "track"
    if tracking and np.any(track):
        lo, hi, tol = cfg.safety.min_pretension_n, cfg.safety.soft_limit_n, tension_tolerance_n(cfg)
        T = stacked(log, "tensions", len(cfg.servos.ids))[track]
        out = np.any((T < lo - tol) | (T > hi + tol), axis=1)
        share = float(out.mean())
        checks.update(tension_out_fraction=share, max_tension_out_fraction=max_tension_out_fraction,
                      tension_tolerance_n=tol)
        if share > max_tension_out_fraction:
            problems["tensions_out_of_limits"] = (
                f"a measured tension was outside {lo:g}-{hi:g} N by more than {tol:.2f} N in {100 * share:.1f} % "
                f"of the track cycles, more than {100 * max_tension_out_fraction:g} % (measured "
                f"{np.nanmin(T):.2f}-{np.nanmax(T):.2f} N)")
    return problems, checks


def step_windings(tau_s, amplitude_rad: float, hold_s: float, phase_rad) -> np.ndarray:
    """The windings of the step input above the pretension [rad] at ``tau_s`` seconds into
    it, one per tendon (``phase_rad`` (n,): 0, 120, 240 degrees within each segment)::

        j = floor(tau / hold),  a_j = A (j even) or A / 2 (j odd),  psi_j = j * 137.5 deg
        w_i(tau) = a_j (1 + sin(psi_j - phase_i))

    every ``hold_s`` the bend jumps to a new direction (golden-angle steps cover every
    direction without repeating) and alternates between two sizes, with every tendon taut
    (w_i >= 0): step responses whose overshoot and ringing show the damping, at two
    amplitudes for the friction."""
    j = int(np.floor(max(float(tau_s), 0.0) / hold_s))
    a = amplitude_rad * (1.0 if j % 2 == 0 else 0.5)
    return a * (1 + np.sin(j * GOLDEN_ANGLE_RAD - np.asarray(phase_rad, float)))


class Interrupted(Exception):
    """SIGINT or SIGTERM arrived: stop like a trip (torque off), but say why."""


class CascadeRun:
    """The cycle and its phases on an open ``Rig`` (module docstring)."""

    def __init__(self, rig, cascade, trajectory, log: CycleLog, *, time_scale: float = 1.0,
                 duration_s: float | None = None, preroll_s: float = 8.0, preroll_tol_m: float = 0.003,
                 progress: bool = True):
        self.rig, self.cascade, self.traj, self.log = rig, cascade, trajectory, log
        cfg = rig.cfg
        self.period_s = cfg.inner.period_s
        self.wall_period_s = cfg.inner.period_s * time_scale
        self.every = cascade.outer_every
        self.duration_s = trajectory.duration_s if duration_s is None else float(duration_s)
        self.preroll_s, self.preroll_tol_m = preroll_s, preroll_tol_m
        self.progress = progress
        self.cycle = 0
        self.overruns = 0
        self.phase = "pretension"
        self._t0_us: int | None = None
        self._last_us: int | None = None
        self._elapsed_us = 0
        self._t_prev: float | None = None
        self._tip_seqs = None
        self.stop_requested: str | None = None  # set by the signal handler, acted on each cycle
        self._deadline: float | None = None
        self._ticks = np.zeros(cascade.n, dtype=int)
        self._tip = np.full(3, np.nan)
        self._tip_valid = False  # a new valid frame this outer cycle (the log's tip_valid, the verdict's samples)
        self._last_reading = None  # the newest valid frame, which a law that predicts the tip acts on
        self._tip_usable = False  # that frame is at most max_tip_age_s old
        self._act_on_latest = bool(cascade.mtj.params.predict_tip)
        self._reproj = float("nan")
        self._ref = np.full(3, np.nan)
        self._goal = np.zeros(cascade.n, dtype=int)
        self.pretension_ticks: np.ndarray | None = None
        self._last_sample = None
        self._missing = np.zeros(cascade.n, dtype=int)
        self.max_tip_age_s = 0.25 * time_scale
        self.time_scale = float(time_scale)
        self._tip_age = float("nan")
        self._tip_reason = ""
        self.preroll: dict = {}  # {"preroll_s", "preroll_converged"} once the pre-roll has ended

    # --- time ----------------------------------------------------------------------------
    MAX_CLOCK_STEP_S = 1.0  # board time between two reads beyond this: a reset or a bad reply

    def board_time_s(self, sample) -> float:
        """Seconds since the run's first sample, from the board's 32-bit microsecond clock:
        each step is the modular difference to the last, so that the wrap after 71.6 minutes
        is no jump; a step backwards or of more than a second trips (a board reset, or a
        reply that is not the board's latest)."""
        us = int(sample.timestamp_us)
        if self._t0_us is None:
            self._t0_us, self._last_us, self._elapsed_us = us, us, 0
            return 0.0
        step = (us - self._last_us) % (1 << 32)
        if step > self.MAX_CLOCK_STEP_S * 1e6:
            signed = (us - self._last_us + (1 << 31)) % (1 << 32) - (1 << 31)
            raise self.cascade.safety.trip(self._elapsed_us * 1e-6,
                                           f"the board's clock jumped by {signed * 1e-6:+.3f} s")
        self._last_us = us
        self._elapsed_us += step
        return self._elapsed_us * 1e-6

    @property
    def elapsed_s(self) -> float:
        """Robot time since the first sample [s] (the board's clock, unwrapped)."""
        return self._elapsed_us * 1e-6

    def wait(self) -> bool:
        """Sleep until the next cycle's start; True if this cycle started late (overrun)."""
        now = time.monotonic()
        if self._deadline is None:
            self._deadline = now
        self._deadline += self.wall_period_s
        late = now - self._deadline
        if late > self.wall_period_s:  # more than a whole period behind: do not try to catch up
            self.overruns += 1
            self._deadline = now
            return True
        if late < 0:
            time.sleep(-late)
        return False

    # --- one cycle ---------------------------------------------------------------------------
    def read_servos(self) -> np.ndarray:
        """Present positions; a servo that failed twice keeps its last position, and one that
        failed on more than ``serial_error_threshold`` outer cycles in a row trips."""
        pos, missing = self.rig.read_servos(self._ticks, with_missing=True)
        self._missing = np.where(missing, self._missing + 1, 0)
        worst = int(np.argmax(self._missing))
        if self._missing[worst] > self.rig.cfg.safety.serial_error_threshold:
            raise self.cascade.safety.trip(self._elapsed_us * 1e-6, f"servo {self.rig.cfg.servos.ids[worst]} gave "
                                           f"no position on {self._missing[worst]} reads in a row")
        return pos

    def cycle_once(self, outer, goals=None) -> tuple[float, object]:
        """read -> check -> (outer) -> inner -> write -> log. ``outer(t, sample)`` is called on
        outer cycles and returns the reference (3,) or None (hold); ``goals(t)``, if given,
        sets the servo goals instead of the tension loop (the harmonic validation input)."""
        overrun = self.wait()
        if self.stop_requested:
            raise Interrupted(self.stop_requested)
        sample = self.rig.read_board()
        safety = self.cascade.safety
        if sample is None:  # failed twice: the last sample again (its sequence counts as stalled)
            if self._last_sample is None:
                raise safety.trip(0.0, "no load-cell sample at the start")
            sample = self._last_sample
            safety.flags.add("board_read_failed")
        self._last_sample = sample
        t = self.board_time_s(sample)
        safety.check_loadcells(sample, t)
        T = np.asarray(sample.tensions_n, dtype=float)
        if self.cycle % self.every == 0:
            self._ticks = self.read_servos()
            reading = self.rig.latest_tip()
            now = time.monotonic()
            fresh = (reading is not None and reading.seqs != self._tip_seqs
                     and now - reading.t_s <= self.max_tip_age_s)
            self._tip_valid = bool(fresh and reading.valid)
            self._tip_seqs = reading.seqs if reading is not None else None
            self._tip_reason = ("no camera reading yet" if reading is None else reading.reason or
                                "no new camera frames" if not fresh else "")
            if self._tip_valid:
                self._last_reading = reading
            # An MTJ faster than the cameras (its period shorter than a frame's) acts every period
            # on the newest valid frame with its age, which a law that predicts the tip accounts
            # for (MTJParams.predict_tip); any other law acts on new frames only, as before.
            last = self._last_reading if self._act_on_latest else (reading if self._tip_valid else None)
            self._tip_usable = last is not None and now - last.t_s <= self.max_tip_age_s
            if self._tip_usable and not self._tip_valid:
                self._tip_reason = ""
            self._tip = last.tip_m if self._tip_usable else np.full(3, np.nan)
            self._reproj = float(np.nanmax(last.reprojection_px)) if self._tip_usable else float("nan")
            self._tip_age = (now - last.t_s) / self.time_scale if self._tip_usable else float("nan")
            ref = outer(t, T)
            if ref is not None:
                self._ref = ref
        dt = None if self._t_prev is None else t - self._t_prev
        self._t_prev = t
        self._goal = self.cascade.inner(T, dt, t) if goals is None else goals(t)
        self.rig.write_goals(self._goal)
        g = self.cascade.gains.as_vector() if self.cascade.gains is not None else np.full(9, np.nan)
        L = self.cascade.tendon_lengths(self._ticks, T)
        flags = sorted(safety.flags | ({"overrun"} if overrun else set()))
        new = self._tip_valid  # the log's tip: the new frame of this cycle, none between frames
        row = {"wall_s": time.monotonic(), "t_s": t, "phase": self.phase, "cycle": self.cycle,
               "tip_valid": int(new), "reprojection_px": self._reproj if new else float("nan"),
               "tip_age_s": self._tip_age if new else float("nan"),
               "sequence": int(sample.sequence), "overrun": int(overrun), "flags": "|".join(flags)}
        n = self.cascade.n
        row |= {**named("ref", self._ref[:3]), **named("tip", self._tip[:3] if new else np.full(3, np.nan)),
                **named("gains", g[:9]),
                **named("desired", self.cascade.desired_n[:n]), **named("tensions", T[:n]),
                **named("goals", self._goal[:n], int), **named("positions", self._ticks[:n], int),
                **named("lengths", L[:n])}
        self.log.write(**row)
        safety.flags.clear()
        self.cycle += 1
        return t, sample

    def _outer_mtj(self, reference_at):
        def outer(t, T):
            ref, vel = reference_at(t)
            self.cascade.safety.check_tip(self._tip_usable, "" if self._tip_usable else self._tip_reason, t)
            if self._tip_usable:
                self.cascade.outer(t, self._tip, self._ticks, T, ref, vel, tip_age_s=self._tip_age)
            return ref
        return outer

    # --- phases ------------------------------------------------------------------------------
    def run_harmonic(self, amplitude_m: float, period_s: float, cycles: float) -> dict:
        """Paper section 5.3's input: after the pretension, every servo winds a harmonic of
        ``amplitude_m`` of tendon with a 120-degree phase shift between the three tendons of
        a segment (a bend that turns about the backbone), around a bias of the same amplitude
        so that every tendon stays taut; the tension loop is off, the cameras and the servo
        angles are logged (phase 'harmonic') for ``tdcr-twin validate-kinematics``."""

        def windings(tau, amp, phase):
            ramp = min(1.0, tau / period_s)  # the bias comes in over the first period
            return amp * (ramp + ramp * np.sin(2 * np.pi * tau / period_s - phase))

        self._drive("harmonic", amplitude_m, (cycles + 1) * period_s, windings)
        return {"harmonic": [amplitude_m, period_s, cycles]}

    def run_steps(self, amplitude_m: float, hold_s: float, count: int) -> dict:
        """Identification input: ``count`` steps of the bend, each held ``hold_s``
        (``step_windings``, amplitude ``amplitude_m`` of tendon), the tension loop off, logged
        as phase 'steps' for ``tdcr-twin identify``. After a harmonic run (``run_harmonic``)
        it starts from there without a second pretension."""
        self._drive("steps", amplitude_m, count * hold_s,
                    lambda tau, amp, phase: step_windings(tau, amp, hold_s, phase))
        return {"steps": [amplitude_m, hold_s, count]}

    def _drive(self, phase_name: str, amplitude_m: float, duration_s: float, windings) -> None:
        """Servo goals = pretension + ``windings(tau, amp [rad], phase (n,) [rad])`` for
        ``duration_s`` (the tension loop off), pretensioning first if that has not been done;
        ``phase``: 0, 120, 240 degrees for the tendons of each segment."""
        if self.pretension_ticks is None:
            self.pretension()
        s = self.rig.cfg.servos
        k = np.concatenate([np.arange(len(seg.tendon_angles_deg)) for seg in self.cascade.robot.segments])
        phase = 2 * np.pi * k / 3
        base = s.winding_rad(self.pretension_ticks)
        amp = amplitude_m / s.pulley_radius_m
        self.phase = phase_name
        t0 = t = self._t_last
        while t - t0 < duration_s:
            t, _ = self.cycle_once(lambda t, T: None, lambda t: s.ticks(base + windings(t - t0, amp, phase)))
        self._t_last = t

    def pretension(self) -> None:
        """Torque on at the present positions, then every tendon to the minimum pretension."""
        rig, casc, lim = self.rig, self.cascade, self.rig.cfg.safety
        ticks = rig.read_servos()
        rig.write_goals(ticks)  # hold where they are, then power: no jump
        rig.torque(True)
        casc.reset(ticks)
        self._ticks = ticks
        self.phase = "pretension"
        target = np.full(casc.n, lim.min_pretension_n)
        t = 0.0
        t_start = None

        def hold(t, T):
            casc.hold(t, target)
            return None  # no reference yet

        # done when each tendon's error, averaged over the last 20 cycles, is within the tension
        # loop's resolution (a position servo dithers by a tick)
        tol = tension_tolerance_n(self.rig.cfg)
        recent: list[np.ndarray] = []
        while not (len(recent) == 20 and np.all(np.mean(recent, axis=0) < tol)):
            t, sample = self.cycle_once(hold)
            t_start = t if t_start is None else t_start
            err = np.abs(np.asarray(sample.tensions_n) - target)
            recent = (recent + [err])[-20:]
            if t - t_start > lim.pretension_timeout_s:
                worst = int(np.argmax(err))
                raise casc.safety.trip(t, f"pretension not reached in {lim.pretension_timeout_s:g} s "
                                          f"(tendon {worst + 1} off by {err[worst]:.2f} N)")
        self.pretension_ticks = self._ticks.copy()
        self._t_last = t

    def run(self) -> dict:
        self.pretension()  # 1.
        t = self._t_last
        # 2. pre-roll at the path's start
        self.phase = "preroll"
        start = self.traj.sample([0.0])[0][0]
        t_pre0, near_since, converged = t, None, False
        hold = self._outer_mtj(lambda t: (start, np.zeros(3)))
        while t - t_pre0 < self.preroll_s:
            t, _ = self.cycle_once(hold)
            if not self._tip_valid:  # judged on new frames; a cycle between two keeps the count
                continue
            if np.linalg.norm(self._tip - start) < self.preroll_tol_m:
                near_since = t if near_since is None else near_since
                if t - near_since > 0.5:
                    converged = True
                    break
            else:
                near_since = None
        preroll_s = t - t_pre0
        self.preroll = {"preroll_s": preroll_s, "preroll_converged": converged}  # known to a run that trips later
        # 3. track
        self.phase = "track"
        t_track0 = t

        def reference_at(t):
            p, v = self.traj.sample([min(t - t_track0, self.duration_s)])
            return p[0], v[0]

        track = self._outer_mtj(reference_at)
        n_report = 0
        while t - t_track0 < self.duration_s:
            t, _ = self.cycle_once(track)
            if self.progress and (t - t_track0) >= n_report * self.duration_s / 10:
                print(f"\r  {self.traj.name}: {100 * (t - t_track0) / self.duration_s:5.1f} %", end="",
                      file=sys.stderr, flush=True)
                n_report += 1
        if self.progress:
            print(file=sys.stderr)
        return {"preroll_s": preroll_s, "preroll_converged": converged, "cycles": self.cycle, "overruns": self.overruns,
                "pretension_ticks": self.pretension_ticks.tolist()}


def load_trajectory(name: str):
    from tdcr_twin.tasks.trajectories import load as load_trajectory

    return load_trajectory(name)


def _harmonic(text: str) -> tuple[float, float, float]:
    try:
        amp_mm, period, cycles = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected AMP_MM,PERIOD_S,CYCLES, got {text!r}") from None
    if not (0 < amp_mm <= 20 and period > 0 and cycles > 0):
        raise argparse.ArgumentTypeError(f"need 0 < AMP_MM <= 20, PERIOD_S > 0, CYCLES > 0, got {text!r}")
    return amp_mm * 1e-3, period, cycles


def _steps(text: str) -> tuple[float, float, int]:
    try:
        amp_mm, hold, count = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected AMP_MM,HOLD_S,COUNT, got {text!r}") from None
    if not (0 < amp_mm <= 20 and hold > 0 and count >= 1 and count == int(count)):
        raise argparse.ArgumentTypeError(f"need 0 < AMP_MM <= 20, HOLD_S > 0, COUNT a whole number >= 1, got {text!r}")
    return amp_mm * 1e-3, hold, int(count)


def _positive(text: str) -> float:
    """A finite number > 0 (--duration, --preroll-s, --time-scale), refused through argparse
    (exit status 2, the flag named) before anything is opened."""
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not (v > 0 and np.isfinite(v)):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return v


def _fraction(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not 0 <= v <= 1:
        raise argparse.ArgumentTypeError(f"expected a fraction from 0 to 1, got {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m hardware.run", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=__doc__[__doc__.index("Exit status"):])
    p.add_argument("--port", help="serial device of the main board (/dev/ttyUSB0); or --emulator")
    p.add_argument("--emulator", metavar="DIR",
                   help="run against the emulator that writes DIR/emulator.json (python -m hardware.emulator "
                        "--out DIR, default runs/emulator): its port, cameras, camera models and time scale")
    p.add_argument("--cameras", help="two camera sources A,B (index, /dev/videoN or URL): xz view first")
    p.add_argument("--camera-models", help="their calibration files A.json,B.json (python -m hardware.calibrate)")
    p.add_argument("--trajectory", default="eq17", help="eq17, eq15 or FILE.csv (t,x,y,z)")
    p.add_argument("--controller", default="drl", choices=["drl", "fuzzy", "fixed", "online-jacobian"],
                   help="drl, fuzzy, fixed: the MTJ laws' gain tuners; online-jacobian: the model-less peer "
                        "(tdcr_twin/control/online_jacobian.py), its Jacobian estimated on the rig from the tip")
    p.add_argument("--law", choices=["compliance", "paper"],
                   help="MTJ law (default: compliance for fixed and fuzzy, with the twin's tuned baselines; for "
                        "drl the law its actor file names); see tdcr-twin track --help")
    p.add_argument("--policy", help="DRL actor file (default: the one shipped for the rig's robot)")
    p.add_argument("--rig", default=str(DEFAULT_RIG), help="rig file (default configs/rig.toml)")
    p.add_argument("--loadcell-calibration", help="per-cell calibration file (python -m hardware.calibrate loadcells)")
    p.add_argument("--duration", type=_positive, metavar="SECONDS",
                   help="track only the first SECONDS of the path (> 0)")
    p.add_argument("--preroll-s", type=_positive, default=8.0, help="longest hold at the path's start [s] (> 0)")
    p.add_argument("--time-scale", type=_positive,
                   help="wall seconds per robot second, > 0 (default 1, or with --emulator the emulator's)")
    p.add_argument("--out", default="runs/hardware", help="output folder (log.csv, plots, results)")
    p.add_argument("--harmonic", type=_harmonic, metavar="AMP_MM,PERIOD_S,CYCLES",
                   help="instead of tracking: harmonic servo inputs for tdcr-twin validate-kinematics (e.g. 5,6,2)")
    p.add_argument("--steps", type=_steps, metavar="AMP_MM,HOLD_S,COUNT",
                   help="instead of tracking (after --harmonic if given): steps of the bend for tdcr-twin identify "
                        "(e.g. 4,0.8,20)")
    p.add_argument("--max-late-fraction", type=_fraction, default=MAX_LATE_FRACTION, metavar="F",
                   help=f"exit status 4 when more than this fraction of the measured cycles started late "
                        f"(default {MAX_LATE_FRACTION:g})")
    p.add_argument("--estop", action="store_true", help="only turn the torque off on every servo and exit")
    p.add_argument("--no-progress", action="store_true")
    return p


def estop(cfg: RigConfig, port: str) -> int:
    from .bus.servos import ServoBus

    bus = ServoBus(port, baud=cfg.baud, servo_ids=cfg.servos.ids)
    bus.open()
    try:
        verified = bus.torque_off_all(raise_on_failure=False)
    finally:
        bus.close()
    unconfirmed = [i for i, ok in verified.items() if not ok]
    if unconfirmed:
        print(f"torque off sent to every servo; servo(s) {unconfirmed} did not confirm it: cut their power")
        return 1
    print("torque off on every servo (each one read back)")
    return 0


class BadInput(Exception):
    """Arguments or a rig file that cannot make a run: reported as ``error: ...``, exit status 2."""


@dataclass
class RunSetup:
    """What one run is made of (``build_run``): the rig file, the robot and the path, the
    controller's law, the cascade, the output folder and its log, the rig (not yet open) and
    the cycle that drives it."""

    cfg: RigConfig
    robot: object
    traj: object
    law: str
    cascade: object
    out: Path
    log: CycleLog
    rig: object
    runner: CascadeRun


def main(argv=None) -> int:
    """The run, step by step (module docstring): parse the command line, load the rig file
    (``--estop``: torque off and exit), check the arguments, build the run, drive the rig with
    the torque off whatever ends it, then check the log and write the outputs."""
    args = build_parser().parse_args(argv)
    try:
        connect(args)
        cfg = load_rig(args.rig)
        if args.estop:
            return estop(cfg, args.port)
        check_arguments(args)
        run = build_run(args, cfg)
    except BadInput as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    status, code, info = drive(run, args)
    return report(run, args, status, code, info)


def load_rig(path) -> RigConfig:
    """The rig file (BadInput if it is missing or wrong)."""
    try:
        return RigConfig.load(path)
    except ValueError as exc:
        raise BadInput(exc) from None


def connect(args) -> None:
    """Where the run's devices are: ``--port`` (and ``--cameras``, ``--camera-models``,
    ``--time-scale``, default 1) as given, or ``--emulator DIR``: those four from the
    DIR/emulator.json of a running ``python -m hardware.emulator``. Sets them on ``args``;
    BadInput for neither or both, a missing or unreadable emulator.json, an emulator that is
    no longer running, or a --time-scale other than the emulator's (the run's clock must be
    the emulator's)."""
    if args.emulator is None:
        if args.port is None:
            raise BadInput("--port DEVICE (the robot's main board) or --emulator DIR (a running emulator) is needed")
        if args.time_scale is None:
            args.time_scale = 1.0
        return
    given = [f for f, v in (("--port", args.port), ("--cameras", args.cameras),
                            ("--camera-models", args.camera_models)) if v is not None]
    if given:
        raise BadInput(f"--emulator gives the port, the cameras and their models: leave out {', '.join(given)}")
    path = Path(args.emulator) / "emulator.json"
    start = f"start it in another terminal: python -m hardware.emulator --out {args.emulator}"
    try:
        info = json.loads(path.read_text())
        port, scale = str(info["port"]), float(info["time_scale"])
    except FileNotFoundError:
        raise BadInput(f"no emulator is running in {args.emulator} ({path} does not exist): {start}") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise BadInput(f"{path} cannot be read ({exc}): {start}") from None
    pid = info.get("pid")
    if info.get("running") is False or not Path(port).exists() or (isinstance(pid, int) and not _alive(pid)):
        raise BadInput(f"the emulator that wrote {path} is no longer running (its port {port} is gone): {start}")
    if args.time_scale is not None and args.time_scale != scale:
        raise BadInput(f"--time-scale {args.time_scale:g} differs from the emulator's {scale:g} ({path}): "
                       "leave it out, or start the emulator with --time-scale")
    args.port, args.time_scale = port, scale
    if "cameras" in info:
        args.cameras, args.camera_models = ",".join(info["cameras"]), ",".join(info["camera_models"])


def _alive(pid: int) -> bool:
    """True while process ``pid`` exists (signal 0 tests without sending)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, under another user
        return True
    return True


def check_arguments(args) -> None:
    """The arguments a run needs beyond what the parser checks (the numbers' ranges: the
    parser, ``_positive``, ``_fraction``, ``_harmonic``, ``_steps``)."""
    if not args.cameras or not args.camera_models:
        raise BadInput("--cameras A,B and --camera-models A.json,B.json are needed (two cameras)")


def excites(args) -> bool:
    """True for a run of excitation inputs (--harmonic, --steps) instead of tracking."""
    return args.harmonic is not None or args.steps is not None


def build_run(args, cfg: RigConfig) -> RunSetup:
    """The robot, the path, the controller (BadInput if it cannot be made), the cascade, the
    output folder with its log, the rig (closed) and the cycle."""
    from tdcr_twin.control.baselines import make_controller
    from tdcr_twin.robot import load

    from .cascade import Cascade
    from .rig import Rig

    robot = load(cfg.robot)
    traj = load_trajectory(args.trajectory)
    try:  # a real arm runs the gains tuned on the twin, the plant it was identified as
        tuner, params = make_controller(args.controller, robot.name, "twin", law=args.law, policy=args.policy,
                                        limit_n=cfg.safety.soft_limit_n,
                                        floor_n=cfg.safety.min_pretension_n + FLOOR_MARGIN_N)
        cascade = Cascade(robot, cfg, tuner, params)  # at the controller's own period
    except (ValueError, OSError) as exc:
        raise BadInput(exc) from None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    log = CycleLog(out / "log.csv")
    rig = Rig(cfg, port=args.port, cameras=args.cameras.split(","), camera_models=args.camera_models.split(","),
              calibration=args.loadcell_calibration, time_scale=args.time_scale)
    runner = CascadeRun(rig, cascade, traj, log, time_scale=args.time_scale, duration_s=args.duration,
                        preroll_s=args.preroll_s, progress=not args.no_progress)
    return RunSetup(cfg=cfg, robot=robot, traj=traj, law=params.law, cascade=cascade, out=out, log=log, rig=rig,
                    runner=runner)


def drive(run: RunSetup, args) -> tuple[str, int, dict]:
    """Open the rig and run the phases (``run_phases``), SIGINT and SIGTERM stopping the cycle
    at its next start. Whatever ends it (the end, a trip, a signal, any exception): torque
    off, port, cameras and log closed (``shut_down``). Returns (status, exit status, what the
    phases reported, as far as they got)."""
    from .bus.servos import BusError
    from .rig import RigError

    previous = stop_on_signals(run.runner)
    status, code, info = "done", EXIT_DONE, {}
    try:
        run_phases(run, args, info)
    except Trip as exc:
        status, code = f"tripped: {exc.reason}", EXIT_TRIPPED
    except (BusError, RigError) as exc:  # the serial watchdog and a rig not as described: trips too
        run.cascade.safety.trip(run.runner.elapsed_s, str(exc))
        status, code = f"tripped: {exc}", EXIT_TRIPPED
    except Interrupted as exc:
        status, code = f"interrupted ({exc})", EXIT_INTERRUPTED
    except Exception as exc:  # noqa: BLE001 - any failure ends with the torque off, then is reported
        status, code = f"error: {exc!r}", EXIT_ERROR
        traceback.print_exc()
    finally:
        shut_down(run, previous)
    return status, code, info


def stop_on_signals(runner: CascadeRun) -> dict:
    """SIGINT and SIGTERM set ``runner.stop_requested``; returns the handlers they had."""

    def on_signal(signum, frame):
        # only a flag: raising inside an SDK transaction would leave the port busy and the
        # torque-off broadcast refused; the cycle acts on it at its next start
        runner.stop_requested = f"signal {signal.Signals(signum).name}"

    return {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}


def run_phases(run: RunSetup, args, info: dict) -> None:
    """The rig opened and a valid camera tip at the start, then the track, or the harmonic
    and/or step inputs; each phase's report is added to ``info`` as it ends."""
    run.rig.open()
    first = run.rig.wait_for_tip(5.0 * args.time_scale)
    if first is None or not first.valid:
        raise run.cascade.safety.trip(0.0, "no valid camera tip at the start "
                                           f"({first.reason if first is not None else 'no frames'})")
    if not excites(args):
        info.update(run.runner.run())
    if args.harmonic is not None:
        info.update(run.runner.run_harmonic(*args.harmonic))
    if args.steps is not None:
        info.update(run.runner.run_steps(*args.steps))


def shut_down(run: RunSetup, previous: dict) -> None:
    """Torque off and the rig closed (``Rig.close``), the log flushed and closed, with both
    signals ignored meanwhile (a second Ctrl-C must not cut the shutdown short), then their
    ``previous`` handlers back."""
    for s in previous:
        signal.signal(s, signal.SIG_IGN)
    run.rig.close()
    run.log.close()
    for s, h in previous.items():
        signal.signal(s, h)


def report(run: RunSetup, args, status: str, code: int, info: dict) -> int:
    """After the run: the commands that analyse an excitation log, the verdict on its log
    (``judge``: the checks, the tracking results, exit status 4 when a run that reached its
    end has problems), the tracking outputs (plots, results.md), summary.json and the status
    line on stderr. Returns the exit status."""
    runner, out = run.runner, run.out
    info = {"cycles": runner.cycle, "overruns": runner.overruns, **runner.preroll, **info}
    trips = [{"t_s": t, "reason": r} for t, r in run.cascade.safety.trips]
    summary = {"status": status, "problems": [], "torque_off_confirmed": run.rig.torque_off_ok,
               "controller": args.controller, "law": run.law, "trajectory": run.traj.name, "robot": run.robot.name,
               "trips": trips, **info}
    print_analysis_commands(run, args)
    try:
        cycles = load_log(out / "log.csv")
    except ValueError as exc:
        cycles = None
        print(f"the log cannot be checked: {exc}", file=sys.stderr)
    verdict = judge(cycles, run.cfg, tracking=not excites(args), info=info, status=status, code=code,
                    preroll_tol_m=runner.preroll_tol_m, max_late_fraction=args.max_late_fraction)
    if verdict.checks is not None:
        summary["checks"] = verdict.checks
    if verdict.result is not None:
        summary["metrics"] = verdict.result.metrics
        write_tracking_results(verdict, out, title=f"{args.controller} on the rig ({run.traj.name})")
    summary["problems"] = list(verdict.problems)
    summary["status"] = status = verdict.status
    if verdict.code != EXIT_PROBLEMS and runner.overruns and "late_cycles" not in verdict.problems:
        print(f"note: {runner.overruns} of {runner.cycle} cycles overran their period (see the log's flags)",
              file=sys.stderr)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    print(f"run {status}; torque off {'confirmed' if run.rig.torque_off_ok else 'NOT confirmed'}", file=sys.stderr)
    return verdict.code


@dataclass
class RunVerdict:
    """A run's outcome once its log is checked (``judge``): the status and the exit status
    (module docstring), the problems ({name: message}: summary.json's ``problems``, the list
    of results.md), the checks' numbers (None without a logged cycle) and, for a tracking run,
    the track phase's ``TrackingResult`` (None without a track cycle with a valid camera tip)."""

    status: str
    code: int
    problems: dict
    checks: dict | None = None
    result: object = None


def judge(cycles: dict | None, cfg: RigConfig, *, tracking: bool, info: dict, status: str, code: int,
          preroll_tol_m: float = 0.003, max_late_fraction: float = MAX_LATE_FRACTION) -> RunVerdict:
    """The verdict on a run that ended with ``status`` and exit status ``code``: the checks of
    its log (``cycles``, ``load_log``; None: a log that cannot be read) by ``run_problems``,
    the pre-roll's outcome from ``info`` ("preroll_s", "preroll_converged"); for a tracking
    run the track phase's result (``tracking_result``), whose problems (``tdcr-twin track``'s
    verdict: diverged, inaccurate, saturated, preroll_timed_out) are added where the log's checks have not
    named them. A run that reached its end (``code`` 0) with problems is "done with problems:
    ..." with exit status 4."""
    problems, checks, res = {}, None, None
    if cycles is not None and len(cycles["t_s"]):
        problems, checks = run_problems(cycles, cfg, tracking=tracking, preroll_converged=info.get("preroll_converged"),
                                        preroll_s=info.get("preroll_s"), preroll_tol_m=preroll_tol_m,
                                        max_late_fraction=max_late_fraction)
    if tracking and cycles is not None:
        try:
            res = tracking_result(cycles, floor_n=cfg.safety.min_pretension_n, limit_n=cfg.safety.soft_limit_n,
                                  preroll_converged=bool(info.get("preroll_converged")))
        except ValueError as exc:
            print(f"no tracking results: {exc}", file=sys.stderr)
        else:
            for key, message in res.metrics.get("problems", {}).items():
                problems.setdefault(key, message)
    if code == EXIT_DONE and problems:
        status, code = "done with problems: " + "; ".join(problems.values()), EXIT_PROBLEMS
    return RunVerdict(status, code, problems, checks, res)


def results_verdict(status: str, code: int) -> str:
    """results.md's verdict sentence for a run that ended with ``status`` and exit status
    ``code``: what ``python -m hardware.run``'s exit status says (module docstring); the
    run's problems follow it as a list."""
    tool = "`python -m hardware.run`"
    if code == EXIT_DONE:
        return f"tracked ({tool} exits with status {EXIT_DONE})"
    if code == EXIT_PROBLEMS:
        return (f"**done with problems** ({tool} exits with status {EXIT_PROBLEMS}: the run reached its end, "
                "but its log is not to be trusted)")
    return f"**{status}** ({tool} exits with status {code})"


def print_analysis_commands(run: RunSetup, args) -> None:
    """For a log of excitation inputs: the tdcr-twin command that analyses it, on stderr."""
    out = run.out
    tool = Path(sys.executable).with_name("tdcr-twin")  # the project environment's command
    if args.harmonic is not None:
        print(f"harmonic inputs logged to {out / 'log.csv'}: {tool} validate-kinematics --log "
              f"{out / 'log.csv'} --robot {run.robot.name} --out {out}", file=sys.stderr)
    if args.steps is not None:
        print(f"step inputs logged to {out / 'log.csv'}: {tool} identify --log {out / 'log.csv'} "
              f"--robot {run.robot.name} --out {out / 'identify'}", file=sys.stderr)


def write_tracking_results(verdict: RunVerdict, out: Path, *, title: str) -> None:
    """The track phase's plots and RMSE table (paper Figure 13) in ``out``, results.md with
    the run's verdict (``results_verdict``) and every one of its problems, printed."""
    from tdcr_twin.tasks.evaluation import write_outputs

    write_outputs(verdict.result, out, title=title, problems=verdict.problems,
                  verdict=results_verdict(verdict.status, verdict.code))
    print((out / "results.md").read_text())


if __name__ == "__main__":
    sys.exit(main())
