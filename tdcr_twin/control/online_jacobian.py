"""Model-less control with an online-estimated Jacobian: tensions from the measured tip only.

The peer that a person choosing a controller for a tendon-driven arm would also look at
(Yip and Camarillo, "Model-less feedback control of continuum manipulators in constrained
environments", IEEE T-RO 2014; Kuncara and Hong, "Online Jacobian Estimation and Tracking
Control of a Two-Section Tendon-Driven Continuum Robot", ICRA 2026, with tendon forces as
inputs; Rajneesh et al. 2025, an empirically initialized Jacobian refined online and a QP for
tension increments with slack avoidance). It needs no kinematics or statics of the arm: the
3 x 6 map from tensions to tip motion is learned from the motion it sees.

**Plant model.** Quasi-static: the tip follows the tensions through a first-order lag,
``x = x0 + J T_f`` with ``T_f`` the commanded tensions low-passed with ``regressor_filter_s``
(the arm's masses and damping, which a 10 ms step does not move the tip through at once).
The tip the camera gives is ``tip_age_s`` old, so it is paired with ``T_f`` as it was then.

**Estimate** (``J_hat``, recursive least squares with forgetting). Every period, over the last
``window_s``: ``dy = y(t) - y(t - W)`` (tips) and ``phi = T_f(t - a) - T_f(t - a - W)``
(a the tip's age); then::

    g = P phi / (lambda + phi^T P phi),   J_hat += (dy - J_hat phi) g^T,   P = (P - g phi^T P) / lambda

- ``forgetting`` lambda (< 1) lets the estimate follow the map as the arm bends (the map
  changes several times over the workspace); 1 would average over all it has seen.
- ``excitation_n``: no update unless ``|phi|`` exceeds it. At a hold the tensions barely move
  and ``dy`` is camera noise: updating on it would wind P up (covariance wind-up) and let
  noise rotate the estimate.
- ``covariance_max``: P's trace is kept below it (the same wind-up, bounded).
- The guard against a badly conditioned estimate: an update is refused when it takes the
  estimate's largest singular value out of ``[s_ref / scale_band, scale_band s_ref]`` (s_ref
  the initial estimate's) or its second singular value below ``min_singular_ratio`` times
  the largest (the tip's two bending directions must stay reachable; the third, along the
  arm, may be near zero: the step's damping handles it). Friction is what shrinks an
  estimate (tensions change, the tip does not move); without the band, the next steps grow
  until a tendon breaks free and overshoots.

**Initialization** (``init``): ``"probe"`` needs no model: for ``probe_s`` at the start the
tendons are pulled one at a time, ``probe_n`` above the floor for ``probe_bit_s`` and back
for as long, in turn, while the estimate learns from zero; tracking starts after it.
``"compliance"`` is the model-assisted variant: ``J_hat`` starts as the PCC compliance map
at the first lengths measured (``compliance.TaskCompliance.tension_map``: the tip moves by
``-A dT``), no probing. With ``prior_refresh_s`` > 0 (model-assisted only) the prior J_0 that
the regularization pulls towards is that map at the lengths measured now, re-evaluated every
``prior_refresh_s``: the estimate is the model's map corrected by what the motion shows. With
the first map as the prior (``prior_refresh_s`` 0) a far hold fails: on ``default``, eq. 15's
arm moving to a target 390 mm out and low, the map changes with the bend, the estimate keeps
the straight arm's (0.8-0.9 from the map at the lengths, relative), the step drives a tendon
to the limit and the arm stalls 80 mm short with nothing moving that would teach it (16 of the
workspace benchmark's 24 holds from the straight arm held, against 24 of 24 with a refresh
every 0.1 s).

**Step.** With ``e = r - x_hat`` (``x_hat`` the tip; ``predict_tip`` adds ``J_hat (T_f(now) -
T_f(t - a))``, a Smith predictor on the estimated map) and ``r`` the reference
``reference_preview_s`` ahead along its velocity, the tensions are an integral part T_I and a
proportional part T_P, each a bounded least-squares problem (``scipy.optimize.lsq_linear``,
BVLS) over the estimate::

    dT_I = argmin |(J_hat d - (r_dot + K_I e) dt) / s|^2 + mu^2 |d - d_null|^2
           s.t. floor <= T_I + d <= limit,  |d_i| <= rate_limit_n_s dt
    T_P  = argmin |(J_hat d - (K_P e + K_D e_dot)) / s|^2 + mu^2 |d|^2
           s.t. floor <= T_I + dT_I + d <= limit
    T = T_I + dT_I + T_P, each tension at most rate_limit_n_s dt from its last command

With K_P = K_D = 0 this is the velocity-level model-less law of Yip and Camarillo (the tip
moves along r_dot + K_I e); alone it is an integrator behind the arm's lag, which measured
along eq. 15 on ``default`` (the PCC map re-evaluated every step, so not the estimate's
fault) 26-31 mm at its best gain and unstable at twice it. The proportional part gives it the
phase that the compliance law's K_P gives that law: 3.6 mm with the same map.

- s = the estimate's scale (its first largest singular value): the tip rows in newtons;
  ``step_damping`` mu keeps the step finite along directions the estimate barely reaches
  (the axis of a straight arm).
- ``null_relax_s``: d_null = -(dt / null_relax_s) N (T_I - floor), N the projector onto the
  null space of the estimate's columns of the tendons above the floor (zero on the others,
  which cannot follow: a pull through them would move the tip): the integral's tensions relax towards the floor where the tip does
  not care (each segment's common mode), so they stay low, and with the floor as a bound no
  tendon goes slack (the slack avoidance). J_hat d_null = 0: the pull does not bias the tip
  (a pull on all of T_I would, and leave a steady error the integral cannot remove).
- ``rate_limit_n_s``: the largest tension rate [N/s] (a servo's speed; a bad estimate moves
  the arm no faster than this).
- The bounds are the anti-windup: T_I cannot wind beyond a tension the arm can be given.

Gains (``Gains``, eq. 14's order) in the compliance law's units: K_P [-] (the fraction of the
error the proportional tensions would close statically), K_I [1/s], K_D [s]; the MTJ laws'
gain tuners give them.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear

from ..robot import Robot
from .mtj import Gains, _is_number
from .slack import SlackHandler

__all__ = ["INITS", "OnlineJacobianController", "OnlineJacobianParams"]

INITS = ("probe", "compliance")
NULL_RCOND = 1e-3  # directions of the estimate below this times its largest singular value count as null


@dataclass(frozen=True)
class OnlineJacobianParams:
    """The module docstring's parameters. dt_s: control period [s]; init: ``INITS``;
    regressor_filter_s, window_s [s]; forgetting (0, 1]; excitation_n [N]; prior_n [N] (P
    the prior's weight: worth a tension change of that size in every direction);
    scale_band (> 1); min_singular_ratio [0, 1); probe_n [N],
    probe_bit_s [s], probe_s [s] (init "probe"); step_damping mu; null_relax_s [s] (0: no
    pull); rate_limit_n_s [N/s]; floor_n, limit_n: the tension bounds [N] (limit None: the
    robot's working limit); predict_tip; velocity_filter_s [s] (the tip velocity's filter);
    reference_preview_s [s]; prior_refresh_s [s] (0: the first map stays the prior; init
    "compliance" only)."""

    dt_s: float = 0.01
    init: str = "compliance"
    regressor_filter_s: float = 0.09
    window_s: float = 0.1
    forgetting: float = 0.99
    excitation_n: float = 0.05
    prior_n: float = 3.0
    scale_band: float = 4.0
    min_singular_ratio: float = 0.02
    probe_n: float = 1.0
    probe_bit_s: float = 0.2
    probe_s: float = 3.0
    step_damping: float = 0.05
    null_relax_s: float = 2.0
    rate_limit_n_s: float = 100.0
    floor_n: float = 1.0
    limit_n: float | None = None
    predict_tip: bool = True
    velocity_filter_s: float = 0.05
    reference_preview_s: float = 0.0
    prior_refresh_s: float = 0.0

    @property
    def law(self) -> str:
        return "online-jacobian"

    def __post_init__(self):
        if self.init not in INITS:
            raise ValueError(f"init must be one of {list(INITS)}, got {self.init!r}")
        positive = ("dt_s", "regressor_filter_s", "window_s", "excitation_n", "prior_n",
                    "probe_n", "probe_bit_s", "step_damping", "rate_limit_n_s")
        for name in positive:
            v = getattr(self, name)
            if not (_is_number(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        for name in ("probe_s", "null_relax_s", "floor_n", "velocity_filter_s", "reference_preview_s",
                     "prior_refresh_s"):
            v = getattr(self, name)
            if not (_is_number(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        if not (_is_number(self.forgetting) and 0 < self.forgetting <= 1):
            raise ValueError(f"forgetting must be in (0, 1], got {self.forgetting!r}")
        if not (_is_number(self.scale_band) and self.scale_band > 1):
            raise ValueError(f"scale_band must be > 1, got {self.scale_band!r}")
        if not (_is_number(self.min_singular_ratio) and 0 <= self.min_singular_ratio < 1):
            raise ValueError(f"min_singular_ratio must be in [0, 1), got {self.min_singular_ratio!r}")
        if self.limit_n is not None and not (_is_number(self.limit_n) and self.limit_n > self.floor_n):
            raise ValueError(f"limit_n must be a tension above floor_n ({self.floor_n} N), got {self.limit_n!r}")
        if self.prior_refresh_s > 0 and self.init != "compliance":
            raise ValueError(f"prior_refresh_s ({self.prior_refresh_s} s) needs init 'compliance' (the PCC map it "
                             f"refreshes the prior from), got init {self.init!r}")
        if self.window_s < self.dt_s - 1e-12:
            raise ValueError(f"window_s ({self.window_s} s) must be at least one period ({self.dt_s} s)")


class OnlineJacobianController:
    """The module docstring's controller for ``robot``: ``step(...)`` as ``MTJController.step``
    (the lengths are read only by ``init="compliance"``: once, and every ``prior_refresh_s``
    with a refreshed prior)."""

    def __init__(self, robot: Robot, params: OnlineJacobianParams = OnlineJacobianParams()):
        self.robot = robot
        self.params = params
        n = robot.n_tendons
        limit = robot.tendons.working_limit_n if params.limit_n is None else min(params.limit_n,
                                                                                 robot.tendons.working_limit_n)
        if not limit > params.floor_n:
            raise ValueError(f"the tension limit ({limit} N) must be above the floor ({params.floor_n} N)")
        self.slack = SlackHandler(robot.tendon_segment, params.floor_n, limit)  # the bounds (floor_n, limit_n)
        self._window = max(1, int(round(params.window_s / params.dt_s)))
        self._alpha = 1.0 - np.exp(-params.dt_s / params.regressor_filter_s)
        self._velocity_gain = params.dt_s / (params.velocity_filter_s + params.dt_s)
        self._max_step = params.rate_limit_n_s * params.dt_s
        self._probe_steps = int(round(params.probe_s / params.dt_s)) if params.init == "probe" else 0
        self._probe_bit = max(1, int(round(params.probe_bit_s / params.dt_s)))
        self._refresh = max(1, int(round(params.prior_refresh_s / params.dt_s))) if params.prior_refresh_s > 0 else 0
        self.n = n
        self.reset()

    def reset(self) -> None:
        n = self.n
        self.tensions = np.full(n, self.params.floor_n)  # the command T [N]
        self.integral_tensions = self.tensions.copy()  # T_I [N]
        self.filtered = self.tensions.copy()  # T_f [N]
        self._filtered_1 = self.tensions.copy()  # its first lag
        self._filtered_history = deque([self.filtered.copy()], maxlen=self._window + 1 + int(np.ceil(1.0 / self.params.dt_s)))
        self._tips = deque(maxlen=self._window + 1)  # (tip, age) newest last
        self.jacobian = None  # J_hat (3, n) [m/N]
        self._reference_scale = None  # s: the estimate's scale (its first largest singular value) [m/N]
        self._prior = np.zeros((3, n))  # J_0
        self._information = np.zeros((n, n))  # R (the prior's part is added as it is weighed in)
        self._moments = np.zeros((3, n))  # S
        self.velocity = np.zeros(3)
        self._tip_prev = None
        self._k = 0
        self.saturated = False
        self.updates = self.refused = 0  # estimate updates made and refused by the guard
        self.last = {}

    # -- the estimate -----------------------------------------------------------------------
    def _start_estimate(self, lengths_m) -> None:
        if self.params.init == "compliance":
            from .compliance import TaskCompliance

            self._compliance = TaskCompliance(self.robot)
            self.jacobian = -self._compliance.tension_map(self._lengths(lengths_m))
            self._prior = self.jacobian.copy()
            self._information = self.params.prior_n ** 2 * np.eye(self.n)
            self._moments = self._prior * self.params.prior_n ** 2
            self._reference_scale = float(np.linalg.norm(self.jacobian, 2))
            if not self._reference_scale > 0:
                raise ValueError(f"the compliance map at lengths {lengths_m} is zero")
        else:
            self.jacobian = np.zeros((3, self.n))

    def _lengths(self, lengths_m) -> np.ndarray:
        L = np.asarray(lengths_m, dtype=float)
        if L.shape != (self.n,) or not np.all(np.isfinite(L)):
            raise ValueError(f"tendon_lengths_m must be {self.n} finite lengths [m] (the model-assisted init and "
                             f"prior read them), got {lengths_m!r}")
        return L

    def _filtered_at(self, age_s: float) -> np.ndarray:
        """T_f as it was ``age_s`` ago (fractional periods interpolated; older than kept: the oldest)."""
        h = self._filtered_history
        back = min(age_s / self.params.dt_s, len(h) - 1)
        i = int(np.floor(back))
        w = back - i
        return h[-1 - i] if w == 0 or i + 1 >= len(h) else (1 - w) * h[-1 - i] + w * h[-2 - i]

    def _update(self, tip, age_s) -> None:
        """One step of the regularized least squares on the window's motion (module docstring,
        "Estimate")."""
        p = self.params
        self._tips.append((tip, age_s))
        if len(self._tips) <= self._window:
            return
        (tip_then, age_then), W = self._tips[0], self._window * p.dt_s
        phi = self._filtered_at(age_s) - self._filtered_at(W + age_then)
        if float(np.sqrt(phi @ phi)) < p.excitation_n:
            return
        probing = self._k < self._probe_steps
        lam = p.forgetting
        prior = 0.0 if probing else (1.0 - lam) * p.prior_n ** 2  # while probing, the data alone
        R = lam * self._information + prior * np.eye(self.n) + np.outer(phi, phi)
        S = lam * self._moments + prior * self._prior + np.outer(tip - tip_then, phi)
        J_new = np.linalg.lstsq(R, S.T, rcond=1e-12)[0].T  # R symmetric: J = S R^-1 (min-norm while probing)
        if not probing:
            s = np.linalg.svd(J_new, compute_uv=False)
            ref = self._reference_scale
            if ref is None or not (ref / p.scale_band <= s[0] <= p.scale_band * ref) or \
                    (len(s) > 1 and s[1] < p.min_singular_ratio * s[0]):
                self.refused += 1
                return
        self._information, self._moments, self.jacobian = R, S, J_new
        self.updates += 1

    def _end_probing(self) -> None:
        """The probed estimate becomes the prior and sets the scale (init "probe")."""
        self._prior = self.jacobian.copy()
        s = np.linalg.svd(self.jacobian, compute_uv=False)
        if not (s[0] > 0 and (len(s) < 2 or s[1] >= self.params.min_singular_ratio * s[0])):
            raise RuntimeError(f"the probing did not identify the arm's tension-to-tip map (its singular values "
                               f"{s} m/N): the tip did not move with the tensions; check the camera and the tendons")
        self._reference_scale = float(s[0])

    # -- the step ---------------------------------------------------------------------------
    def _probe(self) -> np.ndarray:
        """The probing tensions now: tendon i pulled in bits 2i, 2i + 2n, ... (module docstring)."""
        bit = self._k // self._probe_bit
        T = np.full(self.n, self.params.floor_n)
        if bit % 2 == 0:
            T[(bit // 2) % self.n] += self.params.probe_n
        return T

    def _increment(self, dx, base, rate: bool = True) -> np.ndarray:
        """The bounded least-squares tension increment from ``base`` [N] that moves the tip by
        ``dx`` [m] (module docstring, "Step"); ``rate``: dT_I's (the rate limit and the pull
        towards the floor), else T_P's."""
        p, J = self.params, self.jacobian
        s = self._reference_scale or float(np.linalg.norm(J, 2)) or 1.0
        pull = np.zeros(self.n)
        free = base > self.slack.floor_n + 1e-9
        if rate and p.null_relax_s > 0 and free.any():  # towards the floor, in the null space of the
            _, sv, Vt = np.linalg.svd(J[:, free])       # tendons above it (the others cannot follow)
            rows = Vt[:len(sv)][sv > NULL_RCOND * sv[0]] if sv[0] > 0 else Vt[:0]
            excess = base[free] - self.slack.floor_n
            pull[free] = -min(1.0, p.dt_s / p.null_relax_s) * (excess - rows.T @ (rows @ excess))
        A = np.vstack([J / s, p.step_damping * np.eye(self.n)])
        b = np.concatenate([dx / s, p.step_damping * pull])
        lo, hi = self.slack.floor_n - base, self.slack.limit_n - base
        if rate:
            lo, hi = np.maximum(lo, -self._max_step), np.minimum(hi, self._max_step)
        lo = np.minimum(lo, hi)  # a tension beyond a bound (a new limit) may only come back
        return lsq_linear(A, b, bounds=(lo, hi + 1e-15), method="bvls").x

    def step(self, tip_m, tendon_lengths_m, reference_m, reference_velocity_m_s, gains: Gains,
             tip_age_s: float = 0.0) -> np.ndarray:
        """Tensions (n_tendons,) [N] for the next control period (``MTJController.step``'s arguments)."""
        p = self.params
        tip = np.asarray(tip_m, dtype=float)
        ref = np.asarray(reference_m, dtype=float)
        ref_vel = np.asarray(reference_velocity_m_s, dtype=float)
        for name, v in (("tip_m", tip), ("reference_m", ref), ("reference_velocity_m_s", ref_vel)):
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ValueError(f"{name} must be 3 finite numbers, got {v!r}")
        if not (_is_number(tip_age_s) and tip_age_s >= 0):
            raise ValueError(f"tip_age_s must be a finite age >= 0 [s], got {tip_age_s!r}")
        if p.reference_preview_s > 0:
            ref = ref + p.reference_preview_s * ref_vel
        if self.jacobian is None:
            self._start_estimate(tendon_lengths_m)
        elif self._refresh and self._k % self._refresh == 0:  # the prior follows the arm (module docstring)
            self._prior = -self._compliance.tension_map(self._lengths(tendon_lengths_m))
        self._update(tip, float(tip_age_s))
        x_hat = tip + self.jacobian @ (self.filtered - self._filtered_at(tip_age_s)) if p.predict_tip else tip
        if self._tip_prev is not None:
            self.velocity = self.velocity + self._velocity_gain * ((x_hat - self._tip_prev) / p.dt_s - self.velocity)
        self._tip_prev = x_hat
        e = ref - x_hat
        edot = ref_vel - self.velocity
        if self._k < self._probe_steps:  # probing: the pattern, not the reference
            T_new = self._probe()
            if self._k == self._probe_steps - 1:
                self._end_probing()
            self.integral_tensions = T_new
        else:
            self.integral_tensions = self.integral_tensions + self._increment(
                (ref_vel + gains.ki * e) * p.dt_s, self.integral_tensions)
            dx_p = gains.kp * e + gains.kd * edot
            T_new = self.integral_tensions + (self._increment(dx_p, self.integral_tensions, rate=False)
                                              if dx_p.any() else 0.0)
            T_new = np.clip(T_new, self.tensions - self._max_step, self.tensions + self._max_step)
        T_new = np.clip(T_new, self.slack.floor_n, self.slack.limit_n)
        self.saturated = bool(np.any(T_new >= self.slack.limit_n - 1e-9))
        self.tensions = T_new
        self._filtered_1 = self._filtered_1 + self._alpha * (T_new - self._filtered_1)  # two lags: the arm's
        self.filtered = self.filtered + self._alpha * (self._filtered_1 - self.filtered)  # step response
        self._filtered_history.append(self.filtered.copy())
        self._k += 1
        self.last = {"error_m": e, "error_rate_m_s": edot, "jacobian": self.jacobian, "raw_tensions_n": T_new,
                     "probing": self._k <= self._probe_steps}
        return T_new.copy()
