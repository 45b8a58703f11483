"""Twin against PCC: the settled shapes of the twin and of the PCC statics for the same
tension sets (``pcc.sampling.random_tension_sets``), disk by disk."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..pcc.statics import PCCStatics
from ..robot import Robot

__all__ = ["Comparison", "compare_twin_pcc"]


@dataclass(frozen=True)
class Comparison:
    """Per set: tip error [m], largest disk error [m], RMS disk error [m], PCC tip deflection
    from straight [m], whether the twin settled."""

    sets: list
    tip_error_m: np.ndarray
    disk_error_max_m: np.ndarray
    disk_error_rms_m: np.ndarray
    deflection_m: np.ndarray
    settled: np.ndarray

    def summary(self, length_m: float) -> dict:
        e = self.tip_error_m / length_m * 100
        d = self.disk_error_rms_m / length_m * 100
        return {
            "n": len(e),
            "tip_rms_pct": float(np.sqrt(np.mean(e**2))),
            "tip_max_pct": float(e.max()),
            "disk_rms_pct": float(np.sqrt(np.mean(d**2))),
            "disk_max_pct": float(self.disk_error_max_m.max() / length_m * 100),
            "unsettled": int((~self.settled).sum()),
        }


def compare_twin_pcc(twin, robot: Robot, sets: list, *, settle_tol_m_s: float = 1e-6,
                     moment_point: str = "start") -> Comparison:
    """Settle ``twin`` (from straight) and solve PCC for every set; compare the shapes.

    The twin's disks are the PCC's disks (same count), so shapes compare disk by disk.
    ``moment_point`` selects the PCC variant (see ``PCCStatics``).
    """
    pcc = PCCStatics(robot, moment_point=moment_point)
    tip, dmax, drms, defl, ok = [], [], [], [], []
    straight = np.array([0.0, 0.0, robot.total_length_m])
    for s in sets:
        ref = pcc.solve(s.tensions_n)
        twin.reset()
        twin.set_tensions(s.tensions_n)
        res = twin.settle(tol_m_s=settle_tol_m_s)
        err = np.linalg.norm(twin.disk_positions() - ref.disk_positions_m, axis=1)
        tip.append(np.linalg.norm(twin.tip_position() - ref.tip_m))
        dmax.append(err.max())
        drms.append(np.sqrt(np.mean(err[1:] ** 2)))
        defl.append(np.linalg.norm(ref.tip_m - straight))
        ok.append(res.converged)
    return Comparison(list(sets), np.array(tip), np.array(dmax), np.array(drms), np.array(defl), np.array(ok))

