"""The part's orientations for an error separation: on the table, in the separation's sense, and its pose.

Pure core (numpy only). Angles in rad (counter-clockwise positive, REP 103), offsets in m.

The part is turned on the table to orientations ``psi_n = 2 pi n / N`` (:func:`table_orientations`). Re-orienting
turns it about the table's centring point (as :meth:`micropos_plant.geometry.MachineGeometry.rotate_part`): at
orientation ``psi`` its offset is ``Rot(psi) e0`` (:func:`part_pose`). :func:`micropos_pickup.separation.separate`
takes the orientation ``phi_n`` of the part's form in the spindle frame: ``phi_n = psi_n`` on a rotating-stylus
machine, ``phi_n = -psi_n`` on a rotating-table one, where the probe reads the part at ``-theta``
(:func:`separation_orientations`).
"""

from __future__ import annotations

import math

import numpy as np

from micropos_pickup.separation import equally_spaced_orientations
from micropos_plant.params import MACHINE_KINDS


def part_pose(placement_offset_m: tuple[float, float], psi_rad: float) -> tuple[float, float, float]:
    """``(orientation, offset_x, offset_y)`` of the part turned by ``psi`` about the table's centring point."""
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    ox, oy = placement_offset_m
    return float(psi_rad), c * ox - s * oy, s * ox + c * oy


def table_orientations(count: int) -> np.ndarray:
    """``psi_n = 2 pi n / count`` (rad): the part's orientations on the table."""
    return equally_spaced_orientations(count)


def separation_orientations(psi_rad, machine_kind: str) -> np.ndarray:
    """The orientations ``phi_n`` in separation.py's sense for table orientations ``psi_n``: ``psi`` (rotating
    stylus) or ``-psi`` (rotating table, where the probe reads the part at ``-theta``)."""
    if machine_kind not in MACHINE_KINDS:
        raise ValueError(f"machine_kind must be one of {MACHINE_KINDS}, got {machine_kind!r}")
    psi = np.asarray(psi_rad, dtype=float)
    return -psi if machine_kind == "rotating-table" else psi.copy()
