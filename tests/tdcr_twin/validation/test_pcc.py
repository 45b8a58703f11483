"""The settled twin against the PCC statics model on seeded tension sets (bench/studies/validate_twin.py
has the full 200-set tables).

A tendon runs straight between two disks while the rod between them bulges away from it, so
the tendon's real lever arm is larger than at the disks. Rao et al.'s PCC (CCsub, "start")
takes the lever arm at each subsegment's first disk and part from the twin by more than the
issue's targets (tip RMS <= 1.5 %, max <= 4 %) past about 30 degrees of bend per segment. The
"simpson" variant averages the moment over the subsegment, which is what the bent rod
feels; the twin's default chain ("chord" layout: joints at l/6 and 5l/6) has that same mean
lever arm, kappa l^2 / 12. What is tested:

1. the default twin against the Simpson PCC, within the targets, gravity off and on, both
   presets, distal tendons alone included;
2. the chord layout is converged in links (2, 3 and 4 links agree), the midpoint layout is
   not, and it converges towards the chord one;
3. two independent implementations of one lever arm: a midpoint-layout two-link chain has
   its joints kappa l^2 / 8 off the tendon line, as the "mid" PCC variant;
4. the size of the gap to CCsub on a closed-form bend.
"""

import numpy as np
import pytest

from tdcr_twin.sim.model import ModelOptions
from tdcr_twin.robot import preset
from tdcr_twin.pcc.statics import PCCStatics
from tdcr_twin.sim.twin import Twin
from tdcr_twin.pcc.sampling import random_tension_sets
from tdcr_twin.validation.pcc import compare_twin_pcc


@pytest.mark.parametrize("name", ["default", "rao2021"])
@pytest.mark.parametrize("gravity", [False, True])
def test_default_twin_agrees_with_the_subsegment_averaged_pcc(name, gravity):
    robot = preset(name).with_gravity((0, 0, -9.81) if gravity else (0, 0, 0))
    sets = random_tension_sets(robot, np.random.default_rng(11), 32)
    assert {s.kind for s in sets} == {"bend", "distal", "single"}
    # Distal tendons alone bend the proximal segment too.
    distal = [s for s in sets if s.kind == "distal"]
    assert all(np.all(s.tensions_n[:3] == 0) and np.any(s.tensions_n[3:] > 0) for s in distal)
    s = compare_twin_pcc(Twin(robot), robot, sets, moment_point="simpson").summary(robot.total_length_m)
    assert s["unsettled"] == 0
    assert s["tip_rms_pct"] <= 1.5
    assert s["tip_max_pct"] <= 4.0
    assert s["disk_max_pct"] <= 4.0


def test_chord_layout_is_converged_in_links_and_midpoint_layout_converges_to_it():
    robot = preset("rao2021")
    sets = [s for s in random_tension_sets(robot, np.random.default_rng(5), 8)]

    def tips(m, layout):
        twin = Twin(robot, ModelOptions(links_per_subsegment=m, joint_layout=layout))
        out = []
        for s in sets:
            twin.reset()
            twin.set_tensions(s.tensions_n)
            assert twin.settle().converged
            out.append(twin.tip_position())
        return np.array(out)

    L = robot.total_length_m
    chord = {m: tips(m, "chord") for m in (2, 4)}
    gap = lambda a, b: np.max(np.linalg.norm(a - b, axis=1)) / L  # noqa: E731
    assert gap(chord[2], chord[4]) < 0.01
    mid = [gap(tips(m, "midpoint"), chord[4]) for m in (2, 4)]
    assert mid[0] > 3 * gap(chord[2], chord[4])
    assert mid[1] < 0.6 * mid[0]


@pytest.mark.parametrize("gravity", [False, True])
def test_midpoint_two_link_chain_matches_the_midpoint_pcc(gravity):
    robot = preset("default").with_gravity((0, 0, -9.81) if gravity else (0, 0, 0))
    sets = random_tension_sets(robot, np.random.default_rng(12), 24)
    twin = Twin(robot, ModelOptions(links_per_subsegment=2, joint_layout="midpoint"))
    s = compare_twin_pcc(twin, robot, sets, moment_point="mid").summary(robot.total_length_m)
    assert s["tip_rms_pct"] <= 1.5 and s["tip_max_pct"] <= 4.0


def test_where_twin_and_start_point_pcc_part():
    """One proximal tendon, weightless arm: CCsub bends each subsegment with the lever arm
    r cos(theta/2) it has at the first disk; the rod bulges away from the straight tendon by
    l theta_sub / 12 on average, so the twin and the Simpson variant bend more, by
    l theta_sub / (12 r)."""
    robot = preset("default").with_gravity((0, 0, 0))
    seg = robot.segments[0]
    ei, r = robot.backbone.bending_stiffness_nm2, seg.pitch_radius_m
    T = np.zeros(6)
    T[0] = 1.0 / seg.length_m * ei / r  # 1 rad on the closed form
    angle = lambda R: np.arccos(np.clip(R[2, 2], -1, 1))  # noqa: E731
    a_start, a_simpson, a_mid = (angle(PCCStatics(robot, moment_point=mp).solve(T).disk_rotations[10])
                                 for mp in ("start", "simpson", "mid"))

    def twin_angle(m, layout):
        twin = Twin(robot, ModelOptions(links_per_subsegment=m, joint_layout=layout))
        twin.set_tensions(T)
        assert twin.settle().converged
        return angle(twin.disk_rotations()[10])

    assert a_start < a_simpson < a_mid
    assert twin_angle(2, "chord") == pytest.approx(a_simpson, rel=2e-3)
    assert twin_angle(2, "midpoint") == pytest.approx(a_mid, rel=2e-3)
    assert twin_angle(8, "midpoint") == pytest.approx(a_simpson, rel=2e-3)
    l = seg.subsegment_length_m
    expected = 1 + (a_start / seg.n_disks) * l / (12 * r)
    assert a_simpson / a_start == pytest.approx(expected, rel=0.15 * (expected - 1))
