"""Modified Transpose Jacobian (MTJ) control, paper eqs. 6-11.

Task-space control input (the bracket of eq. 7), with diagonal gains (eq. 8)::

    F(t) = K_P e + K_I int e dt + K_D edot + h(t)                     (7)
    h(t) = K F(t - dt),   K = diag(k_x, k_y, k_z)                      (9, 10)
    k_i = exp(-(|e_i| / e_max,i + |edot_i| / edot_max,i))              (11)

with e = X_d - X. The tendon tensions follow from the transpose of the tendon-length
Jacobian J = dX/dL (eq. 1), evaluated at the measured tendon lengths. A tension pulls its
tendon shorter, so with J taken on lengths the force mapping of eq. 6 reads::

    T = -J^T F                                                           (6)

(the paper's T = J^T F in terms of tendon displacement, -L). The raw tensions then go
through the tendon-slack handling (``slack.SlackHandler``). ``use_h=False`` gives the plain
transpose-Jacobian law. edot is the reference velocity minus the tip velocity, the tip
velocity from a first-order-filtered difference of measured positions. The integral is not
advanced while any tension is at the working limit (anti-windup).

``law="compliance"``: the same family (transpose Jacobian, P, I and D terms on the tip
error, the same slack handling), with two changes that make one set of gains hold over the
whole workspace (the evidence is in ``docs/workspace_control.md``):

1. **gains normalized by the local compliance** Lambda (``compliance.TaskCompliance``: tip
   displacement per task-space force, which varies by orders of magnitude over the
   workspace, so fixed gains are too weak in one place and unstable in another)::

       T_P = -J^T (K_P e + K_D edot + h) / lambda_max(Lambda)
       T_I <- T_I - J^T N (K_I e) dt,   N = Lambda_reg^-1    (regularized, ``compliance_floor``)

   K_P and K_D are then fractions of the error (dimensionless, [s]) rather than forces, and
   K_I a rate [1/s]: on a quasi-static arm the integral closes ``K_I dt`` of the error per
   period in every direction, the stiff ones included;
2. **the integral kept in tendon space** (T_I above): the paper integrates the task-space
   error and maps the sum through the *present* J^T, so force accumulated where J pointed
   one way is applied where it points another (on the straight arm the z row of J is zero:
   a z integral grows without effect, then acts all at once once the arm bends). T_I holds
   the tensions themselves; each segment's common mode is taken out (the lowest tendon of
   a segment at zero), which the slack handling adds back as needed. Anti-windup per tendon:
   a tendon at the working limit may only unwind (holding the whole integral, as the paper's
   law does, can lock the arm at the limit: the integral that caused the saturation is then
   never undone), and while any tendon is at the limit the whole integral leaks with the time
   constant ``saturation_leak_s`` (1 s): a reference out of reach (a straight move across the
   workspace's interior, say) drives every tendon to the limit in a shape from which the
   integral alone would not come back; the leak lets the arm relax and pick the reference
   up again once it is back in reach.
   The integral also leaks, with the time constant ``null_leak_s`` (0.3 s in the compliance
   baselines), its part in the null space of the tension-to-tip map (``compliance.
   TaskCompliance.null_space_part``): with two segments there are four bending angles for
   three tip coordinates, so some tension sets bend the segments against each other without
   moving the tip. Increments -J^T N K_I e dt added where J pointed one way lie partly in that
   null space once the arm has turned (a loop around the axis turns J by 360 degrees), where
   nothing in the error undoes them: the co-contraction grows turn by turn until a tendon is
   at the limit (``bench/studies/law_ablation.py`` on 36 draws of the workspace benchmark's path
   recipe per arm: without the leak median peak tensions of 64-87 N, up to 147 N, and 7 of
   36 paths not tracked on ``default``; with it 34-52 N, up to 111 N, every path tracked;
   ``docs/workspace_control.md`` section 6). A tendon at the limit is not wound up by the
   leak either (the per-tendon anti-windup applies to it too).

3. **a reference governor** (``error_limit_m``, 30 mm in the compliance baselines): once a
   tension reaches the working limit while the error is longer than that, the law acts on
   the error clipped to that length and ignores the reference velocity, i.e. it chases a
   point at most 30 mm ahead of the tip on the line to the reference, until the error is
   back within 30 mm. Without it, once the error is large (a reference out of reach for a
   while, a move from one deep bend to another that swings the arm through a flip of its
   configuration) the proportional term alone, J^T K_P e / lambda_max with e of 0.1-0.4 m,
   holds the tensions at the limit and the arm stays there, ending 330-460 mm off (the
   misses of ``docs/workspace_control.md`` section 5); with it the arm walks to the target
   through shapes near equilibrium. It is engaged by saturation, not by the error's size
   alone: a fast move (0.4 m/s) can lag by more than 30 mm without saturating, and a clip
   there would limit the tip's speed to about K_I x 30 mm/s (measured: 5 -> 40 mm RMSE on
   such a validation path). Within reach of the reference the law is unchanged. While it
   is engaged, ``last["error_m"]`` and ``last["error_rate_m_s"]`` are the clipped error and
   -v the law acted on, ``last["governing"]`` True; a gain tuner is still shown the plain
   error by its caller.

``law="paper"`` (the default) is eqs. 6-11 as written, for the paper's tables;
``error_limit_m`` is off there unless set.

**Tip prediction** (``predict_tip``, either law): a camera's tip is ``tip_age_s`` old when it
arrives (exposure to triangulation: 30-100 ms for USB cameras, one to two control periods),
while the tendon lengths (servos) are current. A loop tuned on a tip of the same period has
no phase left for that age (eq. 15 on ``default``: 6.4 mm without delay, 173 mm with 50 ms).
With ``predict_tip`` the law acts on the tip predicted to now, a Smith predictor whose model
is the constant-curvature kinematics of the measured lengths::

    X_hat(t) = X_cam(t - a) + FK(L(t)) - FK(L(t - a))

``a`` the frame's age (``step``'s ``tip_age_s``), FK(L(t - a)) interpolated in the lengths the
controller was given over the last ``tip_history_s``. The model's error cancels in the
difference but for the motion over ``a``, and the camera still corrects every offset, so
the loop is the undelayed one as far as the kinematics holds (measured: 6.3, 5.9 and 5.4 mm
with 50, 100 and 150 ms on ``default`` eq. 15; 0.35, 0.06, 0.44 mm on ``long`` eq. 17, nominal
twins). It needs the true age: compensating 50 ms of a 100 ms delay gave 52 mm, 100 ms of
50 ms 68 mm; a frame's timestamp gives it (``hardware.run`` measures each frame's age).

``tip_offset_age_s`` makes the camera's part of the prediction, ``X_cam - FK(L(t - a))``, at
least that old even when the frame is fresh: the loop then sees the tip's fast motion through
the lengths (the servos, at the tendons the tensions act on) and the camera corrects the
kinematics' offset from a moment ago. On twins whose joints are damped less than the nominal
one, the tip's own fast motion (a mode of the chain of disks the lengths do not show) is
what drives the loop into a limit cycle: with 0.1 s, eq. 15 on ``default`` along the twin
with 0.52x damping went from 49.5 to 19.4 mm and with 0.30x from 113 mm (diverged) to 33 mm.

**Lead** (``tip_lead_s`` tau, ``tip_lead_limit_m``; with ``predict_tip``): the predicted tip is
extrapolated along the lengths' last motion, ``X_hat + (FK(L_now) - FK(L_prev)) tau / dt``, cut
to ``tip_lead_limit_m`` (2 mm). A tension held over the period acts on the arm half a period
after the lengths it was computed from, on average; a spring applied that late does positive
work on a vibration (a negative damper of about K tau), and tendon friction then sustains a
limit cycle about a hold whose size grows with the friction (on one twin of the training
ranges, eq. 17's first point on ``long``: 1.5, 3.7, 5.3 and 7.0 mm at 0.25, 0.5, 0.75 and 1x
its friction; with the friction removed in the middle of the cycle it settles). tau = dt / 2
takes about a third off that cycle (the mean distance over 8 such holds 6.0 -> 4.4 mm) and
does not stop it; the limit keeps a jump of the lengths (a slipping tendon) from kicking the
loop (without it the lead took twins with 0.3-0.5x damping and 2-3 N from 10 to 50-60 mm).
Chosen per arm on the validation family (``training/tune_compliance.py --leads``).

**Reference preview** (``reference_preview_s`` p): the law acts on the reference p ahead along
its velocity, ``X_d + p v_d``. The plants are given the reference at the end of the period the
tensions are held over, so a loop of period dt already aims dt ahead; a loop run faster (the
rig's 10 ms inner period rather than the camera's 50 ms) keeps that aim with p = 50 ms - dt.
The tip lags a move by the arm's own delay, which the preview takes off the error of a
smooth path (on ``long``'s training paths at 12.5 ms: 11.2 -> 3.8 mm on one of moves with
p = 37.5 ms; 4.4 mm at 50 ms).

**Tendon damping** (``tendon_damping_n_s_m`` c, ``tendon_damping_highpass_s`` tau): each tension
gets ``c * v_hp``, v_hp the fast part of its tendon's length rate (the filtered rate minus its
low-pass with time constant tau; tau 0: all of it), less the mean over the tendons. A tendon
being paid out is pulled harder and one being taken in less, so the tensions do negative work
on the arm's vibration: a damper at the actuators, where it cannot destabilize the loop as a
damping term on the camera's tip can. The high-pass keeps it off the commanded motion (c on the
whole rate held eq. 15 back to 18 mm with 300 N s/m). Measured on eq. 15, ``default``, 0.52x
damping: 49.5 mm without, 14.5 mm with c = 100 N s/m and tau = 0.1 s (nominal 6.4 -> 4.0 mm).

**Tendon damping adaptation** (``tendon_damping_adaptation_per_s`` rho,
``tendon_damping_vibration_m_s`` s0, ``tendon_damping_max_n_s_m`` c_max): the damping an arm
needs is not the one c was chosen for. Searched per plant (``training/gain_room.py --knobs
gains+tension``), most plants of the validation family wanted about half the installed c and a
twin outside the training ranges with 0.35x damping, 2-3.4 N of tendon friction and a 110 ms
camera four times it (448 N s/m: 24.6 -> 10.0 mm), which costs the others about 30 %. With
rho > 0 the damping adapts to the vibration it sees: s, the RMS over the tendons of the
high-passed rate (less its mean), low-passed with ``TENDON_DAMPING_ADAPTATION_FILTER_S``, moves
c on a log scale, d(ln c)/dt = rho (s / s0 - 1), within [``tendon_damping_n_s_m``, c_max]: a
vibrating arm raises it until the vibration is down to s0, a quiet one lowers it back to the
installed c. c adapts while the reference stands still (a hold: the pre-roll, a stop) and the
error is within ``TENDON_DAMPING_ADAPTATION_ERROR_M`` (the arm is at the hold, not on its way
to a new target: the workspace benchmark's target-to-target moves, read as vibration, raised c
to its ceiling and two of its 48 holds failed), and is frozen along a moving reference, whose
own fast content reads as vibration too: along a training
path with an 8 rad/s ripple s averaged 5.9-8.9 mm/s on every plant, along one of plain moves
1.5-2.4 mm/s and 6.7 mm/s on the vibrating twin above. The compliance law only.

**Friction compensation** (``friction_compensation_n`` f, ``friction_compensation_tau_s`` tau):
each tension gets ``f * sigma``, sigma the sign of the rate at which the law's own command
for that tendon moves (T_P + T_I, before the tendon damping; low-passed with time constant tau;
a rate of exactly zero keeps the last sign). Friction along a tendon's routing takes up to f off what a tendon being wound in
passes on to the arm and adds it to one being paid out, so the arm does not move until the
command has changed by 2f: a dead zone in every tendon, and a dead zone inside a loop with an
integral is a limit cycle (the integral winds through the zone, the tendon breaks free and
overshoots; its size is set by the friction over the arm's stiffness, not by the gains). The
compensation is that dead zone's inverse. Measured on ``long``, eq. 17's first point, 10 ms,
the twin with 1.5 N per tendon and 0.6x damping: without it the error whirls about the hold
at 3.8-4.2 mm (the same with K_P or K_I halved or doubled, 15.6 mm with no integral); with
f = 1 N, tau = 50 ms it settles within 1 mm in 1.9 s, and on the same twin without friction
in 2.3 s as without the compensation. The rate is the command's, not the measured tendon's:
a stuck tendon does not move, so a Coulomb term on its measured velocity is zero exactly
when it is needed (3.8 mm with f = 1 N on the measured rate). The tendon damping is left out
of the rate: on the rig it acts on servo-derived lengths, one 0.29 degree tick in a 10 ms
period a rate step of several newtons, whose sign would turn the compensation into a +-f
dither. The compliance law only.

**Friction adaptation** (``friction_adaptation_n_m_s`` gamma, ``friction_adaptation_error_m``
e0, ``friction_compensation_max_n``): the friction a robot has is not the one f was chosen for,
and f is a trade. Too little leaves the limit cycle (``long`` through the rig's cascade on the
emulator's friction robot, 1.5 N per tendon and 0.6x damping: with f = 0.75 N the tip whirls
about the hold at 3.4 mm, period about 4.4 s; the cascade's tension loop and the servos' tick
add to the dead zone, so that 1-1.5 N settle it); too much turns the sign's flips on a noisy
tip into a +-f dither on tendons with little friction (``long``'s validation family with
f = 1.5 N: 3 of 24 pre-rolls do not settle within 1 mm, the twins with 0.5 mm tip noise and
0.04-0.3 N on some tendons; hysteresis on the sign or a longer filter make it worse with
delay, a relay with hysteresis being a phase lag). With gamma > 0 the compensation's tension
adapts while the reference stands still (a hold: the pre-roll, a stop): f' = gamma (e_bar -
e0), e_bar the error's length low-passed with ``FRICTION_ADAPTATION_FILTER_S``, adapting only
while e_bar < ``FRICTION_ADAPTATION_BAND`` e0 (larger errors are transients, not a friction
cycle), f kept in [0, friction_compensation_max_n] and frozen along a moving reference. A
limit cycle holds the error above e0 and raises f until it stops; a dither or a settled hold
holds it below and lowers f. f starts at ``friction_compensation_n``. Measured (gamma = 0.1 N
per mm per second, e0 = 2 mm): from f = 0.75 N the cascade hold above settles within 3 mm in
4.2-4.4 s, from 1 N in 2.8-3.2 s; ``long``'s validation family 24 of 24 settled as with f fixed at 0.75 N (mean 9.39
against 9.36 mm); from 1 N (``long``'s entry) 24 of 24 too (3 unsettled with 1 N fixed), and
on the emulator's friction robot ``hardware.run`` ends "done" (eq. 17, 2.2-2.7 mm) where
with 0.75 N fixed its pre-roll timed out.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ..pcc.kinematics import Kinematics
from ..robot import Robot
from .compliance import TaskCompliance
from .slack import SlackHandler

__all__ = ["LAWS", "Gains", "MTJParams", "MTJController"]

LAWS = ("paper", "compliance")
FRICTION_ADAPTATION_FILTER_S = 0.5  # e_bar's low-pass [s] (module docstring, "Friction adaptation")
FRICTION_ADAPTATION_BAND = 3.0  # f adapts while e_bar < this times friction_adaptation_error_m
TENDON_DAMPING_ADAPTATION_FILTER_S = 0.5  # s's low-pass [s] (module docstring, "Tendon damping adaptation")
TENDON_DAMPING_ADAPTATION_ERROR_M = 0.01  # c adapts at a hold while the error is within this [m]


def _is_number(value) -> bool:
    """A finite real number (not a bool, a string or None)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) \
        and bool(np.isfinite(value))


