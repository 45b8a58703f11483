"""Tests of tdcr_twin.robot: the robot description, its validation, TOML I/O and presets.

Validation is tested as a user meets it: take the default robot as a dict, break one
thing, feed it through ``from_dict``, ``loads_toml`` or ``load_toml`` and check that the
error names what is wrong. Numbers of the presets are checked against their sources.
"""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest
import tomli_w
import tomllib

from tdcr_twin.robot import (
    _MIN_HOLE_GAP_M,
    LOAD_CELL_RANGE_N,
    PRESETS,
    Backbone,
    Disk,
    Robot,
    RobotDescriptionError,
    Segment,
    TendonLimits,
    dumps_toml,
    from_dict,
    load,
    load_toml,
    loads_toml,
    preset,
    save_toml,
    to_dict,
)

# --- helpers ----------------------------------------------------------------------------------
DROP = object()  # value meaning "delete this key"
ENTRY_POINTS = ("from_dict", "loads_toml", "load_toml")


def edited(changes: dict, base: str = "default") -> dict:
    """``to_dict(preset(base))`` with ``changes`` applied; keys are dotted paths such as
    ``"segments.0.length_m"`` (integers index arrays), a value of DROP deletes the key."""
    data = copy.deepcopy(to_dict(preset(base)))
    for path, value in changes.items():
        *parents, last = [int(p) if p.isdigit() else p for p in path.split(".")]
        node = data
        for p in parents:
            node = node[p]
        if value is DROP:
            del node[last]
        else:
            node[last] = value
    return data


def build(via: str, data: dict, tmp_path) -> Robot:
    """Build a robot from ``data`` the way a user of ``via`` would."""
    if via == "from_dict":
        return from_dict(data)
    text = tomli_w.dumps(data)
    if via == "loads_toml":
        return loads_toml(text)
    path = tmp_path / "robot.toml"
    path.write_text(text, encoding="utf-8")
    return load_toml(path)


def hole_gaps_m(robot: Robot, disk: int) -> list[float]:
    """Distances between every two tendon holes on disk number ``disk`` (1-based): the holes
    of all tendons that end at or beyond it."""
    holes = robot.tendon_holes_m[robot.tendon_end_disk >= disk]
    return [float(np.linalg.norm(holes[i] - holes[j]))
            for i in range(len(holes)) for j in range(i + 1, len(holes))]


def close(expected, rel=1e-12):
    """pytest.approx on relative error only: its default abs=1e-12 would swallow
    differences in quantities as small as a second moment (~1e-13 m^4)."""
    return pytest.approx(expected, rel=rel, abs=0)


def three_segment_robot() -> Robot:
    """Three segments of four tendons each, all different, a tube backbone, sideways gravity.
    Built as code would build it: lists and integers where the dataclasses store tuples and
    floats, so the round trip also checks that construction normalises them."""
    return Robot(
        name="three-by-four",
        notes='A test arm.\nIts notes have "quotes" and two lines.',
        segments=[
            Segment(length_m=0.1, n_disks=5, pitch_radius_m=0.008, tendon_angles_deg=[0, 90, 180, 270]),
            Segment(length_m=0.15, n_disks=8, pitch_radius_m=0.009,
                    tendon_angles_deg=(22.5, 112.5, 202.5, 292.5)),
            Segment(length_m=0.12, n_disks=6, pitch_radius_m=0.0085,
                    tendon_angles_deg=(45.0, 135.0, 225.0, -45.0)),
        ],
        backbone=Backbone(youngs_modulus_pa=200e9, poisson_ratio=0.29, outer_radius_m=1e-3,
                          linear_mass_kg_m=0.02, inner_radius_m=0.4e-3),
        disk=Disk(mass_kg=0.5e-3, radius_m=0.012, thickness_m=0.002),
        tendons=TendonLimits(working_limit_n=80.0, load_cell_range_n=100.0, tendon_limit_n=250.0),
        gravity_m_s2=[0, -9.81, 0],
    )


