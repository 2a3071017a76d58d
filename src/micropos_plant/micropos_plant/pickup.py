"""The pick-up: its stylus arm (the paper's eqs. (8)-(9)) and its electronics (range, resolution, noise).

Pure core (no rclpy). One model for the simulation and for the estimator: :class:`PickupArm` gives the
exact discrete model ``s_{k+1} = F s_k + G q_k``, ``y_k = H s_k`` that both use.

Arm, eq. (8): ``Ja theta'' + Ba theta' + ka theta = Fa L`` (Ja kg m^2, Ba N m s/rad, ka N m/rad, L m,
Fa the stylus force in N).

Contact model, eq. (9) as we close it: the stylus is held on the surface by the preload ``Fa0``
(``contact_force_n``), which alone sets the arm's rest angle ``theta0 = Fa0 L / ka``, zeroed by the gauge.
A surface displacement ``q`` (m) under the stylus moves the point the stylus is pressed against, and the
stylus force changes by the force that holds the arm there statically, ``Fa = Fa0 + ka q / L^2``: the contact
is taken as stiff (the stylus neither indents the surface nor leaves it). In the deflection
``d = L (theta - theta0)`` (m, positive outwards)::

    d'' + (Ba/Ja) d' + (ka/Ja) d = (ka/Ja) q

so the deflection follows the surface through a second-order low-pass with the arm's natural frequency
``wn = sqrt(ka/Ja)``, damping ratio ``zeta = Ba / (2 sqrt(ka Ja))`` and unit static gain. State
``s = [d (m), d' (m/s)]``; continuous ``s' = Ac s + Bc q`` with ``Ac = [[0, 1], [-wn^2, -2 zeta wn]]``,
``Bc = [0, wn^2]^T``; the surface is held over a sample period (ZOH), so
``[[F, G], [0, 1]] = expm([[Ac, Bc], [0, 0]] T)`` exactly; ``H = [1, 0]``.

The stylus stays in contact while the preload can accelerate the arm with the surface,
``|d''| <= Fa0 L^2 / Ja`` (:attr:`PickupArm.lift_off_acceleration`); at a few rpm the surface's radial
acceleration is orders of magnitude below it, and the model does not simulate lift-off.

Electronics (:class:`PickupSensor`): ``y = clip(gain d + noise_m n, -range, +range)`` quantised to
``resolution_m``; ``over_range`` when the true deflection is beyond ``+-range_m``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from micropos_plant.params import PickupParams
from micropos_plant.sensors import GaussianBlock


class PickupArm:
    """Exact discrete model of the stylus arm (see the module docstring). Shapes: F (2, 2), G (2, 1), H (1, 2)."""

    def __init__(self, params: PickupParams, sample_period_s: float) -> None:
        if not isinstance(params, PickupParams):
            raise TypeError(f"params must be PickupParams, got {type(params).__name__}")
        if not (isinstance(sample_period_s, (int, float)) and math.isfinite(sample_period_s)
                and sample_period_s > 0.0):
            raise ValueError(f"sample_period_s must be a finite number > 0, got {sample_period_s!r}")
        self.params = params
        self.sample_period_s = float(sample_period_s)
        ja, ba, ka = params.arm_inertia_kg_m2, params.arm_damping_n_m_s_per_rad, params.arm_stiffness_n_m_per_rad
        self._wn = math.sqrt(ka / ja)
        self._zeta = ba / (2.0 * math.sqrt(ka * ja))
        Ac, Bc, _ = self.continuous_model()
        aug = np.zeros((3, 3))
        aug[:2, :2] = Ac
        aug[:2, 2:] = Bc
        phi = expm(aug * self.sample_period_s)
        self.F = phi[:2, :2].copy()
        self.G = phi[:2, 2:].copy()
        self.H = np.array([[1.0, 0.0]])
        self.F.setflags(write=False)
        self.G.setflags(write=False)
        self.H.setflags(write=False)
        (self._f00, self._f01), (self._f10, self._f11) = self.F.tolist()
        self._g0, self._g1 = self.G[:, 0].tolist()

    def continuous_model(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(Ac (2, 2), Bc (2, 1), H (1, 2))`` of ``s' = Ac s + Bc q``, ``d = H s``."""
        wn, zeta = self._wn, self._zeta
        return (np.array([[0.0, 1.0], [-wn * wn, -2.0 * zeta * wn]]), np.array([[0.0], [wn * wn]]),
                np.array([[1.0, 0.0]]))

    @property
    def natural_frequency_hz(self) -> float:
        """``sqrt(ka/Ja) / (2 pi)`` (Hz)."""
        return self._wn / (2.0 * math.pi)

    @property
    def damping_ratio(self) -> float:
        """``Ba / (2 sqrt(ka Ja))``."""
        return self._zeta

    @property
    def steady_state_gain(self) -> float:
        """Static gain from surface to deflection of the discrete model, ``H (I - F)^-1 G`` (1 by construction)."""
        return float((self.H @ np.linalg.solve(np.eye(2) - self.F, self.G))[0, 0])

    @property
    def rest_angle_rad(self) -> float:
        """Rest angle the preload sets, ``Fa0 L / ka`` (rad), zeroed by the gauge."""
        p = self.params
        return p.contact_force_n * p.arm_length_m / p.arm_stiffness_n_m_per_rad

    @property
    def lift_off_acceleration(self) -> float:
        """Stylus-tip acceleration (m/s^2) beyond which the preload cannot keep contact, ``Fa0 L^2 / Ja``."""
        p = self.params
        return p.contact_force_n * p.arm_length_m ** 2 / p.arm_inertia_kg_m2

    def rest_state(self, surface: float) -> tuple[float, float]:
        """Equilibrium state under a constant surface displacement ``q``: ``(q, 0)``."""
        return (float(surface), 0.0)

    def step(self, s: tuple[float, float], surface: float) -> tuple[float, float]:
        """``s_{k+1} = F s_k + G q_k`` for state ``s = (d m, d' m/s)`` and surface displacement ``q_k`` (m)."""
        d, v = s
        return (self._f00 * d + self._f01 * v + self._g0 * surface,
                self._f10 * d + self._f11 * v + self._g1 * surface)

    @staticmethod
    def output(s: tuple[float, float]) -> float:
        """Deflection ``H s`` (m)."""
        return s[0]


class PickupSensor:
    """Pick-up electronics: noise, range (clip and flag) and resolution; randomness from ``rng`` only."""

    def __init__(self, params: PickupParams, rng: np.random.Generator) -> None:
        self.params = params
        self._range = params.range_m
        self._res = params.resolution_m
        self._inv_res = 1.0 / params.resolution_m
        self._sigma = params.noise_m
        self._gain = params.gain
        self._noise = GaussianBlock(rng)

    def measure(self, deflection: float) -> tuple[float, bool]:
        """``(measured deflection m, over_range)`` for the true deflection (m)."""
        if not math.isfinite(deflection):
            raise ValueError(f"pick-up deflection must be a finite number (m), got {deflection!r}")
        rng = self._range
        over = deflection > rng or deflection < -rng
        y = self._gain * deflection + self._sigma * self._noise.next()
        y = rng if y > rng else (-rng if y < -rng else y)
        return self._res * math.floor(y * self._inv_res + 0.5), over