def _vec3(name, value, *, positive=False, nonneg=False) -> np.ndarray:
    v = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and not np.all(v > 0):
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if nonneg and not np.all(v >= 0):
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return v


@dataclass(frozen=True)
class Gains:
    """Diagonal MTJ gains per axis (x, y, z): kp [N/m], ki [N/(m s)], kd [N s/m] (eq. 8)."""

    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray

    def __post_init__(self):
        for name in ("kp", "ki", "kd"):
            object.__setattr__(self, name, _vec3(f"gains.{name}", getattr(self, name), nonneg=True))

    @classmethod
    def from_vector(cls, g) -> "Gains":
        """Eq. 14 order: K_Px, K_Py, K_Pz, K_Ix, K_Iy, K_Iz, K_Dx, K_Dy, K_Dz."""
        g = np.asarray(g, dtype=float)
        if g.shape != (9,):
            raise ValueError(f"expected 9 gains, got shape {g.shape}")
        return cls(g[0:3], g[3:6], g[6:9])

    def as_vector(self) -> np.ndarray:
        return np.concatenate([self.kp, self.ki, self.kd])

    def scaled(self, factor: float) -> "Gains":
        """Every gain times ``factor`` (the same controller on a plant that much more compliant)."""
        return Gains(self.kp * factor, self.ki * factor, self.kd * factor)