# --- 1. validation: (changes to the default robot, regex of the expected message) -------------
INVALID = [
    # segments
    pytest.param({"segments.0.length_m": 0.0}, r"segment 1: length_m must be a positive finite number, got 0\.0",
                 id="length-zero"),
    pytest.param({"segments.1.length_m": -0.26}, r"segment 2: length_m must be a positive finite number, got -0\.26",
                 id="length-negative"),
    pytest.param({"segments.0.length_m": math.nan}, r"segment 1: length_m must be a positive finite number, got nan",
                 id="length-nan"),
    pytest.param({"segments.0.length_m": math.inf}, r"segment 1: length_m must be a positive finite number, got inf",
                 id="length-inf"),
    pytest.param({"segments.0.pitch_radius_m": 0.0}, r"segment 1: pitch_radius_m must be a positive finite number",
                 id="pitch-zero"),
    pytest.param({"segments.0.pitch_radius_m": math.nan}, r"segment 1: pitch_radius_m must be a positive finite number",
                 id="pitch-nan"),
    pytest.param({"segments.0.n_disks": 0}, r"segment 1: n_disks must be an integer >= 1, got 0", id="n_disks-zero"),
    pytest.param({"segments.1.n_disks": -3}, r"segment 2: n_disks must be an integer >= 1, got -3",
                 id="n_disks-negative"),
    pytest.param({"segments.0.tendon_angles_deg": [90.0, 210.0]},
                 r"segment 1: a segment needs at least three tendons .*got 2 \(tendon_angles_deg=\[90\.0, 210\.0\]\)", id="two-tendons"),
    pytest.param({"segments.1.tendon_angles_deg": []}, r"segment 2: a segment needs at least three tendons .*got 0", id="no-tendons"),
    pytest.param({"segments.0.tendon_angles_deg": [90.0, math.nan, 330.0]},
                 r"segment 1: tendon_angles_deg must be finite, got nan", id="angle-nan"),
    pytest.param({"segments.0.tendon_angles_deg": [0.0, 120.0, 360.0]},
                 r"segment 1: tendon holes at 0\.0 deg and 360\.0 deg coincide .*at least 0\.1 mm apart", id="holes-0-360"),
    pytest.param({"segments.1.tendon_angles_deg": [10.0, 10.000001, 200.0]},
                 r"segment 2: tendon holes at 10\.0 deg and 10\.000001 deg coincide", id="holes-nearly-equal"),
    pytest.param({"segments.0.tendon_angles_deg": [10.0, 10.1, 200.0]},  # 0.044 mm apart on a 25 mm circle
                 r"segment 1: tendon holes at 10\.0 deg and 10\.1 deg coincide \(gap 0\.0436 mm\)", id="holes-0.04-mm-apart"),
    pytest.param({"segments.0.tendon_angles_deg": [90.0, 210.0, 330.0, -30.0]},
                 r"segment 1: tendon holes at 330\.0 deg and -30\.0 deg coincide", id="holes-330-minus30"),
    # backbone
    pytest.param({"backbone.youngs_modulus_pa": 0.0}, r"backbone\.youngs_modulus_pa must be a positive finite",
                 id="E-zero"),
    pytest.param({"backbone.youngs_modulus_pa": -54e9}, r"backbone\.youngs_modulus_pa must be a positive finite",
                 id="E-negative"),
    pytest.param({"backbone.youngs_modulus_pa": math.nan}, r"backbone\.youngs_modulus_pa must be a positive finite",
                 id="E-nan"),
    pytest.param({"backbone.poisson_ratio": 0.5}, r"backbone\.poisson_ratio must lie in \(-1, 0\.5\), got 0\.5",
                 id="nu-0.5"),
    pytest.param({"backbone.poisson_ratio": -1.0}, r"backbone\.poisson_ratio must lie in \(-1, 0\.5\), got -1\.0",
                 id="nu-minus1"),
    pytest.param({"backbone.poisson_ratio": 3.0}, r"backbone\.poisson_ratio must lie in \(-1, 0\.5\)", id="nu-3"),
    pytest.param({"backbone.poisson_ratio": math.nan}, r"backbone\.poisson_ratio must lie in \(-1, 0\.5\), got nan",
                 id="nu-nan"),
    pytest.param({"backbone.outer_radius_m": 0.0}, r"backbone\.outer_radius_m must be a positive finite",
                 id="outer-zero"),
    pytest.param({"backbone.inner_radius_m": -1e-4}, r"backbone\.inner_radius_m must be a finite number >= 0",
                 id="inner-negative"),
    pytest.param({"backbone.inner_radius_m": 1.5e-3},
                 r"backbone\.inner_radius_m \(0\.0015\) must be smaller than outer_radius_m \(0\.0015\)",
                 id="inner-equals-outer"),
    pytest.param({"backbone.inner_radius_m": 2e-3},
                 r"backbone\.inner_radius_m \(0\.002\) must be smaller than outer_radius_m", id="inner-above-outer"),
    pytest.param({"backbone.linear_mass_kg_m": -0.01}, r"backbone\.linear_mass_kg_m must be a finite number >= 0",
                 id="linear-mass-negative"),
    pytest.param({"backbone.linear_mass_kg_m": math.nan}, r"backbone\.linear_mass_kg_m must be a finite number >= 0",
                 id="linear-mass-nan"),
    # disk
    pytest.param({"disk.mass_kg": -0.01}, r"disk\.mass_kg must be a finite number >= 0", id="disk-mass-negative"),
    pytest.param({"disk.mass_kg": math.inf}, r"disk\.mass_kg must be a finite number >= 0", id="disk-mass-inf"),
    pytest.param({"disk.radius_m": 0.0}, r"disk\.radius_m must be a positive finite", id="disk-radius-zero"),
    pytest.param({"disk.thickness_m": -0.003}, r"disk\.thickness_m must be a positive finite",
                 id="disk-thickness-negative"),
    # tendon limits
    pytest.param({"tendons.working_limit_n": 0.0}, r"tendons\.working_limit_n must be a positive finite",
                 id="working-zero"),
    pytest.param({"tendons.working_limit_n": math.nan}, r"tendons\.working_limit_n must be a positive finite",
                 id="working-nan"),
    pytest.param({"tendons.load_cell_range_n": -1.0}, r"tendons\.load_cell_range_n must be a positive finite",
                 id="load-cell-negative"),
    pytest.param({"tendons.tendon_limit_n": 0.0}, r"tendons\.tendon_limit_n must be a positive finite",
                 id="tendon-limit-zero"),
    pytest.param({"tendons.working_limit_n": 294.5},
                 r"tendons\.working_limit_n \(294\.5 N\) is above the hardware limit.*"
                 r"load_cell_range_n=294\.0 N, tendon_limit_n=394\.0 N\) = 294\.0 N", id="working-above-load-cell"),
    pytest.param({"tendons.load_cell_range_n": 500.0, "tendons.working_limit_n": 394.5},
                 r"tendons\.working_limit_n \(394\.5 N\) is above the hardware limit.* = 394\.0 N",
                 id="working-above-tendon-limit"),
    pytest.param({"tendons.load_cell_range_n": 100.0},
                 r"tendons\.working_limit_n \(147\.0 N\) is above the hardware limit.* = 100\.0 N",
                 id="working-above-smaller-load-cell"),
    # how the parts fit together
    pytest.param({"segments.0.pitch_radius_m": 1.5e-3},
                 r"segment 1: pitch_radius_m \(0\.0015\) must be larger than the backbone outer_radius_m \(0\.0015\)",
                 id="pitch-equals-backbone"),
    pytest.param({"segments.1.pitch_radius_m": 1e-3},
                 r"segment 2: pitch_radius_m \(0\.001\) must be larger than the backbone outer_radius_m",
                 id="pitch-inside-backbone"),
    pytest.param({"segments.0.pitch_radius_m": 0.03},
                 r"segment 1: pitch_radius_m \(0\.03\) must be smaller than disk\.radius_m \(0\.03\)",
                 id="pitch-equals-disk"),
    pytest.param({"disk.radius_m": 0.02},
                 r"segment 1: pitch_radius_m \(0\.025\) must be smaller than disk\.radius_m \(0\.02\)",
                 id="pitch-outside-disk"),
    pytest.param({"segments.0.length_m": 0.25, "disk.thickness_m": 0.025},  # 0.25 / 10 is exactly 0.025
                 r"segment 1: disks are 25 mm apart but disk\.thickness_m \(0\.025\) is not smaller than that",
                 id="disk-as-thick-as-spacing"),
    pytest.param({"segments.1.n_disks": 100},
                 r"segment 2: disks are 2 mm apart but disk\.thickness_m \(0\.003\) is not smaller than that",
                 id="disks-thicker-than-spacing"),
    pytest.param({"segments": []}, r"a robot needs at least one \[\[segments\]\] table, got none", id="no-segments"),
    pytest.param({"gravity_m_s2": [0.0, -9.81]}, r"gravity_m_s2 must have 3 components, got 2", id="gravity-2"),
    pytest.param({"gravity_m_s2": [0.0, 0.0, -9.81, 0.0]}, r"gravity_m_s2 must have 3 components, got 4",
                 id="gravity-4"),
    pytest.param({"gravity_m_s2": [0.0, 0.0, math.nan]}, r"gravity_m_s2 must be three finite numbers",
                 id="gravity-nan"),
    # unknown keys
    pytest.param({"colour": "blue"},
                 r"unknown top-level key\(s\) \['colour'\]; allowed keys: \['backbone', 'disk', 'gravity_m_s2', "
                 r"'name', 'notes', 'segments', 'tendons'\]", id="unknown-top-level"),
    pytest.param({"backbone.density_kg_m3": 6450.0},
                 r"unknown key\(s\) \['density_kg_m3'\] in \[backbone\]; allowed keys: \['inner_radius_m', "
                 r"'linear_mass_kg_m', 'outer_radius_m', 'poisson_ratio', 'youngs_modulus_pa'\]",
                 id="unknown-in-backbone"),
    pytest.param({"segments.1.n_tendons": 3},
                 r"segment 2: unknown key\(s\) \['n_tendons'\] in the segment; allowed keys: \['length_m', 'n_disks', "
                 r"'pitch_radius_m', 'tendon_angles_deg'\]", id="unknown-in-segment"),
    pytest.param({"disk.radius_m": DROP, "disk.radius": 0.03},
                 r"unknown key\(s\) \['radius'\] in \[disk\]; allowed keys: \['mass_kg', 'radius_m', 'thickness_m'\]",
                 id="misspelt-in-disk"),
    pytest.param({"tendons.max_n": 100.0},
                 r"unknown key\(s\) \['max_n'\] in \[tendons\]; allowed keys: \['load_cell_range_n', "
                 r"'tendon_limit_n', 'working_limit_n'\]", id="unknown-in-tendons"),
    # wrong types
    pytest.param({"segments.0.length_m": "0.26"}, r"segment 1: length_m must be a number, got str '0\.26'",
                 id="string-for-number"),
    pytest.param({"backbone.youngs_modulus_pa": True},
                 r"backbone\.youngs_modulus_pa must be a number, got bool True", id="bool-for-number"),
    pytest.param({"tendons.working_limit_n": "147 N"}, r"tendons\.working_limit_n must be a number, got str",
                 id="string-with-unit"),
    pytest.param({"segments.1.n_disks": 10.0}, r"segment 2: n_disks must be an integer, got float 10\.0",
                 id="float-for-n_disks"),
    pytest.param({"segments.0.n_disks": True}, r"segment 1: n_disks must be an integer, got bool True",
                 id="bool-for-n_disks"),
    pytest.param({"segments.1.tendon_angles_deg": [30.0, 150.0, "270"]},
                 r"segment 2: tendon_angles_deg\[2\] must be a number, got str '270'", id="string-angle"),
    pytest.param({"segments.0.tendon_angles_deg": 90.0},
                 r"segment 1: tendon_angles_deg must be an array, got float 90\.0", id="scalar-angles"),
    pytest.param({"gravity_m_s2": [0.0, 0.0, "-9.81"]}, r"gravity_m_s2\[2\] must be a number, got str",
                 id="string-in-gravity"),
    pytest.param({"gravity_m_s2": [False, 0.0, -9.81]}, r"gravity_m_s2\[0\] must be a number, got bool",
                 id="bool-in-gravity"),
    pytest.param({"gravity_m_s2": -9.81}, r"gravity_m_s2 must be an array, got float", id="scalar-gravity"),
    pytest.param({"name": 7}, r"name must be a string, got int 7", id="number-for-name"),
    pytest.param({"notes": ["a"]}, r"notes must be a string, got list", id="list-for-notes"),
    pytest.param({"backbone": "nitinol"}, r"backbone must be a table, got str 'nitinol'", id="string-for-table"),
    pytest.param({"segments": {"length_m": 0.26}}, r"segments must be an array, got dict", id="table-for-segments"),
    pytest.param({"segments": [1]}, r"segment 1 must be a table, got int 1", id="number-for-segment"),
    # missing keys
    *[pytest.param({key: DROP}, rf"the robot description is missing the required key '{key}'", id=f"no-{key}")
      for key in ("name", "backbone", "disk", "tendons", "segments")],
    pytest.param({"segments.1.n_disks": DROP}, r"segment 2: the segment is missing the required key 'n_disks'",
                 id="no-n_disks"),
    pytest.param({"segments.0.tendon_angles_deg": DROP},
                 r"segment 1: the segment is missing the required key 'tendon_angles_deg'", id="no-angles"),
    pytest.param({"backbone.youngs_modulus_pa": DROP},
                 r"\[backbone\] is missing the required key 'youngs_modulus_pa'", id="no-E"),
    pytest.param({"disk.mass_kg": DROP}, r"\[disk\] is missing the required key 'mass_kg'", id="no-disk-mass"),
    pytest.param({"tendons.working_limit_n": DROP}, r"\[tendons\] is missing the required key 'working_limit_n'",
                 id="no-working-limit"),
]


