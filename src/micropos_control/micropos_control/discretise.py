"""Zero-order-hold discretisation of one table axis.

The continuous axis model (from :meth:`micropos_plant.params.AxisParams.continuous_model`) is::

    dx/dt = A x + B u + E f,    y = C x,    x = [gamma (rad), omega (rad/s), i (A)]

with ``u`` the DA voltage (V) and ``f`` a force on the rack (N, e.g. Coulomb friction). Both ``u`` and
``f`` are held constant over one sample period ``T`` (zero-order hold), which gives::

    x[k+1] = Ad x[k] + Bd u[k] + Ed f[k],    y[k] = C x[k]
    Ad = e^{A T},   Bd = int_0^T e^{A s} ds B,   Ed = int_0^T e^{A s} ds E

computed exactly from the exponential of the augmented matrix ``[[A, B, E], [0, 0, 0]] T`` (Van Loan).
The output ``y`` is the pinion angle (rad); the table position is ``r * gamma`` (m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from operator import mul

import numpy as np
import scipy.linalg

from micropos_plant.params import AxisParams


def zoh(a: np.ndarray, b: np.ndarray, sample_period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH discretisation of ``dx/dt = a x + b w``: returns ``(e^{aT}, int_0^T e^{as} ds b)``.

    ``a`` is (n, n), ``b`` is (n, m) (all inputs held over the period); returns (n, n) and (n, m).
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"zoh: a must be square, got shape {a.shape}")
    if b.ndim != 2 or b.shape[0] != a.shape[0]:
        raise ValueError(f"zoh: b must have {a.shape[0]} rows, got shape {b.shape}")
    if not (isinstance(sample_period_s, (int, float)) and math.isfinite(sample_period_s) and sample_period_s > 0):
        raise ValueError(f"zoh: sample_period_s must be a finite positive number, got {sample_period_s!r}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError("zoh: a and b must be finite")
    n, m = b.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = a
    aug[:n, n:] = b
    phi = scipy.linalg.expm(aug * sample_period_s)
    return phi[:n, :n], phi[:n, n:]


@dataclass(frozen=True)
class DiscreteAxisModel:
    """Discrete model of one axis: ``x+ = Ad x + Bd u + Ed f``, ``y = C x`` (see module docstring).

    ``ad`` (3, 3), ``bd`` (3, 1) rad/V, rad/s/V, A/V per step; ``ed`` (3, 1) per N; ``c`` (1, 3);
    ``sample_period_s`` T (s); ``pinion_radius_m`` r (m): position = r * gamma.
    """

    ad: np.ndarray
    bd: np.ndarray
    ed: np.ndarray
    c: np.ndarray
    sample_period_s: float
    pinion_radius_m: float

    @property
    def order(self) -> int:
        """Number of states n (3)."""
        return self.ad.shape[0]

    @cached_property
    def _input_columns(self) -> tuple[np.ndarray, np.ndarray]:
        """``(Bd[:, 0], Ed[:, 0])`` as contiguous (n,) vectors, for :meth:`step` (computed once)."""
        return np.ascontiguousarray(self.bd[:, 0]), np.ascontiguousarray(self.ed[:, 0])

    def step(self, x: np.ndarray, u: float, f: float = 0.0) -> np.ndarray:
        """One period: ``Ad x + Bd u + Ed f`` for a state (3,); returns (3,)."""
        b, e = self._input_columns
        return self.ad @ np.asarray(x, dtype=float) + b * u + e * f

    @cached_property
    def _rows(self) -> tuple[tuple[tuple[float, ...], float, float], ...]:
        """Per state i: (row i of Ad, Bd[i, 0], Ed[i, 0]) as Python floats, for :meth:`step_floats` (computed once)."""
        return tuple((tuple(a), b, e) for a, b, e in zip(self.ad.tolist(), self.bd[:, 0].tolist(),
                                                          self.ed[:, 0].tolist(), strict=True))

    def step_floats(self, x: list[float], u: float, f: float = 0.0) -> list[float]:
        """:meth:`step` on a state given as n Python floats, returning n floats: the form of the 1 ms loop.

        The same products and sums in float arithmetic without numpy's per-call cost (a few microseconds per
        call, three to four times the arithmetic at n = 3, and more when the loop runs with cold caches):
        ``x+_i = sum_j Ad_ij x_j + Bd_i u + Ed_i f``, each sum taken left to right.
        """
        return [sum(map(mul, a, x)) + b * u + e * f for a, b, e in self._rows]

    def velocity_next(self, x: list[float], u: float, f: float = 0.0) -> float:
        """Component 1 (omega, rad/s) of :meth:`step_floats` alone."""
        a, b, e = self._rows[1]
        return sum(map(mul, a, x)) + b * u + e * f

    def transfer_zeros(self) -> np.ndarray:
        """Zeros of the transfer function u -> gamma: roots of the numerator of ``C (zI - Ad)^-1 Bd``.

        The numerator is ``det([[zI - Ad, -Bd], [C, 0]])``, a polynomial of degree <= n - 1 obtained
        here from ``C adj(zI - Ad) Bd = det(zI - Ad) C (zI - Ad)^-1 Bd`` evaluated by the Faddeev-LeVerrier
        recursion (exact coefficients, no root-finding on the full system). Returns the zeros (complex).
        """
        n = self.order
        # Faddeev-LeVerrier: adj(zI - A) = sum_k z^(n-1-k) M_k, M_0 = I, M_k = A M_{k-1} + c_k I
        m_k = np.eye(n)
        coeffs = [float((self.c @ m_k @ self.bd)[0, 0])]
        char = [1.0]
        for k in range(1, n):
            am = self.ad @ m_k
            ck = -np.trace(am) / k
            char.append(ck)
            m_k = am + ck * np.eye(n)
            coeffs.append(float((self.c @ m_k @ self.bd)[0, 0]))
        num = np.array(coeffs)
        nz = np.flatnonzero(np.abs(num) > 1e-300)
        if nz.size == 0:
            return np.array([], dtype=complex)
        return np.roots(num[nz[0]:]).astype(complex)


def discretise(axis: AxisParams, sample_period_s: float) -> DiscreteAxisModel:
    """ZOH model of one axis from its parameters (the same file the plant uses).

    ``axis`` gives ``A, B, E, C`` via :meth:`AxisParams.continuous_model`; ``sample_period_s`` is T (s).
    """
    a, b, e, c = axis.continuous_model()
    ad, bed = zoh(a, np.hstack([b, e]), sample_period_s)
    return DiscreteAxisModel(ad=ad, bd=bed[:, :1].copy(), ed=bed[:, 1:].copy(), c=c.copy(),
                             sample_period_s=float(sample_period_s), pinion_radius_m=axis.pinion_radius_m)
