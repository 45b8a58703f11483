"""The twin's generator against a Cosserat-rod reference (SoRoSim static shapes of a steel
and a TPU rod under gravity and two wrenches). The data live in ../shared/data, outside the
package; CI has them."""

import numpy as np
import pytest

from tdcr_twin.validation.rods import FILE_TO_BASE, SOROSIM_RODS, load_sorosim_statics
from tdcr_twin.validation.rods import rod_tip_errors

from tests.shared_data import DATA, missing


def shapes(which, n):
    path = DATA / "sorosim_statics" / SOROSIM_RODS[which]["file"]
    if not path.exists():
        missing(path, "Cosserat-rod reference data")
    return load_sorosim_statics(path)[:n]


def test_reader_maps_the_file_frame_to_z_up():
    s = shapes("steel", 500)
    assert len(s) == 500
    for sh in s[:20]:
        assert np.linalg.norm(sh.gravity) == pytest.approx(9.81, rel=1e-3)
        np.testing.assert_allclose(sh.stations[0], 0, atol=1e-12)  # clamped base at the origin
        assert sh.tip[2] > 0.3  # the rod points up the z axis
        # First half's end and second half's start are the same point.
        np.testing.assert_allclose(sh.stations[6], sh.stations[7], atol=1e-12)
    assert np.allclose(FILE_TO_BASE @ FILE_TO_BASE.T, np.eye(3))


def test_steel_rod_tip_error_within_targets():
    """With the twin's own discretization (2 links per subsegment, no torsion joints).
    Target: mean <= 0.3 %, max <= 1 % of the rod length (bench/studies/cosserat_rods.py: all 500)."""
    e = rod_tip_errors("steel", shapes("steel", 30)) / SOROSIM_RODS["steel"]["length_m"]
    assert e.mean() <= 0.003
    assert e.max() <= 0.01


def test_tpu_rod_is_close_too():
    e = rod_tip_errors("tpu", shapes("tpu", 10)) / SOROSIM_RODS["tpu"]["length_m"]
    assert e.mean() <= 0.003 and e.max() <= 0.01


def test_rod_error_shrinks_with_more_links():
    s = shapes("steel", 8)
    coarse = rod_tip_errors("steel", s, n_disks_per_half=5, links_per_subsegment=1).mean()
    fine = rod_tip_errors("steel", s, n_disks_per_half=5, links_per_subsegment=4).mean()
    assert fine < 0.5 * coarse
