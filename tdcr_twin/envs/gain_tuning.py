"""Gymnasium environment in which an agent sets the nine MTJ gains at every control step."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..control.baselines import (BASELINES, baseline_params, compliance_gains, compliance_params,
                                 compliance_tuned_params, law_overrides)
from ..control.drl import StateHistory, gains_from_levels, gains_from_residual
from ..control.mtj import Gains, MTJController, MTJParams
from ..control.tuners import agent_state
from ..robot import Robot, load
from ..sim.twin import RandomizationRanges
from ..tasks.camera import CameraModel
from ..tasks.plants import PCCPlant, TwinPlant
from ..tasks.trajectories import random_moves, with_ripple

__all__ = ["MTJGainTuningEnv", "OBSERVATIONS", "REFERENCES", "default_gain_ranges", "ordering_violations",
           "training_pool"]

GAIN_KINDS = ("kp", "ki", "kd")
OBSERVATIONS = ("paper", "scaled", "scaled+error_rate", "scaled+history")
REFERENCES = ("moves", "training")
_POOLS: dict = {}


def training_pool(robot: Robot, n: int, seed: int) -> list:
    """``benchmark.training_paths(robot, default_rng(seed), n, attempts=30)``, made once per process (about
    3.5 s a path) and shared by every environment of that robot, ``n`` and ``seed``."""
    from ..tasks.benchmark import training_paths

    key = (robot.name, robot.total_length_m, robot.n_tendons, int(n), int(seed))
    if key not in _POOLS:
        _POOLS[key] = training_paths(robot, np.random.default_rng(seed), n, attempts=30)
    return _POOLS[key]


def default_gain_ranges(robot_name: str, span: float = 2.0) -> dict:
    """Per-axis (low, high) of each gain, centred on the robot's tuned fixed gains g so that
    the action 0 is the fixed baseline: K_P and K_I from g/span to g span (log scale: level 0
    is g), K_D from 0 to 2 max(g, 0.05) (linear: level 0 is max(g, 0.05)). Equal levels
    satisfy every ordering of f_G, so the baseline is not penalized. The span bounds how far
    exploration can push the loop: with a span of 3, training episodes averaged -60 to -110
    per step against the baseline's -16 (randomized twin), most of it unstable episodes.
    Robots without tuned baselines use the default arm's."""
    if not span >= 1:
        raise ValueError(f"gain span must be >= 1, got {span!r}")
    g = np.asarray(BASELINES.get(robot_name, BASELINES["default"])["fixed"], dtype=float)
    kp, ki, kd = g[0:3], g[3:6], g[6:9]
    return {"kp": (kp / span, span * kp), "ki": (ki / span, span * ki), "kd": (np.zeros(3), 2 * np.maximum(kd, 0.05))}


def ordering_violations(levels: dict) -> int:
    """f_G of eq. 12: per axis, how many of K_P <= K_I, K_P <= K_D, K_I <= K_D are violated.
    ``levels``: {"kp": (3,), "ki": (3,), "kd": (3,)} of the values compared."""
    p, i, d = (np.asarray(levels[k], dtype=float) for k in GAIN_KINDS)
    return int(np.sum(p > i) + np.sum(p > d) + np.sum(i > d))


