"""MuJoCo model of a TDCR, generated from its robot description with dm_control's ``mjcf``.

The arm is a chain of rigid links. Each subsegment (disk j-1 to disk j, length l) holds
``m`` bending joint locations, each with two hinges (about the local x and y axes) of
stiffness::

    k = E I / (l / m)                                                   (pseudo-rigid body)

so every joint stands for the bending of l/m of rod. A disk sits on the rigid piece between
the last joint of its subsegment and the first of the next one, exactly at its arc
position; the base disk is fixed to the world. The default "chord" layout puts the first
and last joints l / (2 (m + 1)) from the disks (l/6 and 5l/6 for m = 2): the polygon then
has the arc's chord to second order, and its joints sit as far off the straight tendon
between two disks as the bent rod does on average (l theta / 12), so a tendon's lever arm
on the chain is the rod's (``joint_offsets``).

Tendons are MuJoCo spatial tendons through one site per disk hole, from the base disk to
the end disk of their segment: MuJoCo applies the tension along the straight pieces
between consecutive sites, as a real tendon pulls on its holes. Each tendon has a motor
with ``gear = -1`` (a positive control shortens it: tension in newtons) and a control
range of [0, working limit]. Sensors: tip position, tendon lengths, actuator tensions.

Damping is stiffness-proportional (``d = beta k``) and integrated implicitly
(``implicitfast``): the arm behaves quasi-statically, like a real tendon arm whose
inertia is small, and the stiff joints stay stable at the 12.5 ms default timestep. Equilibria do not
depend on damping, armature or timestep.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from dm_control import mjcf

from ..robot import Robot

__all__ = ["ModelOptions", "build_mjcf", "model_xml", "write_model", "scene_xml", "disk_name", "tendon_name"]


@dataclass(frozen=True)
class ModelOptions:
    """Discretization and numerical settings of the generated model.

    links_per_subsegment: bending joint locations between two disks (m above).
    timestep_s: physics timestep [s].
    damping_time_s: beta in d = beta k [s]: the time constant of the quasi-static creep.
    armature_kg_m2: rotor-like inertia added to every joint [kg m^2]; it keeps the
        lightest links from setting the stable timestep (no effect on equilibria).
    torsion: add a third hinge about the backbone axis at every joint location, of
        stiffness G J / (l / m). Off for arms (the PCC model has no twist either), on for
        rods under general wrenches.
    """

    links_per_subsegment: int = 2
    timestep_s: float = 0.0125
    damping_time_s: float = 0.15
    armature_kg_m2: float = 1e-6
    torsion: bool = False
    joint_layout: str = "chord"

    def __post_init__(self):
        m = self.links_per_subsegment
        if isinstance(m, bool) or not isinstance(m, int) or m < 1:
            raise ValueError(f"links_per_subsegment must be an integer >= 1, got {m!r}")
        for name in ("timestep_s", "damping_time_s"):
            v = getattr(self, name)
            if not (v > 0 and np.isfinite(v)):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if self.joint_layout not in ("midpoint", "chord"):
            raise ValueError(f"joint_layout must be 'midpoint' or 'chord', got {self.joint_layout!r}")
        if not (self.armature_kg_m2 >= 0 and np.isfinite(self.armature_kg_m2)):
            raise ValueError(f"armature_kg_m2 must be a finite number >= 0, got {self.armature_kg_m2!r}")

    def for_period(self, period_s: float) -> "ModelOptions":
        """These options with the largest timestep up to this one that divides ``period_s``
        (a control period, which the twin's plants hold their tensions over in whole steps):
        50 ms keeps 12.5 ms, 10 ms gives 10 ms, 30 ms 10 ms."""
        if not (isinstance(period_s, (int, float, np.floating)) and np.isfinite(period_s) and period_s > 0):
            raise ValueError(f"period_s must be a finite time > 0 [s], got {period_s!r}")
        steps = int(np.ceil(period_s / self.timestep_s - 1e-9))
        return replace(self, timestep_s=period_s / steps)


def joint_offsets(l: float, m: int, layout: str = "midpoint") -> list[float]:
    """Arc positions s_1..s_m [m] of the m joint locations in a subsegment of length l.

    "midpoint": the midpoints of m equal pieces, s_i = (i - 1/2) l / m.
    "chord": the first and last joints l / (2 (m + 1)) from the disks, the others evenly
    between. With every joint turning theta / m, this polygon has the arc's chord to second
    order in theta, and for m = 2 its joints sit on average l theta / 12 off the straight
    line between the disks, as the bent rod does, so the tendon's lever arm is the rod's.
    (For m = 1 both layouts put the joint at l / 2.)
    """
    if m == 1:
        return [l / 2]
    if layout == "midpoint":
        return [(i - 0.5) * l / m for i in range(1, m + 1)]
    d = l / (2 * (m + 1))
    g = (l - 2 * d) / (m - 1)
    return [d + i * g for i in range(m)]


def disk_name(segment: int, disk: int) -> str:
    """Name of disk ``disk`` (1-based) of segment ``segment`` (1-based): disk_s1_07."""
    return f"disk_s{segment}_{disk:02d}"


def tendon_name(i: int) -> str:
    """Name of tendon i (1-based): tendon_4."""
    return f"tendon_{i}"


def _fmt(x) -> list[float]:
    """A vector attribute, rounded to 12 significant digits so the XML reads cleanly."""
    return [float(f"{v:.12g}") for v in np.atleast_1d(x)]


def _f(x) -> float:
    """A scalar attribute, rounded like ``_fmt``."""
    return float(f"{float(x):.12g}")


def build_mjcf(robot: Robot, options: ModelOptions = ModelOptions()) -> mjcf.RootElement:
    """The arm as an ``mjcf.RootElement`` (robot only; ``scene_xml`` adds the world): the
    compiler and default classes, the base, the chain of links and disks, the tip, then the
    tendons routed through the holes with their motors and sensors, and the home keyframe."""
    root = mjcf.RootElement(model=f"tdcr_{robot.name}")
    _settings_and_classes(root, robot, options)
    base, sites = _base(root, robot)
    tip_disk = _chain(base, robot, options, sites)
    _tip(tip_disk, robot)
    _tendons(root, robot, sites)
    nq = (3 if options.torsion else 2) * options.links_per_subsegment * robot.n_disks
    root.keyframe.add("key", name="home", qpos=[0.0] * nq, ctrl=[0.0] * robot.n_tendons)
    return root


def _settings_and_classes(root: mjcf.RootElement, robot: Robot, options: ModelOptions) -> None:
    """Compiler, physics and visual options; the default classes bending, rod, disk, hole,
    tendon and motor."""
    root.compiler.angle = "radian"
    root.compiler.autolimits = True
    root.option.timestep = options.timestep_s
    root.option.integrator = "implicitfast"
    root.option.gravity = _fmt(robot.gravity_m_s2)
    # Offscreen rendering on a CPU: no multisampling (shadows are off in the renderer).
    root.visual.quality.offsamples = 0
    root.visual.quality.numslices = 12  # 12-sided disks render twice as fast as the default 28
    root.visual.map.znear = 0.01

    rb = robot.backbone
    d = root.default
    d.geom.contype = 0
    d.geom.conaffinity = 0
    joint = d.add("default", dclass="bending")
    joint.joint.type = "hinge"
    joint.joint.springref = 0
    joint.joint.armature = options.armature_kg_m2
    rod = d.add("default", dclass="rod")
    rod.geom.type = "capsule"
    rod.geom.size = _fmt(rb.outer_radius_m)
    rod.geom.rgba = [0.75, 0.75, 0.78, 1]
    disk = d.add("default", dclass="disk")
    disk.geom.type = "cylinder"
    disk.geom.size = _fmt([robot.disk.radius_m, robot.disk.thickness_m / 2])
    disk.geom.rgba = [0.55, 0.75, 0.95, 0.8]
    hole = d.add("default", dclass="hole")
    hole.site.type = "sphere"
    hole.site.size = _fmt(max(0.6 * rb.outer_radius_m, 5e-4))
    hole.site.rgba = [0.2, 0.2, 0.2, 1]
    hole.site.group = 3
    ten = d.add("default", dclass="tendon")
    ten.tendon.width = _f(max(0.5 * rb.outer_radius_m, 4e-4))
    ten.tendon.rgba = [0.85, 0.2, 0.15, 1]
    motor = d.add("default", dclass="motor")
    motor.motor.gear = [-1]
    motor.motor.ctrlrange = _fmt([0.0, robot.tendons.working_limit_n])


def _base(root: mjcf.RootElement, robot: Robot):
    """The static base body with its disk and holes: (base body, per-tendon site lists,
    each starting with its base hole)."""
    holes = robot.tendon_holes_m  # (T, 3) in disk frames
    sites: list[list] = [[] for _ in range(robot.n_tendons)]
    base = root.worldbody.add("body", name="base")
    base.add("geom", name="base_disk", dclass="disk", rgba=[0.3, 0.3, 0.35, 1], mass=robot.disk.mass_kg)
    for i in range(robot.n_tendons):
        sites[i].append(base.add("site", name=f"base_hole_{i + 1}", dclass="hole", pos=_fmt(holes[i])))
    return base, sites


def _chain(base, robot: Robot, options: ModelOptions, sites: list[list]):
    """The links and disks above ``base``; appends each disk's holes to ``sites`` (up to each
    tendon's end disk). Returns the last disk's body.

    Joint locations of a subsegment at s_1 < ... < s_m (``joint_offsets``). Rod pieces: link i
    carries the rod up to the next joint, the last link up to its disk; a disk body carries
    the rod from the disk up to the next subsegment's first joint. The base's piece is static."""
    m = options.links_per_subsegment
    rb = robot.backbone
    ei, gj = rb.bending_stiffness_nm2, rb.torsional_stiffness_nm2
    holes, ends = robot.tendon_holes_m, robot.tendon_end_disk  # ends: global disk index of each tendon's end
    offsets = [joint_offsets(s.subsegment_length_m, m, options.joint_layout) for s in robot.segments]
    first = np.repeat([o[0] for o in offsets], [s.n_disks for s in robot.segments])
    base.add("geom", name="base_rod", dclass="rod", fromto=[0, 0, 0, 0, 0, _f(first[0])], mass=0)
    parent = base
    disk_index = 0
    joint_count = 0
    lin_mass = rb.linear_mass_kg_m
    for k, (seg, s_joint) in enumerate(zip(robot.segments, offsets), start=1):
        l = seg.subsegment_length_m
        h = l / m  # the length of rod each joint stands for
        stiffness = _f(ei / h)
        torsion_k = _f(gj / h)
        damping = _f(options.damping_time_s * ei / h)
        ends_of_links = list(s_joint[1:]) + [l]
        for j in range(1, seg.n_disks + 1):
            for i in range(1, m + 1):
                name = f"link_s{k}_{j:02d}_{i}"
                step = s_joint[0] if i == 1 else s_joint[i - 1] - s_joint[i - 2]
                body = parent.add("body", name=name, pos=[0, 0, _f(step)])
                # The hinge order alternates (x then y, y then x) so that the small
                # non-commutativity of two finite rotations cancels along the chain: an oblique
                # bend stays in its plane (0.02 instead of 1 mrad of drift at m = 2).
                axes = (("x", [1, 0, 0]), ("y", [0, 1, 0]))
                if joint_count % 2:
                    axes = axes[::-1]
                joint_count += 1
                for axis, ax in axes:
                    body.add("joint", name=f"{name}_b{axis}", dclass="bending", axis=ax,
                             stiffness=stiffness, damping=damping)
                if options.torsion:
                    body.add("joint", name=f"{name}_tz", dclass="bending", axis=[0, 0, 1],
                             stiffness=torsion_k, damping=_f(options.damping_time_s * gj / h))
                length = ends_of_links[i - 1] - s_joint[i - 1]
                body.add("geom", name=f"{name}_rod", dclass="rod", fromto=[0, 0, 0, 0, 0, _f(length)],
                         mass=_f(lin_mass * length))
                parent = body
            dname = disk_name(k, j)
            disk_body = parent.add("body", name=dname, pos=[0, 0, _f(l - s_joint[-1])])
            disk_body.add("geom", name=f"{dname}_geom", dclass="disk", mass=robot.disk.mass_kg)
            if disk_index + 1 < robot.n_disks:
                half = first[disk_index + 1]
                disk_body.add("geom", name=f"{dname}_rod", dclass="rod", fromto=[0, 0, 0, 0, 0, _f(half)],
                              mass=_f(lin_mass * half))
            disk_index += 1
            for i in range(robot.n_tendons):
                if disk_index <= ends[i]:
                    sites[i].append(disk_body.add("site", name=f"{dname}_hole_{i + 1}", dclass="hole",
                                                  pos=_fmt(holes[i])))
            parent = disk_body
    return parent


def _tip(tip_disk, robot: Robot) -> None:
    """The tip: a site at the last disk's centre (what the sensor reads) and the bright marker
    the cameras track, a massless ball centred on the tip disk and just larger than it (a
    hollow ball over the last disk): its centre is the tip from every side, and no tilt of the
    disk hides it (a ball standing on the disk's face disappears behind the disk as soon as
    the disk tilts away from a camera)."""
    tip_disk.add("site", name="tip", type="sphere", size=[_f(0.3 * robot.disk.thickness_m)], group=4)
    marker = 1.05 * np.hypot(robot.disk.radius_m, robot.disk.thickness_m / 2)
    tip_disk.add("geom", name="tip_marker", type="sphere", size=[_f(marker)], mass=0, group=1,
                 contype=0, conaffinity=0, rgba=[1.0, 0.85, 0.0, 1.0])


def _tendons(root: mjcf.RootElement, robot: Robot, sites: list[list]) -> None:
    """One spatial tendon per hole chain, its motor, and the sensors: tip position, then every
    tendon's length, then every tendon's tension (in that order)."""
    for i in range(robot.n_tendons):
        t = root.tendon.add("spatial", name=tendon_name(i + 1), dclass="tendon")
        for s in sites[i]:
            t.add("site", site=s)
        root.actuator.add("motor", name=f"{tendon_name(i + 1)}_motor", dclass="motor", tendon=t)
    root.sensor.add("framepos", name="tip_pos", objtype="site", objname="tip")
    for i in range(robot.n_tendons):
        root.sensor.add("tendonpos", name=f"{tendon_name(i + 1)}_length", tendon=tendon_name(i + 1))
    for i in range(robot.n_tendons):
        root.sensor.add("actuatorfrc", name=f"{tendon_name(i + 1)}_tension", actuator=f"{tendon_name(i + 1)}_motor")


def model_xml(robot: Robot, options: ModelOptions = ModelOptions()) -> str:
    """The MJCF text of the arm, with a header naming its source."""
    root = build_mjcf(robot, options)
    xml = root.to_xml_string(precision=12, zero_threshold=1e-15)
    rb, seg = robot.backbone, robot.segments
    m = options.links_per_subsegment
    header = (
        f"<!-- Generated by tdcr_twin.sim.model from the robot description '{robot.name}' (tdcr_twin/robot.py).\n"
        "     Do not edit: regenerate with python -m tdcr_twin.sim.model. Sources of every number: models/README.md.\n"
        f"     Segments: {', '.join(f'{s.length_m:g} m with {s.n_disks} disks' for s in seg)};"
        f" {m} joint locations per subsegment at s = (i - 1/2) l / {m}.\n"
        f"     Backbone E = {rb.youngs_modulus_pa:g} Pa, I = {rb.second_moment_m4:.6g} m^4,"
        f" E I = {rb.bending_stiffness_nm2:.6g} N m^2; joint stiffness k = E I / (l / {m}).\n"
        f"     Disks {robot.disk.mass_kg * 1e3:g} g, backbone {rb.linear_mass_kg_m:g} kg/m;"
        f" tendon working limit {robot.tendons.working_limit_n:g} N. -->\n"
    )
    return header + xml


def write_model(robot: Robot, path: str | Path, options: ModelOptions = ModelOptions()) -> Path:
    path = Path(path)
    path.write_text(model_xml(robot, options), encoding="utf-8")
    return path


def scene_xml(robot_file: str = "tdcr.xml", length_m: float = 0.4) -> str:
    """A scene that includes the arm file: floor, lights, the rig's two cameras. They look
    horizontally from 0.7 L high, near the tip's working height, and see the whole workspace."""
    L = length_m
    return f"""<!-- The rig around the arm: floor, lights and the two cameras of the real setup.
     cam_xz looks along +y at the xz plane, cam_yz along -x at the yz plane. -->
<mujoco model="tdcr_scene">
  <include file="{robot_file}"/>
  <visual>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
    <global offwidth="1280" offheight="960"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256" rgb1="0.92 0.92 0.92" rgb2="0.82 0.82 0.84"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
  </asset>
  <worldbody>
    <light name="key" pos="0.6 -0.6 {2.0 * L:.3f}" dir="-0.5 0.5 -1" diffuse="0.5 0.5 0.5" castshadow="false"/>
    <geom name="floor" type="plane" size="{1.5 * L:.3f} {1.5 * L:.3f} 0.01" pos="0 0 {-0.02:.3f}" material="grid"/>
    <camera name="cam_xz" pos="0 {-2.6 * L:.3f} {0.7 * L:.3f}" xyaxes="1 0 0 0 0 1" fovy="45"/>
    <camera name="cam_yz" pos="{2.6 * L:.3f} 0 {0.7 * L:.3f}" xyaxes="0 1 0 0 0 1" fovy="45"/>
    <camera name="cam_iso" pos="{2.0 * L:.3f} {-2.0 * L:.3f} {1.5 * L:.3f}" xyaxes="0.707 0.707 0 -0.252 0.252 0.935" fovy="45"/>
  </worldbody>
</mujoco>
"""


def main(argv=None) -> int:
    """Write models/tdcr.xml (the default arm) and models/scene.xml."""
    import argparse

    from ..robot import load

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--robot", default="default", help="preset name or TOML file")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[2] / "models"), help="output folder")
    args = ap.parse_args(argv)
    robot = load(args.robot)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_model(robot, out / "tdcr.xml")
    (out / "scene.xml").write_text(scene_xml("tdcr.xml", robot.total_length_m), encoding="utf-8")
    print(f"wrote {out / 'tdcr.xml'} and {out / 'scene.xml'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
