"""Seeded tension sets over the arm's operating range.

Tension sets cover the arm's operating range rather than the corners of the tension
cube (six tensions drawn independently up to the working limit mostly curl the arm past
a full turn). Three kinds, in turn:

- "bend": each segment gets a bending angle in [0, max_bend_rad] in a random direction;
  the pure-moment tensions for it (``inverse.tensions_for_bending``) plus a common-mode
  pretension of up to 10 % of the working limit per segment;
- "distal": the distal segment's tendons alone (they bend the proximal segment too);
- "single": one tendon alone, up to the tension that bends its segment by max_bend_rad.

All are clipped to [0, working limit].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..robot import Robot
from .inverse import tensions_for_bending

__all__ = ["TensionSet", "random_tension_sets"]


@dataclass(frozen=True)
class TensionSet:
    kind: str
    tensions_n: np.ndarray


def random_tension_sets(robot: Robot, rng: np.random.Generator, n: int, *, max_bend_rad: float = np.pi / 2) -> list:
    """``n`` seeded tension sets (see the module docstring) for ``robot``."""
    wl = robot.tendons.working_limit_n
    ei = robot.backbone.bending_stiffness_nm2
    seg = robot.tendon_segment
    K = robot.n_segments
    out = []
    for k in range(n):
        kind = ("bend", "bend", "distal", "single")[k % 4]
        if kind == "bend":
            theta = rng.uniform(0, max_bend_rad, K)
            phi = rng.uniform(-np.pi, np.pi, K)
            T = tensions_for_bending(robot, np.column_stack([theta * np.cos(phi), theta * np.sin(phi)]))
            T = T + rng.uniform(0, 0.1 * wl, K)[seg]
        elif kind == "distal":
            theta, phi = rng.uniform(0, max_bend_rad), rng.uniform(-np.pi, np.pi)
            bend = np.zeros((K, 2))
            bend[-1] = theta * np.cos(phi), theta * np.sin(phi)
            T = tensions_for_bending(robot, bend)
            T[seg != K - 1] = 0.0
            # Distal tendons alone bend every segment they cross: seg 1 feels them too.
        else:
            i = rng.integers(robot.n_tendons)
            s = robot.segments[seg[i]]
            T = np.zeros(robot.n_tendons)
            T[i] = rng.uniform(0, max_bend_rad) * ei / (s.pitch_radius_m * s.length_m)
        out.append(TensionSet(kind, np.clip(T, 0.0, wl)))
    return out