class MTJGainTuningEnv(gym.Env):
    """Gain tuning of the MTJ controller (Maghooli et al., section 3): the agent observes the
    tip, its error and the tensions (eq. 13) and sets the nine gains (eq. 14) for the next
    control period, in which ``tdcr_twin.control.MTJController`` computes the tensions.

    **Action** (9,), Box [-1, 1], float32: the levels of K_P x, y, z, K_I x, y, z, K_D x, y,
    z. Level a maps to the gain range (low, high) of that gain and axis: on a log scale
    low (high / low) ** ((a + 1) / 2) when ``log_scale`` and low > 0, else linearly.
    Default ranges: ``default_gain_ranges`` (centred on the robot's tuned fixed gains: the
    action 0 is the fixed baseline's K_P and K_I, and its K_D where that is at least 0.05).

    With ``action_map="log_residual"`` the level a is a factor on the baseline gain g instead:
    (g + o) 10 ** (``gain_decades`` / 2 a) - o, at least 0 (``control.drl.gains_from_residual``;
    o = ``kd_offset_s`` for K_D, 0 for K_P and K_I, so that a zero K_D moves on a log scale
    too): a = 0 is the baseline, the default 2 decades span /10 to x10. The baseline is that of
    ``law``: the paper law's tuned fixed gains, or the compliance law's for the plant
    (``control.baselines.compliance_gains``; the twin's for ``plant="mixed"``). With
    ``max_level_step`` s the action is a target: the applied levels move towards it by at most
    s a period (from 0 at the start of the episode), and are appended to the observation (9,),
    so that exploration noise cannot throw the gains across their range from one period to the
    next.

    ``actor_config`` (what an exported actor carries) holds, with the training paths, the
    envelope of the states the agent trains in: tensions up to ``benchmark.MAX_PATH_TENSION_N``
    (every training path is reachable within it) and errors up to ``error_bound_m``
    (episodes end beyond). ``DRLGainTuner`` sets the baseline gains outside it.

    **Observation** (12,), float32 (eq. 13, scaled; ``observation="paper"``):

    | index | quantity | scaling |
    |---|---|---|
    | 0-2 | tip x, y, z [m] (the measurement, with camera noise and delay if set) | / arm length, in [-1, 1] |
    | 3-5 | error e = reference of the next period - tip [m] | / ``error_unit_m``, clipped to [-10, 10] |
    | 6-11 | tendon tensions T1..T6 [N] applied in the last period | / working limit, in [0, 1] |

    The working limit (147 N) puts the tensions of a tracking run (1-40 N) at 0.007-0.3:
    ``observation="scaled"`` divides them by ``tension_unit_n`` (10 N) instead, clipped to
    [0, limit / unit]; ``"scaled+error_rate"`` appends the error rate (3,) (reference velocity
    minus the controller's tip velocity estimate, the fuzzy tuner's second input) /
    ``error_rate_unit_m_s`` (0.1 m/s), clipped to [-10, 10]: (15,). ``"scaled+history"`` appends
    what identifies the plant (``control.drl.StateHistory``): ``history_steps`` samples,
    ``history_stride`` periods apart, of the error, the tip's motion and the tension change over
    each stride (errors and motions / ``error_unit_m``, tension changes / ``tension_unit_n``,
    clipped to [-10, 10]): (12 + ``history_steps`` * 12,), 60 at the default 4 samples 5 periods
    apart (0.2 s at 10 ms: the camera delays of the family, 0-150 ms, fit in it).

    **Reward** (eq. 12): r = -(SSE / error_unit_m^2 + ``order_weight`` * f_G), SSE the squared
    tip error [m^2] after the period (``reward="abs"``: the error norm / error_unit_m instead of
    its square, so that a run's millimetres are not drowned by the cost of the rare failure:
    with the square a 1 mm error costs 1/10,000 of a termination's 20 steps at a 0.1 m bound), f_G the violated orderings K_P <= K_I, K_P <= K_D,
    K_I <= K_D per axis. ``ordering="levels"`` (default with ``action_map="levels"``; ``"off"`` is the default with
    ``"log_residual"``) compares the action levels (the
    gains' positions within their ranges: raw gains of this arm differ by three orders of
    magnitude, K_I ~ 100 and K_D ~ 0.1, so the paper's ordering of raw gains would forbid
    every useful gain set), ``"raw"`` the gains themselves, ``"off"`` drops the term. On a
    termination the reward also carries the tracking cost of an error at the bound for
    every step left, up to ``termination_steps`` (20): at least the discounted cost of
    staying at the bound forever for gamma <= 0.95, so ending early never pays (with
    ``ordering="raw"`` the order cost, unavoidable there, is not in it: ending early can then
    pay). ``info`` holds
    every term: ``reward_tracking + reward_order + reward_termination == reward``.

    **Episode** (``reference="moves"``, section 3.2): at reset the plant starts straight, random initial tensions in
    [floor, ``initial_tension_max_n``] are held for 0.5 s, the controller then holds the tip
    reached for 0.5 s with the action-0 gains (as the evaluation's pre-roll), and the reference is
    ``trajectories.random_moves`` from the tip reached: ``n_moves`` minimum-jerk moves of
    ``move_s`` (a range: drawn per episode) between random one-plane bends, each with a 0.5 s
    dwell. **Terminated** when the error norm exceeds ``error_bound_m``, a tension stays at the
    working limit for ``saturation_steps`` periods, or a non-finite number appears (policy or
    plant; a NaN action raises ``ValueError`` instead, the caller's bug). **Truncated** when
    the reference path ends.

    With ``reference="training"`` the reference is one of ``n_paths`` paths of the training
    path generator (``training_pool``: ``benchmark.training_paths`` with ``paths_seed``; moves
    through workspace targets with and without ripples, loops on the workspace shell), drawn
    per episode, from a random start time when it is longer than ``episode_s`` (None: whole
    paths), reached in a pre-roll with the action-0 gains (until within 1 mm, at most
    ``preroll_s``) after the initial tensions' 0.5 s.

    **Domain randomization** (``randomize=True``, twin only): at every reset tendon friction
    and joint damping (and stiffness and disk mass, as ``ranges`` says; narrow them to a
    point to switch one off) are drawn with ``np_random``; ``noise_range_m`` and
    ``delay_range_steps`` draw camera noise and delay per episode on either plant. The PCC
    plant is quasi-static: friction and damping do not exist there. ``gain_scale`` (low, high)
    draws a factor per episode, log-uniformly, that multiplies every gain the agent sets (the
    pre-roll keeps the baseline's): a plant that much more compliant than the one the gains
    are for, unseen by the agent, so that what it learns keeps a gain margin as the baselines
    were tuned with (``tune_compliance.GAIN_MARGIN``, 1.5). ``info["gains"]`` are the applied ones.

    Arguments: ``robot`` (preset name, TOML path or Robot), ``plant`` "twin" | "pcc" | "mixed"
    (each episode on the randomized twin or the PCC plant, even odds),
    ``randomize``, ``ranges`` (RandomizationRanges), ``gain_ranges`` (as
    ``default_gain_ranges`` with ``gain_span``, 2), ``log_scale``, ``ordering``, ``order_weight`` (10, the
    paper's), ``error_unit_m`` (0.01), ``error_bound_m`` (0.1), ``saturation_steps`` (20),
    ``n_moves`` (2), ``move_s`` ((1.0, 2.0)), ``initial_tension_max_n`` (5.0),
    ``noise_range_m`` ((0, 0)), ``delay_range_steps`` ((0, 0)), ``termination_steps`` (20),
    ``ripple_m`` ((0, 0): off) and ``ripple_rad_s`` ((5, 20)): a sinusoidal ripple of drawn
    amplitude and rate along a random horizontal direction added to the moves (fast content
    like eq. 15's, ``trajectories.with_ripple``), ``mtj_params`` (the
    baselines' of ``law``), ``law`` "paper" | "compliance", ``action_map`` "levels" |
    "log_residual" (the compliance law needs the latter), ``gain_decades`` (2), ``kd_offset_s``
    (0.01), ``observation``, ``tension_unit_n``, ``error_rate_unit_m_s``, ``reference``,
    ``n_paths`` (16), ``paths_seed`` (0), ``episode_s``, ``preroll_s`` (10), ``law_params`` "generic"
    (the law as the baselines run it, ``compliance_params()``) | "installed" (the compliance law
    with the arm's installed fixed baseline's tuned parameters for the plant: its period, tendon
    damping, friction compensation; the loop the residual's baseline gains were tuned in; the
    actor file carries them as ``mtj_params``), ``render_mode`` None | "rgb_array" (twin only; ``cam_iso``, 480x360).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, robot: str | Robot = "default", plant: str = "twin", *, randomize: bool = True,
                 ranges: RandomizationRanges | None = None, gain_ranges: dict | None = None, log_scale: bool = True,
                 ordering: str | None = None, order_weight: float = 10.0, error_unit_m: float = 0.01,
                 error_bound_m: float = 0.1, saturation_steps: int = 20, n_moves: int = 2,
                 move_s: tuple[float, float] = (1.0, 2.0), initial_tension_max_n: float = 5.0,
                 noise_range_m: tuple[float, float] = (0.0, 0.0), delay_range_steps: tuple[int, int] = (0, 0),
                 termination_steps: int = 20, gain_span: float = 2.0, mtj_params: MTJParams | None = None,
                 ripple_m: tuple[float, float] = (0.0, 0.0), ripple_rad_s: tuple[float, float] = (5.0, 20.0),
                 law: str = "paper", action_map: str = "levels", gain_decades: float = 2.0, kd_offset_s: float = 0.01,
                 observation: str = "paper", tension_unit_n: float = 10.0, error_rate_unit_m_s: float = 0.1,
                 reference: str = "moves", n_paths: int = 16, paths_seed: int = 0, episode_s: float | None = None,
                 preroll_s: float = 10.0, max_level_step: float | None = None, reward: str = "sse",
                 gain_scale: tuple[float, float] = (1.0, 1.0), history_steps: int = 4, history_stride: int = 5,
                 law_params: str = "generic", render_mode: str | None = None):
        self.robot = robot if isinstance(robot, Robot) else load(robot)
        choices = (("law", law, ("paper", "compliance")), ("action_map", action_map, ("levels", "log_residual")),
                   ("observation", observation, OBSERVATIONS), ("reference", reference, REFERENCES),
                   ("reward", reward, ("sse", "abs")), ("law_params", law_params, ("generic", "installed")))
        for name, value, allowed in choices:
            if value not in allowed:
                raise ValueError(f"{name} must be one of {list(allowed)}, got {value!r}")
        if law == "compliance" and action_map != "log_residual":
            raise ValueError("the compliance law's gains have no level ranges: use action_map='log_residual'")
        for name, v in (("gain_decades", gain_decades), ("kd_offset_s", kd_offset_s), ("tension_unit_n", tension_unit_n),
                        ("error_rate_unit_m_s", error_rate_unit_m_s), ("preroll_s", preroll_s)):
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if not (isinstance(n_paths, int) and n_paths >= 1) or not isinstance(paths_seed, int):
            raise ValueError(f"n_paths must be an integer >= 1 and paths_seed an integer, got {n_paths!r}, {paths_seed!r}")
        if episode_s is not None and not (np.isfinite(episode_s) and episode_s > 0):
            raise ValueError(f"episode_s must be None or a number > 0, got {episode_s!r}")
        if max_level_step is not None:
            if action_map != "log_residual":
                raise ValueError("max_level_step applies to action_map='log_residual' only")
            if not (isinstance(max_level_step, (int, float)) and 0 < max_level_step <= 2):
                raise ValueError(f"max_level_step must be None or a number in (0, 2], got {max_level_step!r}")
        self.max_level_step = None if max_level_step is None else float(max_level_step)
        try:
            lo_hi = np.asarray(gain_scale, dtype=float)
        except (TypeError, ValueError):
            lo_hi = np.array([np.nan])
        if not (lo_hi.shape == (2,) and np.all(np.isfinite(lo_hi)) and 0 < lo_hi[0] <= lo_hi[1]):
            raise ValueError(f"gain_scale must be (low, high) with 0 < low <= high, got {gain_scale!r}")
        self.gain_scale_range, self.gain_scale = (float(lo_hi[0]), float(lo_hi[1])), 1.0
        self.level = np.zeros(9)
        self.law, self.action_map, self.gain_decades = law, action_map, float(gain_decades)
        self.reward_kind = reward
        self.observation_kind, self.reference_kind = observation, reference
        self.history = (StateHistory(history_steps, history_stride, self.robot.n_tendons)
                        if observation == "scaled+history" else None)
        self.n_paths, self.paths_seed, self.episode_s, self.preroll_s = n_paths, paths_seed, episode_s, float(preroll_s)
        if plant not in ("twin", "pcc", "mixed"):
            raise ValueError(f"plant must be 'twin', 'pcc' or 'mixed', got {plant!r}")
        if ordering is None:  # the paper's term for the level map; a residual has no ordering to keep
            ordering = "levels" if action_map == "levels" else "off"
        if ordering not in ("levels", "raw", "off"):
            raise ValueError(f"ordering must be 'levels', 'raw' or 'off', got {ordering!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if render_mode is not None and plant != "twin":
            raise ValueError("render_mode='rgb_array' needs plant='twin' (the PCC plant has no scene)")
        for name, v in (("order_weight", order_weight), ("error_unit_m", error_unit_m),
                        ("error_bound_m", error_bound_m), ("initial_tension_max_n", initial_tension_max_n)):
            if not (np.isfinite(v) and v >= 0) or (name in ("error_unit_m", "error_bound_m") and v == 0):
                raise ValueError(f"{name} must be a finite number > 0 (>= 0 for weights), got {v!r}")
        if not (isinstance(saturation_steps, int) and saturation_steps >= 1):
            raise ValueError(f"saturation_steps must be an integer >= 1, got {saturation_steps!r}")
        if not (isinstance(termination_steps, int) and termination_steps >= 0):
            raise ValueError(f"termination_steps must be an integer >= 0, got {termination_steps!r}")
        self.termination_steps = termination_steps
        if not (0 <= ripple_m[0] <= ripple_m[1] and 0 <= ripple_rad_s[0] <= ripple_rad_s[1]):
            raise ValueError(f"ripple_m and ripple_rad_s must be (low, high) with 0 <= low <= high, "
                             f"got {ripple_m!r}, {ripple_rad_s!r}")
        self.ripple_m, self.ripple_rad_s = tuple(ripple_m), tuple(ripple_rad_s)
        if not (isinstance(n_moves, int) and n_moves >= 1):
            raise ValueError(f"n_moves must be an integer >= 1, got {n_moves!r}")
        if not (0 < move_s[0] <= move_s[1]):
            raise ValueError(f"move_s must be (low, high) with 0 < low <= high, got {move_s!r}")
        if not (0 <= noise_range_m[0] <= noise_range_m[1]) or not (0 <= delay_range_steps[0] <= delay_range_steps[1]):
            raise ValueError("noise_range_m and delay_range_steps must be (low, high) with 0 <= low <= high")
        self.plant_name, self.randomize_physics = plant, bool(randomize)
        self.ranges = RandomizationRanges() if ranges is None else ranges
        self.log_scale, self.ordering, self.order_weight = bool(log_scale), ordering, float(order_weight)
        self.error_unit_m, self.error_bound_m = float(error_unit_m), float(error_bound_m)
        self.saturation_steps, self.n_moves, self.move_s = saturation_steps, n_moves, tuple(move_s)
        self.initial_tension_max_n = float(initial_tension_max_n)
        self.noise_range_m, self.delay_range_steps = tuple(noise_range_m), tuple(delay_range_steps)
        if law_params == "installed" and (law != "compliance" or mtj_params is not None):
            raise ValueError("law_params='installed' needs law='compliance' and no mtj_params")
        if mtj_params is None and law_params == "installed":  # the loop the fixed baseline runs
            mtj_params = compliance_params(**compliance_tuned_params(self.robot.name, "pcc" if plant == "pcc" else "twin"))
        elif mtj_params is None:
            mtj_params = baseline_params() if law == "paper" else compliance_params()
        if mtj_params.law != law:
            raise ValueError(f"mtj_params run the {mtj_params.law!r} law, the environment's law is {law!r}")
        self.params = mtj_params
        self.render_mode = render_mode
        if action_map == "levels":
            self._set_gain_ranges(default_gain_ranges(self.robot.name, gain_span) if gain_ranges is None else gain_ranges)
        else:
            if gain_ranges is not None:
                raise ValueError("gain_ranges apply to action_map='levels' only")
            if law == "paper":
                base = np.asarray(BASELINES.get(self.robot.name, BASELINES["default"])["fixed"], dtype=float)
            else:
                base = compliance_gains(self.robot.name, "pcc" if plant == "pcc" else "twin").as_vector()
            self.gain_base = base
            self.gain_offset = np.r_[np.zeros(6), np.full(3, float(kd_offset_s))]

        n = self.robot.n_tendons
        self.action_space = spaces.Box(-1.0, 1.0, shape=(9,), dtype=np.float32)
        # Observation = clip(agent state * scale): the one definition, also exported with the actor.
        limit = self.robot.tendons.working_limit_n
        t_unit = limit if observation == "paper" else float(tension_unit_n)
        self._obs_scale = np.concatenate([np.full(3, 1 / self.robot.total_length_m), np.full(3, 1 / self.error_unit_m),
                                          np.full(n, 1 / t_unit)])
        self._obs_clip = (np.concatenate([np.full(3, -1.0), np.full(3, -10.0), np.zeros(n)]),
                          np.concatenate([np.full(3, 1.0), np.full(3, 10.0), np.full(n, limit / t_unit)]))
        if observation == "scaled+error_rate":
            self._obs_scale = np.r_[self._obs_scale, np.full(3, 1 / float(error_rate_unit_m_s))]
            self._obs_clip = (np.r_[self._obs_clip[0], np.full(3, -10.0)], np.r_[self._obs_clip[1], np.full(3, 10.0)])
        if self.history is not None:
            h_scale, h_low, h_high = self.history.scale(self.error_unit_m, float(tension_unit_n))
            self._obs_scale = np.r_[self._obs_scale, h_scale]
            self._obs_clip = (np.r_[self._obs_clip[0], h_low], np.r_[self._obs_clip[1], h_high])
        if self.max_level_step is not None:  # the applied levels are part of the state
            self._obs_scale = np.r_[self._obs_scale, np.ones(9)]
            self._obs_clip = (np.r_[self._obs_clip[0], -np.ones(9)], np.r_[self._obs_clip[1], np.ones(9)])
        self.observation_space = spaces.Box(*(c.astype(np.float32) for c in self._obs_clip), dtype=np.float32)
        self.controller = MTJController(self.robot, self.params)
        self._twin = None
        if plant in ("twin", "mixed"):
            from ..sim.model import ModelOptions
            from ..sim.twin import Twin

            # the twin's timestep divides the control period (10 ms: 10 ms, 50 ms: 12.5 ms)
            self._twin = Twin(self.robot, ModelOptions().for_period(self.params.dt_s), scene=render_mode is not None)
        self._renderer = None
        self.plant = None
        self.traj = None

    # --- gains ------------------------------------------------------------------------------
    def _set_gain_ranges(self, gain_ranges: dict) -> None:
        missing = set(GAIN_KINDS) - set(gain_ranges)
        if missing:
            raise ValueError(f"gain_ranges needs kp, ki and kd; missing {sorted(missing)}")
        lo, hi = [], []
        for k in GAIN_KINDS:
            a, b = (np.broadcast_to(np.asarray(v, dtype=float), (3,)).copy() for v in gain_ranges[k])
            if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b)) and np.all(a >= 0) and np.all(a <= b)):
                raise ValueError(f"range of {k} must be 0 <= low <= high per axis, got {gain_ranges[k]!r}")
            lo.append(a)
            hi.append(b)
        self.gain_low, self.gain_high = np.concatenate(lo), np.concatenate(hi)
        self._log = self.log_scale & (self.gain_low > 0)

    def gains_from_action(self, action) -> Gains:
        """Action levels (9,) in [-1, 1] -> the nine gains (clipped to the box first)."""
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape != (9,):
            raise ValueError(f"action must have 9 entries, got shape {np.shape(action)}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {a}")
        if self.action_map == "log_residual":
            return gains_from_residual(a, self.gain_base, self.gain_decades, self.gain_offset)
        return gains_from_levels(a, self.gain_low, self.gain_high, self._log)

    def actor_config(self) -> dict:
        """What ``control.drl.DRLGainTuner`` needs to turn an agent state into this
        environment's observation and an action into gains."""
        cfg = {"obs_scale": self._obs_scale.tolist(), "obs_clip": np.column_stack(self._obs_clip).tolist(),
               "robot": self.robot.name, "dt_s": self.params.dt_s, "law": self.law, "action_map": self.action_map,
               "mtj_params": law_overrides(self.params),
               "inputs": "state+error_rate" if self.observation_kind == "scaled+error_rate" else "state",
               "plant": self.plant_name}
        if self.history is not None:
            cfg["history"] = {"steps": self.history.steps, "stride": self.history.stride}
        if self.reference_kind == "training":  # the states it trains in: the paths' tensions, errors within the bound
            from ..tasks.benchmark import MAX_PATH_TENSION_N

            cfg["envelope"] = {"tension_max_n": MAX_PATH_TENSION_N, "error_max_m": self.error_bound_m}
        if self.action_map == "levels":
            cfg.update(gain_low=self.gain_low.tolist(), gain_high=self.gain_high.tolist(), gain_log=self._log.tolist())
        else:
            cfg.update(gain_base=self.gain_base.tolist(), gain_offset=self.gain_offset.tolist(),
                       gain_decades=self.gain_decades, max_level_step=self.max_level_step)
        return cfg

    # --- episode ----------------------------------------------------------------------------
    def _observation(self, m, error) -> np.ndarray:
        state = obs = agent_state(m.tip_m, error, m.tensions_n)
        if self.observation_kind == "scaled+error_rate":
            ref_vel = self.traj.sample([self._time(min(self.k + 1, self.n_steps))])[1][0]
            obs = np.r_[obs, ref_vel - self.controller.velocity]
        if self.history is not None:  # one call a period (reset, then each step): the history advances
            obs = np.r_[obs, self.history.push(state)]
        if self.max_level_step is not None:
            obs = np.r_[obs, self.level]
        return np.clip(obs * self._obs_scale, *self._obs_clip).astype(np.float32)

    def _time(self, k: int) -> float:
        """Path time of control period ``k`` of the episode."""
        return self.t0 + k * self.params.dt_s

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        noise = float(rng.uniform(*self.noise_range_m)) if self.noise_range_m[1] > 0 else 0.0
        delay = int(rng.integers(self.delay_range_steps[0], self.delay_range_steps[1] + 1))
        cam_rng = np.random.default_rng(rng.integers(2**63))
        camera = CameraModel(latency_s=delay * self.params.dt_s, noise_m=noise)  # delay: whole periods
        draw = {}
        plant = self.plant_name
        if plant == "mixed":  # a coin per episode: the randomized twin or the quasi-static PCC plant
            plant = "twin" if rng.random() < 0.5 else "pcc"
        if plant == "twin":
            if self.randomize_physics:
                draw = self._twin.randomize(rng, self.ranges)
                draw["tendon_friction_n"] = draw["tendon_friction_n"].tolist()
            else:
                self._twin.nominal()
            self.plant = TwinPlant(self._twin, dt_s=self.params.dt_s, camera=camera, rng=cam_rng)
        else:
            self.plant = PCCPlant(self.robot, dt_s=self.params.dt_s, camera=camera, rng=cam_rng)
        floor = self.params.floor_n
        T0 = rng.uniform(floor, max(floor, self.initial_tension_max_n), self.robot.n_tendons)
        m = self.plant.reset()
        for _ in range(int(round(0.5 / self.params.dt_s))):
            m = self.plant.apply(T0)
        # Warm-up as the evaluation's pre-roll: 0.5 s of the controller, with the baseline gains,
        # holding the tip reached (or, with the training paths, reaching the path's start), so the
        # first step does not start from an empty integral.
        self.controller.reset()
        base = self.gains_from_action(np.zeros(9))
        dt = self.params.dt_s
        self.t0, move, path_name = 0.0, 0.0, ""
        if self.reference_kind == "training":
            pool = training_pool(self.robot, self.n_paths, self.paths_seed)
            self.traj = pool[int(rng.integers(len(pool)))]
            path_name = self.traj.name
            span = self.traj.duration_s if self.episode_s is None else min(self.episode_s, self.traj.duration_s)
            self.t0 = float(np.round(rng.uniform(0.0, self.traj.duration_s - span) / dt) * dt)
            start = self.traj.position([self.t0])[0]
            for _ in range(int(round(self.preroll_s / dt))):
                m = self.plant.apply(self.controller.step(m.tip_m, m.tendon_lengths_m, start, np.zeros(3), base,
                                                            m.tip_age_s))
                if np.linalg.norm(self.plant.true_tip_m - start) < 1e-3:
                    break
            self.n_steps = int(round(span / dt))
        else:
            hold = m.tip_m.copy()
            for _ in range(int(round(0.5 / dt))):
                m = self.plant.apply(self.controller.step(m.tip_m, m.tendon_lengths_m, hold, np.zeros(3), base,
                                                            m.tip_age_s))
            move = float(rng.uniform(*self.move_s))
            self.traj = random_moves(self.robot, rng, self.n_moves, move_s=move, start_m=self.plant.true_tip_m)
        ripple = (0.0, 0.0)
        if self.reference_kind == "moves" and self.ripple_m[1] > 0:
            ripple = (float(rng.uniform(*self.ripple_m)), float(rng.uniform(*self.ripple_rad_s)))
            theta = rng.uniform(-np.pi, np.pi)
            self.traj = with_ripple(self.traj, ripple[0], ripple[1], [np.cos(theta), np.sin(theta), 0.0])
        if self.reference_kind == "moves":
            self.n_steps = int(round(self.traj.duration_s / dt))
        self.k, self.saturated_for, self.m = 0, 0, m
        self.level = np.zeros(9)
        if self.history is not None:
            self.history.reset()
        lo, hi = self.gain_scale_range  # the episode's plant compliance relative to the one the map is built on
        self.gain_scale = float(np.exp(rng.uniform(np.log(lo), np.log(hi)))) if hi > lo else lo
        self.reference = self.traj.position([self.t0])[0]
        error = self._next_reference() - m.tip_m
        info = {"plant": plant, "randomization": draw, "noise_m": noise, "delay_steps": delay, "move_s": move,
                "initial_tensions_n": T0, "duration_s": self.n_steps * dt, "ripple": ripple, "path": path_name,
                "start_s": self.t0, "gain_scale": self.gain_scale}
        if self._renderer is not None:
            self._renderer.trace.clear()
        return self._observation(m, error), info

    def _next_reference(self) -> np.ndarray:
        """The reference of the next control period: the error the next gains act on (as
        ``evaluation.track`` gives its tuners)."""
        return self.traj.position([self._time(min(self.k + 1, self.n_steps))])[0]

    def step(self, action):
        if self.plant is None:
            raise RuntimeError("call reset() before step()")
        if self.max_level_step is None:
            gains = self.gains_from_action(action)
        else:  # the applied levels follow the action at a bounded rate
            self.gains_from_action(action)  # checks shape and finiteness
            target = np.clip(np.asarray(action, dtype=float).reshape(-1), -1, 1)
            self.level = self.level + np.clip(target - self.level, -self.max_level_step, self.max_level_step)
            gains = self.gains_from_action(self.level)
        if self.gain_scale != 1.0:
            gains = gains.scaled(self.gain_scale)
        self.k += 1
        ref, ref_vel = self.traj.sample([self._time(self.k)])
        ref, ref_vel = ref[0], ref_vel[0]
        m = self.m
        T = self.controller.step(m.tip_m, m.tendon_lengths_m, ref, ref_vel, gains, m.tip_age_s)
        finite = True
        try:
            m = self.plant.apply(T)
        except Exception as exc:  # the plant failed (statics did not converge, NaN state)
            finite, err_text = False, f"{type(exc).__name__}: {exc}"
        if finite:
            finite = bool(np.all(np.isfinite(m.tip_m)) and np.all(np.isfinite(m.tendon_lengths_m)))
            err_text = "non-finite plant state" if not finite else ""
        true_error = (ref - self.plant.true_tip_m) if finite else np.full(3, np.nan)
        self.reference = ref
        if finite:
            self.m = m
        error = self._next_reference() - self.m.tip_m
        sse = float(np.sum(true_error**2)) if finite else np.inf
        if self.ordering == "levels":
            a = np.clip(np.asarray(action, dtype=float).reshape(-1), -1, 1)
            f_g = ordering_violations({"kp": a[0:3], "ki": a[3:6], "kd": a[6:9]})
        elif self.ordering == "raw":
            f_g = ordering_violations({"kp": gains.kp, "ki": gains.ki, "kd": gains.kd})
        else:
            f_g = 0
        self.saturated_for = self.saturated_for + 1 if np.any(T >= self.robot.tendons.working_limit_n - 1e-9) else 0
        reason = ""
        if not finite:
            reason = err_text
        elif np.sqrt(sse) > self.error_bound_m:
            reason = f"tip error {np.sqrt(sse) * 1e3:.0f} mm beyond the bound"
        elif self.saturated_for >= self.saturation_steps:
            reason = f"a tension at the working limit for {self.saturated_for} periods"
        terminated = bool(reason)
        truncated = (not terminated) and self.k >= self.n_steps
        if self.reward_kind == "sse":
            bound_cost = (self.error_bound_m / self.error_unit_m) ** 2
            r_track = -(min(sse, self.error_bound_m**2) / self.error_unit_m**2) if finite else -bound_cost
        else:
            bound_cost = self.error_bound_m / self.error_unit_m
            r_track = -(min(np.sqrt(sse), self.error_bound_m) / self.error_unit_m) if finite else -bound_cost
        r_order = -self.order_weight * f_g
        r_term = -bound_cost * min(max(0, self.n_steps - self.k), self.termination_steps) if terminated else 0.0
        reward = r_track + r_order + r_term
        info = {"sse_m2": sse, "f_g": f_g, "reward_tracking": r_track, "reward_order": r_order,
                "reward_termination": r_term, "error_m": true_error, "gains": gains.as_vector(),
                "tensions_n": T, "reference_m": ref, "termination": reason}
        return self._observation(self.m, error), float(reward), terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            from ..sim.render import FrameRenderer

            self._renderer = FrameRenderer(self._twin, camera="cam_iso", width=480, height=360)
        path = self.traj.position(np.linspace(0, self.traj.duration_s, 200)) if self.traj is not None else None
        return self._renderer.render(reference=path, target=self.reference, caption="MTJ gains from the agent")

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