@dataclass(frozen=True)
class MTJParams:
    """dt_s: control period [s]; e_max_m, edot_max_m_s: sensitivity thresholds of eq. 11;
    velocity_filter_s: time constant of the first-order filter on the tip velocity [s];
    use_h: the dynamics-estimation term (False: plain transpose Jacobian);
    floor_n: pretension floor [N]; slack: slack strategy (``slack.SLACK_STRATEGIES``);
    bumpless: integrate K_I e rather than multiply the integral of e by K_I (the same for
    fixed gains; with gains that change every step, as the fuzzy and learned tuners set them,
    a change of K_I then does not make the task force jump);
    law: ``"paper"`` (eqs. 6-11) or ``"compliance"`` (gains normalized by the local
    compliance, integral in tendon space: module docstring; gains then in the units given
    there); compliance_floor: the smallest eigenvalue of Lambda used, as a fraction of its
    largest (``compliance.TaskCompliance.normalizers``); saturation_leak_s: the time
    constant [s] with which that law's integral leaks while a tension is at the limit (0: off);
    limit_n: the largest tension the law commands and its anti-windup judges saturation
    against [N] (None: the robot's working limit; a rig whose safety layer clamps lower sets
    its soft limit here, so that the integral does not wind up against a clamp it cannot see);
    error_limit_m: the reference governor (module docstring): once a tension saturates with
    the error longer than this [m], the error the law acts on is clipped to this length and
    the reference velocity dropped, until the error is within it again (None: off);
    null_leak_s: the time constant [s] with which the compliance law's tendon-space integral
    loses its part that does not move the tip (module docstring; 0: off; the compliance law
    only); predict_tip: act on the tip predicted over the camera frame's age from the
    lengths' motion (module docstring, "Tip prediction"); tip_history_s: how far back that
    prediction reaches [s] (an older frame is predicted from the oldest lengths kept);
    tip_offset_age_s: the youngest camera correction the prediction uses [s] (module docstring;
    at most tip_history_s); tendon_damping_n_s_m, tendon_damping_highpass_s: the tendon damping's
    coefficient [N s/m] and high-pass time constant [s] (module docstring; 0: off; the
    compliance law only); tip_lead_s, tip_lead_limit_m: how far ahead the predicted tip is
    extrapolated along the lengths' last motion [s] (at most dt_s; 0: off; needs predict_tip)
    and the longest such extrapolation [m] (module docstring, "Lead"); reference_preview_s:
    how far ahead along its velocity the reference is taken [s] (module docstring, "Reference
    preview"; 0: off); friction_compensation_n, friction_compensation_tau_s: the friction
    compensation's tension [N] (0 and no adaptation: off; with the adaptation, its start; the
    compliance law only) and the time constant [s] of the
    low-pass on the command's rate that gives its sign (0: none) (module docstring, "Friction
    compensation"); friction_adaptation_n_m_s, friction_adaptation_error_m,
    friction_compensation_max_n: the rate [N per m of error per s] at which that tension adapts
    at a hold (0: fixed), the hold's error above which it rises and below which it falls [m]
    and its largest value [N] (module docstring, "Friction adaptation"; it adapts on the error the
    law acts on, after the reference governor's cut, so an ``error_limit_m`` below 3 e0 would let a
    governed move raise f)."""

    dt_s: float = 0.05
    e_max_m: np.ndarray = field(default_factory=lambda: np.full(3, 0.01))
    edot_max_m_s: np.ndarray = field(default_factory=lambda: np.full(3, 0.05))
    velocity_filter_s: float = 0.1
    use_h: bool = True
    floor_n: float = 1.0
    slack: str = "segment"
    uniform_pretension_n: float = 0.0
    jacobian: str = "bending"
    bumpless: bool = True
    law: str = "paper"
    compliance_floor: float = 0.002
    saturation_leak_s: float = 1.0
    limit_n: float | None = None
    error_limit_m: float | None = None
    null_leak_s: float = 0.0
    predict_tip: bool = False
    tip_history_s: float = 0.5
    tip_offset_age_s: float = 0.0
    tendon_damping_n_s_m: float = 0.0
    tendon_damping_highpass_s: float = 0.0
    tip_lead_s: float = 0.0
    tip_lead_limit_m: float = 0.002
    reference_preview_s: float = 0.0
    friction_compensation_n: float = 0.0
    friction_compensation_tau_s: float = 0.05
    friction_adaptation_n_m_s: float = 0.0
    friction_adaptation_error_m: float = 0.002
    friction_compensation_max_n: float = 2.0
    tendon_damping_adaptation_per_s: float = 0.0
    tendon_damping_vibration_m_s: float = 0.005
    tendon_damping_max_n_s_m: float = 1000.0

    def __post_init__(self):
        for name, unit in (("tendon_damping_adaptation_per_s", "rate >= 0 [1/s]"),
                           ("tendon_damping_vibration_m_s", "speed > 0 [m/s]"),
                           ("tendon_damping_max_n_s_m", "damping >= 0 [N s/m]")):
            v = getattr(self, name)
            if not (_is_number(v) and (v > 0 if name == "tendon_damping_vibration_m_s" else v >= 0)):
                raise ValueError(f"{name} must be a finite {unit}, got {v!r}")
        if self.tendon_damping_adaptation_per_s > 0:
            if self.law != "compliance":
                raise ValueError("tendon_damping_adaptation_per_s applies to the compliance law only")
            if not self.tendon_damping_max_n_s_m >= self.tendon_damping_n_s_m > 0:
                raise ValueError(f"tendon_damping_adaptation_per_s needs 0 < tendon_damping_n_s_m "
                                 f"({self.tendon_damping_n_s_m}) <= tendon_damping_max_n_s_m "
                                 f"({self.tendon_damping_max_n_s_m})")
        if not (_is_number(self.friction_compensation_n) and self.friction_compensation_n >= 0):
            raise ValueError(f"friction_compensation_n must be a finite tension >= 0 [N], got "
                             f"{self.friction_compensation_n!r}")
        if not (_is_number(self.friction_compensation_tau_s) and self.friction_compensation_tau_s >= 0):
            raise ValueError(f"friction_compensation_tau_s must be a finite time >= 0 [s], got "
                             f"{self.friction_compensation_tau_s!r}")
        if self.friction_compensation_n > 0 and self.law != "compliance":
            raise ValueError("friction_compensation_n applies to the compliance law only")
        if not (_is_number(self.friction_adaptation_n_m_s) and self.friction_adaptation_n_m_s >= 0):
            raise ValueError(f"friction_adaptation_n_m_s must be a finite rate >= 0 [N/(m s)], got "
                             f"{self.friction_adaptation_n_m_s!r}")
        if not (_is_number(self.friction_adaptation_error_m) and 0 < self.friction_adaptation_error_m <= 0.05):
            raise ValueError(f"friction_adaptation_error_m must be a length in (0, 0.05] m, got "
                             f"{self.friction_adaptation_error_m!r}")
        if not (_is_number(self.friction_compensation_max_n) and self.friction_compensation_max_n >= 0):
            raise ValueError(f"friction_compensation_max_n must be a finite tension >= 0 [N], got "
                             f"{self.friction_compensation_max_n!r}")
        if self.friction_adaptation_n_m_s > 0:  # the bounds the adaptation keeps f within
            if self.law != "compliance":
                raise ValueError("friction_adaptation_n_m_s applies to the compliance law only")
            if not self.friction_compensation_max_n > 0:
                raise ValueError("friction_compensation_max_n must be > 0 N with friction_adaptation_n_m_s > 0")
            if self.friction_compensation_n > self.friction_compensation_max_n:
                raise ValueError(f"friction_compensation_n ({self.friction_compensation_n} N, the adaptation's start) "
                                 f"exceeds friction_compensation_max_n ({self.friction_compensation_max_n} N)")
        if not (_is_number(self.reference_preview_s) and 0 <= self.reference_preview_s <= 1.0):
            raise ValueError(f"reference_preview_s must be a finite time in [0, 1] s, got {self.reference_preview_s!r}")
        if not isinstance(self.predict_tip, (bool, np.bool_)):
            raise ValueError(f"predict_tip must be True or False, got {self.predict_tip!r}")
        if not (_is_number(self.tip_history_s) and self.tip_history_s >= self.dt_s):
            raise ValueError(f"tip_history_s must be a finite time >= dt_s ({self.dt_s} s), got "
                             f"{self.tip_history_s!r}")
        if not (_is_number(self.tip_lead_s) and 0 <= self.tip_lead_s <= self.dt_s):
            raise ValueError(f"tip_lead_s must be a finite time in [0, dt_s = {self.dt_s}] s, got {self.tip_lead_s!r}")
        if not (_is_number(self.tip_lead_limit_m) and self.tip_lead_limit_m > 0):
            raise ValueError(f"tip_lead_limit_m must be a finite distance > 0 [m], got {self.tip_lead_limit_m!r}")
        if self.tip_lead_s > 0 and not self.predict_tip:
            raise ValueError("tip_lead_s needs predict_tip (the lead extrapolates the prediction's kinematics)")
        if not (_is_number(self.tendon_damping_highpass_s) and self.tendon_damping_highpass_s >= 0):
            raise ValueError(f"tendon_damping_highpass_s must be a finite time >= 0 [s], got "
                             f"{self.tendon_damping_highpass_s!r}")
        if not (_is_number(self.tendon_damping_n_s_m) and self.tendon_damping_n_s_m >= 0):
            raise ValueError(f"tendon_damping_n_s_m must be a finite number >= 0, got {self.tendon_damping_n_s_m!r}")
        if not (_is_number(self.tip_offset_age_s) and 0 <= self.tip_offset_age_s <= self.tip_history_s):
            raise ValueError(f"tip_offset_age_s must be a finite time in [0, tip_history_s = {self.tip_history_s}] s, "
                             f"got {self.tip_offset_age_s!r}")
        if not (_is_number(self.null_leak_s) and self.null_leak_s >= 0):
            raise ValueError(f"null_leak_s must be a finite number >= 0, got {self.null_leak_s!r}")
        if self.error_limit_m is not None and not (_is_number(self.error_limit_m) and self.error_limit_m > 0):
            raise ValueError(f"error_limit_m must be a finite distance > 0 [m] or None, got {self.error_limit_m!r}")
        if self.limit_n is not None and not (np.isfinite(self.limit_n) and self.limit_n > self.floor_n):
            raise ValueError(f"limit_n must be a finite tension above floor_n ({self.floor_n} N), got {self.limit_n!r}")
        if self.law not in LAWS:
            raise ValueError(f"law must be one of {LAWS}, got {self.law!r}")
        if self.null_leak_s > 0 and self.law != "compliance":
            raise ValueError("null_leak_s applies to the compliance law only (the paper law has no tendon-space "
                             "integral)")
        if self.tendon_damping_n_s_m > 0 and self.law != "compliance":
            raise ValueError("tendon_damping_n_s_m applies to the compliance law only")
        if not (self.saturation_leak_s >= 0 and np.isfinite(self.saturation_leak_s)):
            raise ValueError(f"saturation_leak_s must be a finite number >= 0, got {self.saturation_leak_s!r}")
        if not 0 < self.compliance_floor <= 1:
            raise ValueError(f"compliance_floor must be in (0, 1], got {self.compliance_floor!r}")
        if not (self.dt_s > 0 and np.isfinite(self.dt_s)):
            raise ValueError(f"dt_s must be a finite number > 0, got {self.dt_s!r}")
        if not (self.velocity_filter_s >= 0 and np.isfinite(self.velocity_filter_s)):
            raise ValueError(f"velocity_filter_s must be a finite number >= 0, got {self.velocity_filter_s!r}")
        if self.jacobian not in ("bending", "full"):
            raise ValueError(f"jacobian must be 'bending' or 'full', got {self.jacobian!r}")
        object.__setattr__(self, "e_max_m", _vec3("e_max_m", self.e_max_m, positive=True))
        object.__setattr__(self, "edot_max_m_s", _vec3("edot_max_m_s", self.edot_max_m_s, positive=True))


