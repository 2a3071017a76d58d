"""What a table move does to the measured eccentricity: a 2x2 map, from the model, then learned from the moves.

Pure core (no rclpy). The centring measures the part-centre offset ``e`` (m, table frame) at the table position
``p = (x, y)`` (m, the controllers' estimates). Near the centre, linearly::

    e(p) = e0 + M p,      M0 = g [ex ey] = [[1, sin eps], [0, cos eps]]   (g = 1)

with ``ex, ey`` the slides' directions (eps their orthogonality error, the model's) and ``g`` the pick-up's gain.
The correction that centres the part is the move ``-D`` with ``M D = e``. A real table's ``M`` differs from the
model's: a pick-up gain 1 % off leaves 1 % of every correction. After each move ``dp`` with the change ``de`` it
caused, the map takes the least change that explains it (Broyden's rank-one secant update)::

    M <- M + (de - M dp) dp^T / (dp^T dp)

and the next correction uses it. A pure gain error is learned exactly by the first move, because every later
residual lies along that first move's image. A squareness error is learned along the moves made. The update is
refused when the move is shorter than ``min_move_m``: sensor noise over a short move would teach noise. It is
also refused when the gain it implies along the move, ``(de . M0 dp) / |M0 dp|^2``, lies outside
``[1/max_gain_ratio, max_gain_ratio]``: the part slipped, or the measurement was bad, and the map is kept.
"""

from __future__ import annotations

import math

import numpy as np


class MoveMap:
    """The 2x2 map from table moves to measured eccentricity changes (module docstring)."""

    def __init__(self, orthogonality_error_rad: float, min_move_m: float = 1e-5, max_gain_ratio: float = 1.5):
        for name, v in (("orthogonality_error_rad", orthogonality_error_rad), ("min_move_m", min_move_m),
                        ("max_gain_ratio", max_gain_ratio)):
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f"{name} must be a finite number, got {v!r}")
        if abs(orthogonality_error_rad) >= 0.5 or min_move_m <= 0.0 or max_gain_ratio <= 1.0:
            raise ValueError("need |orthogonality_error_rad| < 0.5, min_move_m > 0 and max_gain_ratio > 1")
        eps = float(orthogonality_error_rad)
        self.model = np.array([[1.0, math.sin(eps)], [0.0, math.cos(eps)]])
        self.matrix = self.model.copy()
        self.min_move_m = float(min_move_m)
        self.max_gain_ratio = float(max_gain_ratio)

    def correction(self, e: tuple[float, float]) -> tuple[float, float]:
        """``D`` (m) with ``M D = e``: moving the table by ``-D`` centres the part."""
        d = np.linalg.solve(self.matrix, np.asarray(e, dtype=float))
        return float(d[0]), float(d[1])

    def learn(self, dp: tuple[float, float], de: tuple[float, float]) -> str | None:
        """Update from a move ``dp`` (m) and the change ``de`` (m) it made; returns what was learned, or None."""
        dp_v, de_v = np.asarray(dp, dtype=float), np.asarray(de, dtype=float)
        if not (np.all(np.isfinite(dp_v)) and np.all(np.isfinite(de_v))):
            return None
        n2 = float(dp_v @ dp_v)
        if n2 < self.min_move_m ** 2:
            return None
        image = self.model @ dp_v
        gain = float(de_v @ image) / float(image @ image)
        if not 1.0 / self.max_gain_ratio <= gain <= self.max_gain_ratio:
            return None
        updated = self.matrix + np.outer(de_v - self.matrix @ dp_v, dp_v) / n2
        if abs(np.linalg.det(updated)) < 0.25 * abs(np.linalg.det(self.model)):
            return None
        self.matrix = updated
        return f"move map learned from a {math.sqrt(n2) * 1e6:.1f} um move (gain {gain:.4f} along it)"