@pytest.mark.parametrize("via", ENTRY_POINTS)
@pytest.mark.parametrize(("changes", "message"), INVALID)
def test_invalid_description_is_rejected_with_its_message(via, changes, message, tmp_path):
    with pytest.raises(RobotDescriptionError, match=message) as excinfo:
        build(via, edited(changes), tmp_path)
    if via == "load_toml":  # a file error names the file
        assert str(excinfo.value).startswith(str(tmp_path / "robot.toml") + ": ")


# Edits at the edge of what is allowed, and optional keys left out: accepted, with the
# value the user meant.
VALID = [
    pytest.param({}, lambda r: r == preset("default"), id="unchanged"),
    pytest.param({"tendons.working_limit_n": 294.0}, lambda r: r.tendons.working_limit_n == 294.0,
                 id="working-at-load-cell-range"),
    pytest.param({"backbone.poisson_ratio": 0.49}, lambda r: r.backbone.poisson_ratio == 0.49, id="nu-0.49"),
    pytest.param({"backbone.poisson_ratio": -0.99}, lambda r: r.backbone.poisson_ratio == -0.99, id="nu-minus0.99"),
    pytest.param({"backbone.inner_radius_m": 1.4e-3}, lambda r: r.backbone.inner_radius_m == 1.4e-3,
                 id="thin-tube"),
    pytest.param({"disk.mass_kg": 0, "backbone.linear_mass_kg_m": 0},
                 lambda r: r.disk.mass_kg == 0.0 and r.backbone.linear_mass_kg_m == 0.0, id="massless"),
    pytest.param({"segments.0.n_disks": 1}, lambda r: r.segments[0].n_disks == 1 and r.n_disks == 11,
                 id="one-disk"),
    pytest.param({"segments.0.tendon_angles_deg": [10.0, 10.5, 200.0]},  # holes 0.22 mm apart
                 lambda r: r.segments[0].tendon_angles_deg == (10.0, 10.5, 200.0), id="holes-close-but-apart"),
    pytest.param({"segments.1.tendon_angles_deg": [0, 72, 144, 216, 288]},
                 lambda r: r.n_tendons == 8 and r.segments[1].tendon_angles_deg == (0.0, 72.0, 144.0, 216.0, 288.0)
                 and all(isinstance(a, float) for a in r.segments[1].tendon_angles_deg), id="five-integer-angles"),
    pytest.param({"segments.0.length_m": 1}, lambda r: type(r.segments[0].length_m) is float
                 and r.segments[0].length_m == 1.0, id="integer-length"),
    pytest.param({"gravity_m_s2": [0, 0, -10]}, lambda r: r.gravity_m_s2 == (0.0, 0.0, -10.0)
                 and all(type(g) is float for g in r.gravity_m_s2), id="integer-gravity"),
    pytest.param({"gravity_m_s2": DROP}, lambda r: r.gravity_m_s2 == (0.0, 0.0, -9.81), id="no-gravity"),
    pytest.param({"notes": DROP}, lambda r: r.notes == "", id="no-notes"),
    pytest.param({"backbone.inner_radius_m": DROP}, lambda r: r.backbone.inner_radius_m == 0.0, id="no-inner"),
    pytest.param({"tendons.load_cell_range_n": DROP, "tendons.tendon_limit_n": DROP},
                 lambda r: (r.tendons.load_cell_range_n, r.tendons.tendon_limit_n) == (294.0, 394.0),
                 id="no-hardware-limits"),
]