class MTJController:
    """MTJ for ``robot``: ``step(...)`` maps a measurement and a reference to tensions."""

    def __init__(self, robot: Robot, params: MTJParams = MTJParams()):
        self.robot = robot
        self.params = params
        self.kinematics = Kinematics(robot)
        limit_n = robot.tendons.working_limit_n if params.limit_n is None else min(params.limit_n,
                                                                                    robot.tendons.working_limit_n)
        self.slack = SlackHandler(robot.tendon_segment, params.floor_n, limit_n,
                                  params.slack, params.uniform_pretension_n)
        self._inv_e, self._inv_edot = 1.0 / params.e_max_m, 1.0 / params.edot_max_m_s  # eq. 11
        self._inv_dt = 1.0 / params.dt_s
        self._filter_gain = params.dt_s / (params.velocity_filter_s + params.dt_s)
        self.compliance = TaskCompliance(robot, self.kinematics) if params.law == "compliance" else None
        self.reset()

    def reset(self) -> None:
        self.integral = np.zeros(3)
        self.tension_integral = np.zeros(self.robot.n_tendons)  # law "compliance": T_I [N]
        self._at_limit = np.zeros(self.robot.n_tendons, dtype=bool)
        self.force_prev = np.zeros(3)
        self.velocity = np.zeros(3)
        self._tip_prev = None
        keep = int(np.ceil(self.params.tip_history_s / self.params.dt_s - 1e-9)) + 1  # periods kept
        self._fk_history = deque(maxlen=keep)  # predict_tip: FK of the lengths of the last steps, newest last
        self._offsets = deque(maxlen=keep)  # predict_tip: (offset or None, its age [s]), newest last
        self._lengths_prev = None
        self.length_velocity = None  # filtered tendon-length rates [m/s] (tendon_damping_n_s_m)
        self._length_velocity_slow = None  # their low-passed part (tendon_damping_highpass_s)
        self.damping_n_s_m = self.params.tendon_damping_n_s_m  # c now (adapted: tendon_damping_adaptation_per_s)
        self.vibration_m_s = 0.0  # s, the low-passed RMS of the damped rates [m/s]
        self._error_norm = 0.0  # |e| of this period [m] (tendon_damping_adaptation_per_s)
        self._command_prev = None  # the last raw tensions [N] (friction_compensation_n)
        self.command_rate = np.zeros(self.robot.n_tendons)  # their low-passed rate [N/s]
        self.friction_sign = np.zeros(self.robot.n_tendons)  # sigma, the compensation's sign per tendon
        self.friction_n = self.params.friction_compensation_n  # f now [N] (adapted: friction_adaptation_n_m_s)
        self._error_mean = None  # e_bar [m] (friction_adaptation_n_m_s)
        self._holding = False  # the reference stands still (friction_adaptation_n_m_s)
        self.saturated = False
        self.governing = False  # the reference governor is engaged (error_limit_m)

    @staticmethod
    def estimation_weights(e, edot, e_max, edot_max) -> np.ndarray:
        """Eq. 11: k_i = exp(-(|e_i| / e_max,i + |edot_i| / edot_max,i))."""
        return np.exp(-(np.abs(e) / e_max + np.abs(edot) / edot_max))

    def predicted_tip(self, tip_m, tendon_lengths_m, tip_age_s: float) -> np.ndarray:
        """The tip now from a camera tip ``tip_age_s`` old (module docstring, "Tip prediction"),
        the lengths' FK kept for the next call (also when the tip is missing, which is returned
        as it is). The first call (no history) returns ``tip_m``."""
        if not (_is_number(tip_age_s) and tip_age_s >= 0):
            raise ValueError(f"tip_age_s must be a finite age >= 0 [s], got {tip_age_s!r}")
        h, o, dt = self._fk_history, self._offsets, self.params.dt_s
        h.append(self.kinematics.tip(tendon_lengths_m))
        tip = np.asarray(tip_m, dtype=float)
        if tip.shape != (3,) or not np.all(np.isfinite(tip)):
            o.append((None, 0.0))
            return tip  # step() refuses it; the histories keep this period
        back = min(tip_age_s / dt, len(h) - 1)  # periods back, fractional
        i = int(np.floor(back))
        w = back - i
        then = h[-1 - i] if w == 0 else (1 - w) * h[-1 - i] + w * h[-2 - i]
        offset = tip - then
        o.append((offset, tip_age_s))
        min_age = self.params.tip_offset_age_s
        if min_age > 0:  # the camera's correction at least min_age old: the fast part is the kinematics'
            # the newest offset that old by now (k periods after its step), else the oldest kept
            offset = next((off for k, (off, a) in enumerate(reversed(o)) if off is not None and a + k * dt >= min_age - 1e-9),
                          next(off for off, _ in o if off is not None))
        lead = self.params.tip_lead_s
        if lead > 0 and len(h) >= 2:  # the tip half a period on: the hold's lag (module docstring, "Lead")
            ahead = (h[-1] - h[-2]) * (lead / dt)
            size = float(np.sqrt(ahead @ ahead))
            if size > self.params.tip_lead_limit_m:
                ahead = ahead * (self.params.tip_lead_limit_m / size)
            return h[-1] + offset + ahead
        return h[-1] + offset

    def step(self, tip_m, tendon_lengths_m, reference_m, reference_velocity_m_s, gains: Gains,
             tip_age_s: float = 0.0) -> np.ndarray:
        """Tensions (n_tendons,) [N] for the next control period.

        tip_m (3,) measured tip [m]; tendon_lengths_m (n,) measured lengths [m];
        reference_m, reference_velocity_m_s (3,) desired tip position and velocity;
        tip_age_s: how old the tip is [s] (used with ``predict_tip``).
        """
        p = self.params
        tip = np.asarray(tip_m, dtype=float)
        if p.predict_tip:
            tip = self.predicted_tip(tip, tendon_lengths_m, tip_age_s)
        ref = np.asarray(reference_m, dtype=float)
        ref_vel = np.asarray(reference_velocity_m_s, dtype=float)
        self._holding = not ref_vel.any()
        if tip.shape != (3,) or ref.shape != (3,) or ref_vel.shape != (3,) or \
                not np.isfinite(tip.sum() + ref.sum() + ref_vel.sum()):
            for name, v in (("tip_m", tip), ("reference_m", ref), ("reference_velocity_m_s", ref_vel)):
                if v.shape != (3,) or not np.all(np.isfinite(v)):
                    raise ValueError(f"{name} must be 3 finite numbers, got {v!r}")
        if p.reference_preview_s > 0:
            ref = ref + p.reference_preview_s * ref_vel
        if p.jacobian == "full":
            J = self.kinematics.jacobian(tendon_lengths_m)
        else:  # the compliance law needs J_theta too: one evaluation for both
            Jt = None if self.compliance is None else self.compliance.config_jacobian(tendon_lengths_m)
            J = self.kinematics.bending_jacobian(tendon_lengths_m, Jt)
        if self._tip_prev is not None:  # first-order filtered finite difference
            self.velocity = self.velocity + self._filter_gain * ((tip - self._tip_prev) * self._inv_dt - self.velocity)
        self._tip_prev = tip
        e = ref - tip
        edot = ref_vel - self.velocity
        if p.error_limit_m is not None:  # reference governor: chase a point at most error_limit_m ahead
            dist = float(np.sqrt(e @ e))
            if dist <= p.error_limit_m:
                self.governing = False
            elif self.saturated:  # engaged by a saturated command, released once within reach
                self.governing = True
            if self.governing:
                e = e * (p.error_limit_m / dist)
                edot = -self.velocity
        if p.law == "compliance":
            return self._compliance_step(J, tendon_lengths_m, e, edot, gains)
        if not self.saturated:  # anti-windup: hold the integral while a tension saturates
            self.integral = self.integral + (gains.ki * e if p.bumpless else e) * p.dt_s
        h = np.exp(-(np.abs(e) * self._inv_e + np.abs(edot) * self._inv_edot)) * self.force_prev if p.use_h else 0.0
        integral_term = self.integral if p.bumpless else gains.ki * self.integral
        F = gains.kp * e + integral_term + gains.kd * edot + h  # eq. 7
        self.force_prev = F
        raw_T = -J.T @ F  # eq. 6 on tendon lengths
        T = self.slack.apply(raw_T, J)
        self.saturated = bool(T.max() >= self.slack.limit_n)
        self.last = {"error_m": e, "error_rate_m_s": edot, "force_n": F, "h": h, "raw_tensions_n": raw_T,
                     "governing": self.governing}
        return T

    def _tendon_damping(self, lengths_m) -> np.ndarray:
        """c dL/dt per tendon [N]: a tendon paid out gets more tension, one taken in less, so
        that the tensions do negative work on the arm's motion (a damper at the actuators)."""
        L = np.asarray(lengths_m, dtype=float)
        if self._lengths_prev is None:
            self.length_velocity = np.zeros_like(L)
        else:
            self.length_velocity = self.length_velocity + self._filter_gain * (
                (L - self._lengths_prev) * self._inv_dt - self.length_velocity)
        self._lengths_prev = L
        v = self.length_velocity
        tau = self.params.tendon_damping_highpass_s
        if tau > 0:  # damp the fast part only: the commanded motion is slow
            if self._length_velocity_slow is None:
                self._length_velocity_slow = np.zeros_like(L)
            self._length_velocity_slow = self._length_velocity_slow + (1.0 - np.exp(-self.params.dt_s / tau)) * (
                v - self._length_velocity_slow)
            v = v - self._length_velocity_slow
        p = self.params
        if p.tendon_damping_adaptation_per_s > 0:  # module docstring, "Tendon damping adaptation"
            fast = v - v.mean()
            self.vibration_m_s += (1.0 - np.exp(-p.dt_s / TENDON_DAMPING_ADAPTATION_FILTER_S)) * (
                float(np.sqrt(np.mean(fast ** 2))) - self.vibration_m_s)
        at_hold = self._holding and self._error_norm < TENDON_DAMPING_ADAPTATION_ERROR_M
        if p.tendon_damping_adaptation_per_s > 0 and at_hold:
            rate = p.tendon_damping_adaptation_per_s * (self.vibration_m_s / p.tendon_damping_vibration_m_s - 1.0)
            self.damping_n_s_m = float(np.clip(self.damping_n_s_m * np.exp(rate * p.dt_s), p.tendon_damping_n_s_m,
                                               p.tendon_damping_max_n_s_m))
        d = self.damping_n_s_m * v
        return d - d.mean()

    def _friction_sign(self, command_n) -> np.ndarray:
        """sigma per tendon: the sign of the low-passed rate of the law's command (module
        docstring, "Friction compensation"); a rate of zero keeps the last sign."""
        if self._command_prev is not None:
            tau = self.params.friction_compensation_tau_s
            a = 1.0 if tau == 0 else 1.0 - np.exp(-self.params.dt_s / tau)
            self.command_rate = self.command_rate + a * ((command_n - self._command_prev) * self._inv_dt
                                                         - self.command_rate)
            self.friction_sign = np.where(self.command_rate != 0, np.sign(self.command_rate), self.friction_sign)
        self._command_prev = np.array(command_n, dtype=float)
        return self.friction_sign

    def _adapt_friction(self, e) -> None:
        """f' = gamma (e_bar - e0) at a hold (module docstring, "Friction adaptation")."""
        p = self.params
        size = float(np.sqrt(e @ e))
        if self._error_mean is None:
            self._error_mean = size
        self._error_mean += (1.0 - np.exp(-p.dt_s / FRICTION_ADAPTATION_FILTER_S)) * (size - self._error_mean)
        if self._holding and self._error_mean < FRICTION_ADAPTATION_BAND * p.friction_adaptation_error_m:
            rate = p.friction_adaptation_n_m_s * (self._error_mean - p.friction_adaptation_error_m)
            self.friction_n = float(min(max(self.friction_n + rate * p.dt_s, 0.0), p.friction_compensation_max_n))

    def _compliance_step(self, J, lengths_m, e, edot, gains: Gains) -> np.ndarray:
        """``law="compliance"`` (module docstring): T = T_P + T_I, then the slack handling."""
        p = self.params
        lam_max, N = self.compliance.normalizers(lengths_m, p.compliance_floor)
        dT = -J.T @ (N @ (gains.ki * e)) * p.dt_s
        dT[self._at_limit & (dT > 0)] = 0.0  # anti-windup per tendon: a tendon at the limit may only unwind
        T_I = self.tension_integral + dT
        if p.null_leak_s > 0:  # the part of the integral that does not move the tip leaks away,
            leak = min(1.0, p.dt_s / p.null_leak_s) * self.compliance.null_space_part(lengths_m, T_I)
            leak[self._at_limit & (leak < 0)] = 0.0  # but does not wind up a tendon at the limit
            T_I = T_I - leak
        if self.saturated and p.saturation_leak_s > 0:  # and the whole integral leaks while any is there
            T_I = T_I * (1.0 - min(1.0, p.dt_s / p.saturation_leak_s))
        self.tension_integral = self.slack.without_common_mode(T_I)
        h = np.exp(-(np.abs(e) * self._inv_e + np.abs(edot) * self._inv_edot)) * self.force_prev if p.use_h else 0.0
        F = gains.kp * e + gains.kd * edot + h  # eq. 7 without its integral, which is T_I
        self.force_prev = F
        command = -J.T @ F / lam_max + self.tension_integral  # T_P + T_I
        raw_T = command
        if p.tendon_damping_n_s_m > 0:
            self._error_norm = float(np.sqrt(e @ e))
            raw_T = raw_T + self._tendon_damping(lengths_m)
        if p.friction_adaptation_n_m_s > 0:
            self._adapt_friction(e)
        if p.friction_compensation_n > 0 or p.friction_adaptation_n_m_s > 0:
            raw_T = raw_T + self.friction_n * self._friction_sign(command)
        T = self.slack.apply(raw_T, J)
        self._at_limit = T >= self.slack.limit_n
        self.saturated = bool(self._at_limit.any())
        self.last = {"error_m": e, "error_rate_m_s": edot, "force_n": F, "h": h, "raw_tensions_n": raw_T,
                     "command_n": command, "friction_n": self.friction_n, "damping_n_s_m": self.damping_n_s_m, "compliance_max_m_n": lam_max,
                     "governing": self.governing}
        return T
