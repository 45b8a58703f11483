"""The MuJoCo digital twin: a physics wrapper with one small named reader per quantity.

    twin = Twin(preset("default"))
    twin.set_tensions([12, 0, 0, 0, 0, 0])
    twin.settle()
    twin.tip_position()        # (3,) [m], a copy

Built on dm_control's ``mujoco.Physics`` for named access to model and data; the inner
stepping loop calls MuJoCo directly. Domain randomization scales the joint damping and
bending stiffness, sets the Coulomb friction loss of the tendons and scales the disk
masses, drawn from an explicit ``numpy.random.Generator``; ``nominal()`` restores.

Tendon friction is MuJoCo's ``frictionloss``, a soft constraint: it resists and slows the
motion (most visibly in the first half second after a change), but the arm then creeps to
the frictionless equilibrium, so it adds no hysteresis to settled shapes. Stiffer friction
impedance (solimpfriction near 1) made the chain oscillate at this timestep; a hysteresis
model is left to system identification against measured data.
"""

from __future__ import annotations

import re
import tempfile
from dataclasses import dataclass, fields
from pathlib import Path

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco

from ..robot import Robot
from .model import ModelOptions, model_xml, scene_xml

__all__ = ["RandomizationRanges", "SettleResult", "Twin", "TwinStructureError"]


class TwinStructureError(ValueError):
    """A model file lacks the elements a Twin needs; the message lists them."""


@dataclass(frozen=True)
class RandomizationRanges:
    """Uniform ranges (low, high) of the randomized physical parameters.

    damping_scale: factor on every joint's damping [-].
    tendon_friction_n: Coulomb friction loss of each tendon [N], drawn per tendon.
    stiffness_scale: factor on the bending stiffness of every joint (one draw) [-].
    disk_mass_scale: factor on the mass and inertia of every disk (one draw) [-].
    """

    damping_scale: tuple[float, float] = (0.5, 2.0)
    tendon_friction_n: tuple[float, float] = (0.0, 2.0)
    stiffness_scale: tuple[float, float] = (0.9, 1.1)
    disk_mass_scale: tuple[float, float] = (0.9, 1.1)

    def __post_init__(self):
        for f in fields(self):
            lo, hi = getattr(self, f.name)
            if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
                raise ValueError(f"{f.name} must be a (low, high) pair with low <= high, got {(lo, hi)}")
            if lo < 0 or (f.name.endswith("scale") and lo <= 0):
                raise ValueError(f"{f.name} must be positive, got {(lo, hi)}")

    @classmethod
    def from_dict(cls, d: dict) -> "RandomizationRanges":
        unknown = set(d) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"unknown randomization key(s) {sorted(unknown)}; allowed: {[f.name for f in fields(cls)]}")
        for k, v in d.items():
            if not isinstance(v, (list, tuple)) or len(v) != 2:
                raise ValueError(f"{k} must be a [low, high] pair, got {v!r}")
        return cls(**{k: (float(v[0]), float(v[1])) for k, v in d.items()})

    def draw(self, rng: np.random.Generator, n_tendons: int) -> dict:
        """``Twin.set_parameters`` keywords drawn uniformly from these ranges with ``rng``
        (damping, stiffness, disk mass, then one friction per tendon: same state, same draw)."""
        if not isinstance(rng, np.random.Generator):
            raise TypeError("randomize needs a numpy.random.Generator (np.random.default_rng(seed))")
        return {
            "damping_scale": float(rng.uniform(*self.damping_scale)),
            "stiffness_scale": float(rng.uniform(*self.stiffness_scale)),
            "disk_mass_scale": float(rng.uniform(*self.disk_mass_scale)),
            "tendon_friction_n": rng.uniform(*self.tendon_friction_n, size=n_tendons),
        }

    @classmethod
    def from_toml(cls, path: str | Path) -> "RandomizationRanges":
        """Ranges from the [randomization] table of a TOML file (configs/randomization.toml)."""
        import tomllib

        with open(path, "rb") as f:
            data = tomllib.load(f)
        if "randomization" not in data:
            raise ValueError(f"{path}: no [randomization] table")
        return cls.from_dict(data["randomization"])