@pytest.mark.parametrize("via", ENTRY_POINTS)
@pytest.mark.parametrize(("changes", "check"), VALID)
def test_valid_edit_is_accepted(via, changes, check, tmp_path):
    assert check(build(via, edited(changes), tmp_path))


@pytest.mark.parametrize("text", ["name = ", "[backbone\nyoungs_modulus_pa = 1", 'name = "a"\nname = "b"'])
def test_malformed_toml_is_rejected(text, tmp_path):
    with pytest.raises(RobotDescriptionError, match=r"^not valid TOML: "):
        loads_toml(text)
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(RobotDescriptionError, match=r"bad\.toml: not valid TOML: "):
        load_toml(path)


def test_missing_file_is_rejected(tmp_path):
    with pytest.raises(RobotDescriptionError, match=r"cannot read robot file .*absent\.toml: No such file"):
        load_toml(tmp_path / "absent.toml")


@pytest.mark.parametrize("data", [[], "default", None])
def test_description_must_be_a_table(data):
    with pytest.raises(RobotDescriptionError, match=r"robot description must be a table"):
        from_dict(data)


# --- 2. TOML round trip -----------------------------------------------------------------------
ROBOTS = [pytest.param(lambda name=name: preset(name), id=name) for name in sorted(PRESETS)]
ROBOTS.append(pytest.param(three_segment_robot, id="three-by-four"))


