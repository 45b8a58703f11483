"""The twin against Cosserat rods: the reference shapes in shared/data (kept out of the
package: paths are given) and the twin's tip errors on them.

``load_sorosim_statics``: static shapes of passive rods computed with the SoRoSim
Cosserat-rod solver (opencr-ftdcr/sorosim_statics, format in that folder's README);
``rod_robot``: the rod as a robot description; ``rod_tip_errors``: the twin's version of the
rod, settled under the same loads.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..robot import Backbone, Disk, Robot, Segment, TendonLimits

__all__ = ["RodShape", "load_sorosim_statics", "rod_robot", "rod_tip_errors", "SOROSIM_RODS"]

# File frame -> our z-up base frame (rod along +z), applied to every 3-vector.
FILE_TO_BASE = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])

# The two rods of the data set (its README): length, radius, E, Poisson ratio, density.
SOROSIM_RODS = {
    "steel": dict(file="SpringSteelRodMuJoCo_dataStatics.csv", length_m=0.6, radius_m=0.8e-3,
                  youngs_modulus_pa=200e9, poisson_ratio=0.33, density_kg_m3=7870.0),
    "tpu": dict(file="TPURodMuJoCo_dataStatics.csv", length_m=0.4, radius_m=5e-3,
                youngs_modulus_pa=70e6, poisson_ratio=0.4, density_kg_m3=1200.0),
}


@dataclass(frozen=True)
class RodShape:
    """One static shape, in the base frame: gravity [m/s^2]; mid and tip force [N] and
    moment [N m]; station positions (14, 3) [m] at ``arclength`` within each half."""

    gravity: np.ndarray
    mid_force: np.ndarray
    mid_moment: np.ndarray
    tip_force: np.ndarray
    tip_moment: np.ndarray
    stations: np.ndarray

    @property
    def tip(self) -> np.ndarray:
        return self.stations[-1]


def load_sorosim_statics(path: str | Path) -> list[RodShape]:
    """All shapes of one SoRoSim statics file."""
    path = Path(path)
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    header = rows[0]
    expected = ["rowLabel", "gravity", "mid_wrench", "tip_wrench"]
    if header[:4] != expected or len(rows) < 8 or (len(rows) - 2) % 6:
        raise ValueError(f"{path}: not a SoRoSim statics file (header {header[:4]}, {len(rows)} rows)")
    station_cols = [i for i, h in enumerate(header) if h.startswith("seg")]
    shapes = []
    for k in range(2, len(rows), 6):
        block = rows[k:k + 6]
        labels = [r[0].split("_")[0] for r in block]
        if labels != ["EulX", "EulY", "EulZ", "Px", "Py", "Pz"]:
            raise ValueError(f"{path}: rows {k + 1}-{k + 6} are {labels}, expected EulX..Pz")
        a = np.array([[float(x) for x in r[1:]] for r in block])  # (6, n_cols - 1)
        col = lambda c: a[:, c - 1]  # noqa: E731
        g, mid, tip = col(1), col(2), col(3)
        st = np.array([a[3:6, c - 1] for c in station_cols])
        shapes.append(RodShape(
            gravity=FILE_TO_BASE @ g[3:6],
            mid_force=FILE_TO_BASE @ mid[3:6], mid_moment=FILE_TO_BASE @ mid[0:3],
            tip_force=FILE_TO_BASE @ tip[3:6], tip_moment=FILE_TO_BASE @ tip[0:3],
            stations=st @ FILE_TO_BASE.T,
        ))
    return shapes


def rod_robot(name: str, *, length_m: float, radius_m: float, youngs_modulus_pa: float, poisson_ratio: float,
              density_kg_m3: float, n_disks_per_half: int = 10) -> Robot:
    """A passive rod as a two-segment robot (its halves) with massless, vanishing disks.

    The tendons the description requires are present but never pulled.
    """
    half = length_m / 2
    pitch = 1.25 * radius_m
    seg = Segment(length_m=half, n_disks=n_disks_per_half, pitch_radius_m=pitch, tendon_angles_deg=(90.0, 210.0, 330.0))
    return Robot(
        name=name,
        notes="Passive rod of the SoRoSim statics data set (no tendons pulled, massless disks).",
        segments=(seg, seg),
        backbone=Backbone(youngs_modulus_pa=youngs_modulus_pa, poisson_ratio=poisson_ratio, outer_radius_m=radius_m,
                          linear_mass_kg_m=density_kg_m3 * np.pi * radius_m**2),
        disk=Disk(mass_kg=0.0, radius_m=1.5 * radius_m, thickness_m=1e-3 * half / n_disks_per_half),
        tendons=TendonLimits(working_limit_n=1.0),
        gravity_m_s2=(0.0, 0.0, -9.81),
    )


def rod_tip_errors(which: str, shapes: list, *, n_disks_per_half: int = 10, links_per_subsegment: int = 2,
                   torsion: bool = False, settle_tol_m_s: float = 1e-7) -> np.ndarray:
    """Tip errors [m] of the twin's version of a SoRoSim rod ('steel' or 'tpu') against the
    Cosserat shapes (``load_sorosim_statics``): gravity and the two wrenches
    applied, settled from straight. The defaults are the twin's own discretization: 10
    subsegments per half, 2 links each, no torsion joints."""
    from ..sim.model import ModelOptions
    from ..sim.twin import Twin

    spec = {k: v for k, v in SOROSIM_RODS[which].items() if k != "file"}
    robot = rod_robot(which, n_disks_per_half=n_disks_per_half, **spec)
    twin = Twin(robot, ModelOptions(links_per_subsegment=links_per_subsegment, torsion=torsion, timestep_s=0.005))
    mid, tip = f"disk_s1_{n_disks_per_half:02d}", f"disk_s2_{n_disks_per_half:02d}"
    errors = []
    for sh in shapes:
        twin.reset()
        twin.set_gravity(sh.gravity)
        twin.set_wrench(mid, sh.mid_force, sh.mid_moment)
        twin.set_wrench(tip, sh.tip_force, sh.tip_moment)
        if not twin.settle(tol_m_s=settle_tol_m_s, max_time_s=30.0).converged:
            raise RuntimeError(f"{which} rod did not settle under {sh}")
        errors.append(np.linalg.norm(twin.tip_position() - sh.tip))
    return np.array(errors)