@dataclass(frozen=True)
class SettleResult:
    """converged: the speed fell below the tolerance; time_s: simulated time it took [s];
    steps: physics steps; max_speed: largest body speed at the end [m/s]."""

    converged: bool
    time_s: float
    steps: int
    max_speed: float


class Twin:
    """MuJoCo twin of a TDCR, from a robot description or a generated XML file.

    robot: a Robot (the model is generated with ``options``) or a path to a model XML
        written by ``tdcr_twin.sim.model`` (or a scene that includes one).
    scene: with a Robot, load it inside the rig of models/scene.xml (floor, lights and the
        cameras cam_xz, cam_yz, cam_iso) so that it can be rendered.
    """

    def __init__(self, robot: Robot | str | Path, options: ModelOptions = ModelOptions(), *, scene: bool = False):
        if isinstance(robot, Robot):
            self.robot: Robot | None = robot
            if scene:  # the arm inside the rig (floor, lights, cameras), for rendering
                with tempfile.TemporaryDirectory() as tmp:
                    Path(tmp, "tdcr.xml").write_text(model_xml(robot, options), encoding="utf-8")
                    Path(tmp, "scene.xml").write_text(scene_xml("tdcr.xml", robot.total_length_m), encoding="utf-8")
                    self.physics = dm_mujoco.Physics.from_xml_path(str(Path(tmp, "scene.xml")))
            else:
                self.physics = dm_mujoco.Physics.from_xml_string(model_xml(robot, options))
        else:
            self.robot = None
            path = Path(robot)
            if not path.exists():
                raise FileNotFoundError(f"model file {path} does not exist")
            try:
                self.physics = dm_mujoco.Physics.from_xml_path(str(path))
            except Exception as exc:  # MuJoCo's own parse error says where
                raise TwinStructureError(f"{path}: MuJoCo could not load it: {exc}") from exc
        self._m = self.physics.model.ptr
        self._d = self.physics.data.ptr
        self._index_elements()
        self._wrenches: dict = {}
        self.series_stiffness_n_m: float | None = None  # set by use_series_actuators
        self.payload_kg = 0.0  # on the tip (set_payload)
        self._nominal = {
            "dof_damping": self._m.dof_damping.copy(),
            "jnt_stiffness": self._m.jnt_stiffness.copy(),
            "tendon_frictionloss": self._m.tendon_frictionloss.copy(),
            "body_mass": self._m.body_mass.copy(),
            "body_inertia": self._m.body_inertia.copy(),
        }
        self.reset()

    # --- structure -------------------------------------------------------------------
    def _index_elements(self):
        m = self._m
        names = lambda objtype, n: [mujoco.mj_id2name(m, objtype, i) or "" for i in range(n)]  # noqa: E731
        tendons = names(mujoco.mjtObj.mjOBJ_TENDON, m.ntendon)
        bodies = names(mujoco.mjtObj.mjOBJ_BODY, m.nbody)
        sites = names(mujoco.mjtObj.mjOBJ_SITE, m.nsite)
        acts = names(mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu)
        n = sum(1 for t in tendons if re.fullmatch(r"tendon_\d+", t))
        disks = sorted((b for b in bodies if re.fullmatch(r"disk_s\d+_\d+", b)),
                       key=lambda b: tuple(int(x) for x in re.findall(r"\d+", b)))
        missing = []
        if n < 3:
            missing.append("spatial tendons tendon_1, tendon_2, ... (at least 3)")
        missing += [f"actuator tendon_{i}_motor" for i in range(1, n + 1) if f"tendon_{i}_motor" not in acts]
        missing += [f"tendon tendon_{i}" for i in range(1, n + 1) if f"tendon_{i}" not in tendons]
        if "tip" not in sites:
            missing.append("site tip")
        if "base" not in bodies:
            missing.append("body base")
        if not disks:
            missing.append("disk bodies disk_s1_01, ...")
        if missing:
            raise TwinStructureError("the model does not have the structure of a tdcr-twin arm; missing: "
                                     + ", ".join(missing))
        self.n_tendons = n
        self.tendon_ids = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, f"tendon_{i}")
                                    for i in range(1, n + 1)])
        self.actuator_ids = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"tendon_{i}_motor")
                                      for i in range(1, n + 1)])
        self.disk_names = ["base"] + disks
        self.disk_body_ids = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in self.disk_names])
        self.tip_site_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tip")
        self.ctrl_range = m.actuator_ctrlrange[self.actuator_ids].copy()
        self.home_key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")

    @property
    def timestep_s(self) -> float:
        return float(self._m.opt.timestep)

    @property
    def time_s(self) -> float:
        return float(self._d.time)

    # --- commands ----------------------------------------------------------------------
    def set_tensions(self, tensions_n) -> None:
        """Command tendon tensions (n_tendons,) [N], each within [0, working limit].

        NaN, a wrong shape, a negative tension or one above the working limit raise a
        ValueError: a twin that silently clamped would hide a controller's bug.
        """
        if self.series:
            raise RuntimeError("this twin's tendons are driven through series springs: use set_rest_lengths")
        T = np.asarray(tensions_n, dtype=float)
        if T.shape != (self.n_tendons,):
            raise ValueError(f"expected {self.n_tendons} tendon tensions, got shape {T.shape}")
        if not np.all(np.isfinite(T)):
            raise ValueError(f"tendon tensions must be finite, got {T}")
        lo, hi = self.ctrl_range[:, 0], self.ctrl_range[:, 1]
        if np.any(T < lo) or np.any(T > hi):
            raise ValueError(f"tendon tensions {T} N outside the working range [{lo.min():g}, {hi.max():g}] N")
        self._d.ctrl[self.actuator_ids] = T

    def use_series_actuators(self, stiffness_n_m: float, damping_n_s_m: float = 0.0) -> None:
        """Drive each tendon through a series spring instead of with a commanded tension, as
        a servo winding the tendon onto its pulley does: each tendon motor becomes a MuJoCo
        affine (position) actuator whose control is the spring's rest length L_rest [m]::

            T = clip(k (L - L_rest) + c dL/dt, 0, load-cell range)

        with L the tendon's length, k ``stiffness_n_m`` (tendon, spring and load cell in
        series) and c ``damping_n_s_m``; the clip makes a slack tendon push nothing. The
        tension is then physical: it follows from the servo's position and the arm's motion.
        Command with ``set_rest_lengths``; ``set_tensions`` is refused afterwards."""
        if not (np.isfinite(stiffness_n_m) and stiffness_n_m > 0):
            raise ValueError(f"stiffness_n_m must be a finite number > 0, got {stiffness_n_m!r}")
        if not (np.isfinite(damping_n_s_m) and damping_n_s_m >= 0):
            raise ValueError(f"damping_n_s_m must be a finite number >= 0, got {damping_n_s_m!r}")
        m, ids = self._m, self.actuator_ids
        k, c = float(stiffness_n_m), float(damping_n_s_m)
        # gear = -1: the actuator length is -L, its velocity -dL/dt (model.py).
        m.actuator_gaintype[ids] = mujoco.mjtGain.mjGAIN_FIXED
        m.actuator_gainprm[ids, 0] = -k
        m.actuator_biastype[ids] = mujoco.mjtBias.mjBIAS_AFFINE
        m.actuator_biasprm[ids, :3] = [0.0, -k, -c]
        m.actuator_ctrllimited[ids] = 0
        m.actuator_forcelimited[ids] = 1
        limit = self.robot.tendons.load_cell_range_n if self.robot is not None else 294.0
        m.actuator_forcerange[ids] = [0.0, limit]
        self.series_stiffness_n_m = k
        self.reset()

    @property
    def series(self) -> bool:
        """True once ``use_series_actuators`` was called."""
        return self.series_stiffness_n_m is not None

    def set_rest_lengths(self, lengths_m) -> None:
        """Series-spring rest lengths (n_tendons,) [m] (``use_series_actuators``): a tendon
        is in tension where its length exceeds it."""
        if not self.series:
            raise RuntimeError("set_rest_lengths needs use_series_actuators() first")
        L = np.asarray(lengths_m, dtype=float)
        if L.shape != (self.n_tendons,) or not np.all(np.isfinite(L)) or np.any(L <= 0):
            raise ValueError(f"expected {self.n_tendons} finite positive rest lengths, got {lengths_m!r}")
        self._d.ctrl[self.actuator_ids] = L

    def set_gravity(self, gravity_m_s2) -> None:
        """Gravity vector [m/s^2] in the base frame; (0, 0, 0) turns it off."""
        g = np.asarray(gravity_m_s2, dtype=float)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ValueError(f"gravity must be 3 finite numbers, got {gravity_m_s2!r}")
        self._m.opt.gravity[:] = g

    def set_wrench(self, body: str, force_n=(0.0, 0.0, 0.0), torque_nm=(0.0, 0.0, 0.0)) -> None:
        """A constant external force [N] and moment [N m], base frame, at the origin of ``body``
        (a disk's centre: 'disk_s2_10' is the tip disk). Zero force and moment remove it."""
        bid = mujoco.mj_name2id(self._m, mujoco.mjtObj.mjOBJ_BODY, body)
        if bid < 0:
            raise ValueError(f"no body named {body!r} in the model")
        if self._m.body_weldid[bid] == 0:
            raise ValueError(f"body {body!r} is fixed to the world: a wrench on it moves nothing")
        f, t = np.asarray(force_n, dtype=float), np.asarray(torque_nm, dtype=float)
        if f.shape != (3,) or t.shape != (3,) or not (np.all(np.isfinite(f)) and np.all(np.isfinite(t))):
            raise ValueError("force_n and torque_nm must be 3 finite numbers each")
        if np.any(f) or np.any(t):
            self._wrenches[bid] = (f, t)
        else:
            self._wrenches.pop(bid, None)
        self._apply_wrenches()

    def _apply_wrenches(self) -> None:
        # MuJoCo applies xfrc_applied at the body's centre of mass: shift the moment so the
        # force acts at the body origin instead (exact at rest, refreshed every chunk).
        self._d.xfrc_applied[:] = 0.0
        for bid, (f, t) in self._wrenches.items():
            arm = self._d.xpos[bid] - self._d.xipos[bid]
            self._d.xfrc_applied[bid, :3] = f
            self._d.xfrc_applied[bid, 3:] = t + np.cross(arm, f)

    def step(self, n: int = 1) -> None:
        """Advance the physics by n timesteps; raises if the state is no longer finite."""
        n = int(n)
        if self._wrenches:
            while n > 0:
                k = min(n, 10)
                mujoco.mj_step(self._m, self._d, nstep=k)
                self._apply_wrenches()
                n -= k
        else:
            mujoco.mj_step(self._m, self._d, nstep=n)
        if not np.isfinite(self._d.qacc).all():
            raise FloatingPointError(f"the simulation diverged at t = {self._d.time:.3f} s")
        self._stale = True

    @property
    def qpos(self) -> np.ndarray:
        """The joint positions (a copy): the whole pose, e.g. for a viewer twin (``show_pose``)."""
        return self._d.qpos.copy()

    def show_pose(self, qpos) -> None:
        """Put the bodies at ``qpos`` (a ``qpos`` of a twin of the same robot) without stepping:
        for a twin that only renders another's motion. Velocities are left as they are."""
        q = np.asarray(qpos, dtype=float)
        if q.shape != (self._m.nq,) or not np.all(np.isfinite(q)):
            raise ValueError(f"qpos must be {self._m.nq} finite numbers, got shape {q.shape}")
        self._d.qpos[:] = q
        self._stale = True

    def fresh_data(self):
        """The MjData with disk frames, tip and tendon lengths of the state just reached
        (mj_step leaves positions as they were before its last integration; brought up to date
        once, when read): for readers of the scene such as the renderers."""
        if self._stale:
            mujoco.mj_kinematics(self._m, self._d)
            mujoco.mj_comPos(self._m, self._d)
            mujoco.mj_tendon(self._m, self._d)
            self._stale = False
        return self._d

    def settle(self, *, tol_m_s: float = 1e-6, max_time_s: float = 30.0, chunk: int = 10) -> SettleResult:
        """Step until every disk moves slower than ``tol_m_s`` [m/s] (static equilibrium), for
        at most ``max_time_s`` of simulated time, checking every ``chunk`` steps."""
        if not (tol_m_s > 0 and np.isfinite(tol_m_s)):
            raise ValueError(f"tol_m_s must be a finite number > 0, got {tol_m_s!r}")
        if not (max_time_s > 0 and np.isfinite(max_time_s)):
            raise ValueError(f"max_time_s must be a finite number > 0, got {max_time_s!r}")
        if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
            raise ValueError(f"chunk must be an integer >= 1, got {chunk!r}")
        steps = 0
        t0 = self._d.time
        speed = np.inf
        while self._d.time - t0 < max_time_s:
            self.step(chunk)
            steps += chunk
            speed = self._max_speed()
            if speed < tol_m_s:
                return SettleResult(True, self._d.time - t0, steps, speed)
        return SettleResult(False, self._d.time - t0, steps, speed)

    def _max_speed(self) -> float:
        """Largest linear speed of a disk [m/s] (the disks carry the tendons and the tip)."""
        vel = np.zeros(6)
        best = 0.0
        for b in self.disk_body_ids[1:]:
            mujoco.mj_objectVelocity(self._m, self._d, mujoco.mjtObj.mjOBJ_BODY, b, vel, 0)
            best = max(best, float(np.linalg.norm(vel[3:])))
        return best

    def reset(self) -> None:
        """Back to the home keyframe (straight, no tension, no external wrench), time zero."""
        mujoco.mj_resetDataKeyframe(self._m, self._d, self.home_key)
        self._wrenches = {}
        mujoco.mj_forward(self._m, self._d)
        if self.series:  # springs at rest on the straight arm: no tension
            self._d.ctrl[self.actuator_ids] = self._d.ten_length[self.tendon_ids]
            mujoco.mj_forward(self._m, self._d)
        self._stale = False

    # --- readers (copies) ----------------------------------------------------------------
    def tip_position(self) -> np.ndarray:
        """(3,) tip position in the base frame [m]."""
        return self.fresh_data().site_xpos[self.tip_site_id].copy()

    def disk_positions(self) -> np.ndarray:
        """(n_disks + 1, 3) disk centres, base disk first [m]."""
        return self.fresh_data().xpos[self.disk_body_ids].copy()

    def disk_rotations(self) -> np.ndarray:
        """(n_disks + 1, 3, 3) disk frames in the base frame."""
        return self.fresh_data().xmat[self.disk_body_ids].reshape(-1, 3, 3).copy()

    def tendon_lengths(self) -> np.ndarray:
        """(n_tendons,) tendon lengths from the base disk to each end disk [m]."""
        return self.fresh_data().ten_length[self.tendon_ids].copy()

    def tendon_tensions(self) -> np.ndarray:
        """(n_tendons,) tensions the actuators applied in the last step [N] (as a load cell
        reads them; a new command shows after the next step)."""
        return self._d.actuator_force[self.actuator_ids].copy()

    # --- domain randomization -----------------------------------------------------------
    def randomize(self, rng: np.random.Generator, ranges: RandomizationRanges = RandomizationRanges()) -> dict:
        """Draw new physical parameters from ``ranges`` with ``rng``; returns what was drawn.

        Same generator state, same draw. Call ``nominal()`` to restore the model's values.
        """
        draw = ranges.draw(rng, self.n_tendons)
        self.set_parameters(**draw)
        return draw

    def set_parameters(self, *, damping_scale: float = 1.0, stiffness_scale: float = 1.0,
                       disk_mass_scale: float = 1.0, tendon_friction_n=0.0) -> None:
        """Set the randomized parameters to given values (relative to the nominal model; the
        friction per tendon [N], one number or one per tendon); the state is kept."""
        self.nominal()
        m, nom = self._m, self._nominal
        draw = {"damping_scale": damping_scale, "stiffness_scale": stiffness_scale,
                "disk_mass_scale": disk_mass_scale,
                "tendon_friction_n": np.broadcast_to(np.asarray(tendon_friction_n, dtype=float), (self.n_tendons,))}
        m.dof_damping[:] = nom["dof_damping"] * draw["damping_scale"]
        m.jnt_stiffness[:] = nom["jnt_stiffness"] * draw["stiffness_scale"]
        m.tendon_frictionloss[self.tendon_ids] = draw["tendon_friction_n"]
        disks = self.disk_body_ids[1:]
        m.body_mass[disks] = nom["body_mass"][disks] * draw["disk_mass_scale"]
        m.body_inertia[disks] = nom["body_inertia"][disks] * draw["disk_mass_scale"]
        m.body_mass[self.disk_body_ids[-1]] += self.payload_kg  # the payload is not a randomized parameter
        self._set_const()

    def set_payload(self, mass_kg: float) -> None:
        """Hang ``mass_kg`` [kg] on the tip (a point mass at the centre of the last disk: its
        mass grows, its inertia does not), in place of any payload before; the state is kept,
        so that a payload can arrive in the middle of a run. ``nominal()``, ``set_parameters``
        and ``randomize`` keep it."""
        v = float(mass_kg) if isinstance(mass_kg, (int, float, np.integer, np.floating)) and \
            not isinstance(mass_kg, bool) else float("nan")
        if not (np.isfinite(v) and v >= 0):
            raise ValueError(f"payload must be a finite mass >= 0 [kg], got {mass_kg!r}")
        self._m.body_mass[self.disk_body_ids[-1]] += v - self.payload_kg
        self.payload_kg = v
        self._set_const()

    def _set_const(self) -> None:
        """Recompute the model's derived constants after a parameter change, keeping the state
        (mj_setConst works on the data at qpos0)."""
        d = self._d
        saved = (d.qpos.copy(), d.qvel.copy(), d.act.copy(), d.ctrl.copy(), d.time)
        mujoco.mj_setConst(self._m, d)
        d.qpos[:], d.qvel[:], d.act[:], d.ctrl[:], d.time = saved
        mujoco.mj_forward(self._m, d)
        self._stale = False

    def nominal(self) -> None:
        """Restore the parameters the model was built with."""
        m, nom = self._m, self._nominal
        m.dof_damping[:] = nom["dof_damping"]
        m.jnt_stiffness[:] = nom["jnt_stiffness"]
        m.tendon_frictionloss[:] = nom["tendon_frictionloss"]
        m.body_mass[:] = nom["body_mass"]
        m.body_inertia[:] = nom["body_inertia"]
        m.body_mass[self.disk_body_ids[-1]] += self.payload_kg
        self._set_const()

    def parameters(self) -> dict:
        """Current values of the randomized parameters (copies)."""
        m = self._m
        return {
            "dof_damping": m.dof_damping.copy(),
            "jnt_stiffness": m.jnt_stiffness.copy(),
            "tendon_frictionloss": m.tendon_frictionloss[self.tendon_ids].copy(),
            "disk_mass": m.body_mass[self.disk_body_ids[1:]].copy(),
        }