@pytest.mark.parametrize("make", ROBOTS)
def test_toml_round_trip_gives_an_equal_robot(make, tmp_path):
    robot = make()
    path = tmp_path / "arm.toml"
    save_toml(robot, path)
    loaded = load_toml(path)
    assert loaded == robot
    assert loads_toml(dumps_toml(robot)) == robot
    assert from_dict(to_dict(robot)) == robot
    # == would not tell 10 from 10.0, nor 90 from 90.0
    for r in (robot, loaded):
        assert all(type(s.n_disks) is int for s in r.segments)
        assert all(type(a) is float for s in r.segments for a in s.tendon_angles_deg)
        assert all(type(g) is float for g in r.gravity_m_s2)
        assert type(r.segments) is tuple and type(r.gravity_m_s2) is tuple


def test_more_segments_and_tendons_are_possible():
    robot = loads_toml(dumps_toml(three_segment_robot()))
    assert (robot.n_segments, robot.n_tendons, robot.n_disks) == (3, 12, 19)
    assert robot.tendon_end_disk.tolist() == [5] * 4 + [13] * 4 + [19] * 4
    assert robot.tendon_segment.tolist() == [0] * 4 + [1] * 4 + [2] * 4
    assert robot.tendon_radii_m.tolist() == [0.008] * 4 + [0.009] * 4 + [0.0085] * 4
    assert robot.notes == 'A test arm.\nIts notes have "quotes" and two lines.'


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_dumped_toml_holds_the_keys_a_user_edits(name):
    robot = preset(name)
    text = dumps_toml(robot)
    lines = text.splitlines()
    for table in ("[backbone]", "[disk]", "[tendons]"):
        assert table in lines
    assert lines.count("[[segments]]") == robot.n_segments
    keys = {line.split(" = ")[0] for line in lines if " = " in line}
    assert {"name", "notes", "gravity_m_s2", "length_m", "n_disks", "pitch_radius_m", "tendon_angles_deg",
            "youngs_modulus_pa", "poisson_ratio", "outer_radius_m", "inner_radius_m", "linear_mass_kg_m",
            "mass_kg", "radius_m", "thickness_m", "working_limit_n", "load_cell_range_n",
            "tendon_limit_n"} <= keys
    assert tomllib.loads(text) == to_dict(robot)


