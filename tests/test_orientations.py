"""micropos_pickup.orientations: the part's orientations on the table, in the separation's sense, and its pose.

Checked against the plant's own geometry (MachineGeometry.rotate_part) and the roots of unity.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.separation_machine import separation_machine

from micropos_pickup.orientations import part_pose, separation_orientations, table_orientations
from micropos_plant.geometry import MachineGeometry


def test_part_pose_turns_the_part_about_the_centring_point():
    params = separation_machine()
    offset = (3e-5, -2e-5)
    for psi in (0.4, 2.0, -1.3):
        g = MachineGeometry(params)
        g.set_part_pose(0.0, *offset)
        g.rotate_part(psi)
        assert part_pose(offset, psi) == pytest.approx((g.orientation, *g.offset), abs=1e-18)


@pytest.mark.parametrize("count", [2, 3, 12, 72])
def test_table_orientations_are_the_n_equal_turns_from_zero(count):
    psi = table_orientations(count)
    assert psi.shape == (count,) and psi[0] == 0.0
    assert np.all(np.diff(psi) > 0) and psi[-1] < 2 * math.pi
    roots = np.exp(1j * psi)                                   # the count-th roots of unity, each once
    np.testing.assert_allclose(roots ** count, 1.0, rtol=0, atol=1e-12)
    assert abs(roots.sum()) < 1e-12


def test_separation_orientations_follow_the_machine_kind():
    psi = table_orientations(6)
    stylus = separation_orientations(psi, "rotating-stylus")
    table = separation_orientations(psi, "rotating-table")
    np.testing.assert_array_equal(stylus, psi)
    np.testing.assert_array_equal(table, -psi)
    stylus[1] = 99.0                                           # a copy: the caller's angles stay
    assert psi[1] != 99.0
    with pytest.raises(ValueError, match="machine_kind"):
        separation_orientations(psi, "rotating-part")