# --- 3. presets and derived quantities --------------------------------------------------------
def test_rao2021_preset_holds_the_published_numbers():
    r = preset("rao2021")
    assert r.name == "rao2021"
    assert r.n_segments == 2
    for s in r.segments:
        assert s.length_m == 0.2
        assert s.n_disks == 10
        assert s.pitch_radius_m == 0.010
        assert s.tendon_angles_deg == (90.0, -30.0, 210.0)
    assert r.backbone.youngs_modulus_pa == 54e9
    assert r.backbone.poisson_ratio == 0.3
    assert r.backbone.outer_radius_m == 0.7e-3
    assert r.backbone.inner_radius_m == 0.0  # solid rod
    assert r.backbone.linear_mass_kg_m == 0.0115
    assert r.disk.mass_kg == 0.2e-3
    assert r.gravity_m_s2 == (0.0, 0.0, 0.0)


def test_default_preset_is_upright_within_half_the_load_cell_range():
    r = preset("default")
    assert r.name == "default"
    assert r.gravity_m_s2 == (0.0, 0.0, -9.81)
    assert LOAD_CELL_RANGE_N == 294.0
    assert r.tendons.working_limit_n <= 147.0
    assert r.tendons.working_limit_n <= LOAD_CELL_RANGE_N / 2
    assert r.n_tendons == 6


@pytest.mark.parametrize("disk", [1, 10, 11, 20])
def test_default_preset_has_no_coincident_holes_on_any_disk(disk):
    # distal tendons pass through every proximal disk, so disk 1 carries all six holes
    r = preset("default")
    assert len(hole_gaps_m(r, disk)) == (15 if disk <= 10 else 3)
    assert min(hole_gaps_m(r, disk)) > _MIN_HOLE_GAP_M


def test_second_moment_of_rod_and_tube():
    rod = Backbone(youngs_modulus_pa=54e9, poisson_ratio=0.3, outer_radius_m=2e-3, linear_mass_kg_m=0.0)
    tube = Backbone(youngs_modulus_pa=54e9, poisson_ratio=0.3, outer_radius_m=2e-3, linear_mass_kg_m=0.0,
                    inner_radius_m=1e-3)
    assert rod.second_moment_m4 == close(math.pi * (2e-3) ** 4 / 4)
    assert rod.second_moment_m4 == close(4 * math.pi * 1e-12)  # pi 16e-12 / 4
    assert tube.second_moment_m4 == close(math.pi * ((2e-3) ** 4 - (1e-3) ** 4) / 4)
    assert tube.second_moment_m4 == close(15 / 16 * rod.second_moment_m4)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_stiffnesses_follow_from_e_nu_and_i(name):
    b = preset(name).backbone
    assert b.bending_stiffness_nm2 == close(b.youngs_modulus_pa * b.second_moment_m4)
    assert b.shear_modulus_pa == close(b.youngs_modulus_pa / (2 * (1 + b.poisson_ratio)))
    assert b.torsional_stiffness_nm2 == close(b.shear_modulus_pa * 2 * b.second_moment_m4)


def test_rao2021_stiffness_values():
    b = preset("rao2021").backbone
    assert b.second_moment_m4 == close(1.88574e-13, rel=1e-5)  # pi (0.7 mm)^4 / 4
    assert b.bending_stiffness_nm2 == close(1.01830e-2, rel=1e-5)  # 54 GPa * I
    assert b.shear_modulus_pa == close(20.7692e9, rel=1e-5)  # 54 GPa / 2.6


def test_rao2021_tendon_bookkeeping():
    r = preset("rao2021")
    assert r.tendon_end_disk.tolist() == [10, 10, 10, 20, 20, 20]
    assert r.tendon_segment.tolist() == [0, 0, 0, 1, 1, 1]
    assert r.disk_segment.tolist() == [0] * 10 + [1] * 10
    assert r.n_disks == 20


@pytest.mark.parametrize("make", ROBOTS)
def test_tendon_holes_lie_on_the_pitch_circle_at_their_angle(make):
    r = make()
    holes = r.tendon_holes_m
    assert holes.shape == (r.n_tendons, 3)
    radii = [s.pitch_radius_m for s in r.segments for _ in s.tendon_angles_deg]
    angles = np.deg2rad([a for s in r.segments for a in s.tendon_angles_deg])
    np.testing.assert_allclose(np.linalg.norm(holes, axis=1), radii, rtol=1e-12)
    np.testing.assert_allclose(holes[:, 2], 0.0)
    diff = np.arctan2(holes[:, 1], holes[:, 0]) - angles
    np.testing.assert_allclose(np.angle(np.exp(1j * diff)), 0.0, atol=1e-12)


@pytest.mark.parametrize("make", ROBOTS)
def test_subsegments_split_each_segment_evenly(make):
    r = make()
    lengths = r.subsegment_lengths_m
    assert lengths.shape == (r.n_disks,)
    assert lengths.sum() == close(r.total_length_m)
    assert r.total_length_m == close(sum(s.length_m for s in r.segments))
    start = 0
    for s in r.segments:
        np.testing.assert_allclose(lengths[start:start + s.n_disks], s.length_m / s.n_disks, rtol=1e-12)
        start += s.n_disks


# --- 4. loading by name or path, gravity -----------------------------------------------------
@pytest.mark.parametrize("name", sorted(PRESETS))
def test_load_by_preset_name(name):
    assert load(name) == preset(name)
    assert load(name).name == name


@pytest.mark.parametrize("as_str", [True, False])
def test_load_by_path(as_str, tmp_path):
    robot = three_segment_robot()
    path = tmp_path / "my_arm.toml"
    save_toml(robot, path)
    assert load(str(path) if as_str else path) == robot


def test_load_by_path_without_toml_suffix(tmp_path):
    path = tmp_path / "arm.cfg"
    save_toml(preset("rao2021"), path)
    assert load(path) == preset("rao2021")


def test_load_unknown_name_lists_the_presets():
    with pytest.raises(RobotDescriptionError,
                       match=r"'nonsense' is neither a preset \(\['default', 'long', 'rao2021'\]\) nor an existing \.toml file"):
        load("nonsense")


def test_load_missing_toml_file_says_it_cannot_read_it(tmp_path):
    with pytest.raises(RobotDescriptionError, match=r"cannot read robot file .*gone\.toml"):
        load(tmp_path / "gone.toml")


def test_unknown_preset_lists_the_presets():
    with pytest.raises(RobotDescriptionError, match=r"unknown preset 'x'; available: \['default', 'long', 'rao2021'\]"):
        preset("x")


def test_presets_are_fresh_and_frozen():
    a, b = preset("default"), preset("default")
    assert a == b
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.gravity_m_s2 = (0.0, 0.0, 0.0)


def test_with_gravity_returns_a_copy_and_leaves_the_original():
    original = preset("default")
    off = original.with_gravity((0, 0, 0))
    assert off.gravity_m_s2 == (0.0, 0.0, 0.0)
    assert original.gravity_m_s2 == (0.0, 0.0, -9.81)
    assert original == preset("default")
    assert off == dataclasses.replace(original, gravity_m_s2=(0.0, 0.0, 0.0))
    assert off != original


def test_with_gravity_validates_the_vector():
    with pytest.raises(RobotDescriptionError, match=r"gravity_m_s2 must have 3 components, got 2"):
        preset("default").with_gravity((0.0, -9.81))


@pytest.mark.parametrize("n_disks", [2.5, True, "10"])
def test_segment_built_in_python_checks_its_disk_count(n_disks):
    with pytest.raises(RobotDescriptionError, match=r"n_disks must be an integer >= 1"):
        Segment(length_m=0.26, n_disks=n_disks, pitch_radius_m=0.025, tendon_angles_deg=(0, 120, 240))


def test_disk_as_thick_as_an_inexact_spacing_is_rejected():
    """0.26 / 10 is 0.026000000000000002 in floating point: a 26 mm disk still does not fit."""
    with pytest.raises(RobotDescriptionError, match=r"segment 1: disks are 26 mm apart"):
        from_dict(edited({"segments.0.length_m": 0.26, "disk.thickness_m": 0.026}))
