"""The pick-up's frequency response on a revolution's harmonics, and dividing it out of a measured profile.

Pure core (numpy only). SI units: profiles in m, frequencies in Hz.

The profile is read through the stylus arm (and the Kalman filter for ``signal: estimate``), which delays and
scales harmonic ``k`` by ``H(k f) = H_arm(k f) H_filter(k f)`` (``f`` the spindle's revolutions per second; the
arm's exact discrete model with its one-sample delay, the stationary filter's response; ``z = exp(i 2 pi k f T)``):

    H_arm(z) = H (z I - F)^-1 G                    (micropos_plant.pickup.PickupArm: F, G, H)
    H_filter(z) = e1^T (I - A z^-1)^-1 K,  A = (I - K H) Phi   (stationary gain K of micropos_pickup.estimator)

:func:`pickup_response` gives ``H(k f)`` for every ``k = 0 .. M//2`` at once; :func:`divide_response` divides
each harmonic of a resampled profile by it, ``X(k) <- X(k) / H(k f)``.
"""

from __future__ import annotations

import math

import numpy as np

from micropos_pickup.estimator import steady_state, tuning
from micropos_plant.pickup import PickupArm

#: The signals a profile can be read from: the Kalman estimate or the raw pick-up.
SIGNALS = ("estimate", "raw")


def _is_num(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and math.isfinite(v)


def pickup_response(params, rpm: float, points: int, signal: str = "estimate",
                    preset: str = "realistic") -> np.ndarray:
    """``H(k f)`` for ``k = 0 .. M//2`` (complex, (M//2 + 1,)): surface -> the profile the job reads.

    ``f = rpm / 60`` (Hz). ``signal`` "raw": the stylus arm alone (``H_arm``, the arm's exact discrete model
    including its one-sample delay); "estimate": the arm followed by the stationary Kalman filter of
    ``preset`` (tuned on ``params`` as the estimator node tunes it). ``H(0) = 1`` (unit static gain).
    """
    if signal not in SIGNALS:
        raise ValueError(f"signal must be one of {SIGNALS}, got {signal!r}")
    if not _is_num(rpm) or rpm <= 0.0:
        raise ValueError(f"rpm must be a finite number > 0, got {rpm!r}")
    arm = PickupArm(params.pickup, params.sample_period_s)
    T = params.sample_period_s
    z = np.exp(2j * math.pi * (rpm / 60.0) * np.arange(points // 2 + 1) * T)          # (K,)
    eye = np.eye(2)
    # arm: H (zI - F)^-1 G (micropos_pickup.centring.arm_response, for every k at once)
    F, G, H = np.asarray(arm.F), np.asarray(arm.G), np.asarray(arm.H)
    out = (H @ np.linalg.solve(z[:, None, None] * eye - F, np.broadcast_to(G, (z.size, 2, 1))))[:, 0, 0]
    if signal == "estimate":
        # stationary filter: e1^T (I - A z^-1)^-1 K, A = (I - K H) Phi (micropos_pickup.estimator.frequency_response
        # with one Riccati solution for all k)
        filt = tuning(arm, preset, params)
        K = steady_state(filt).gain
        A = (eye - K @ filt.H) @ filt.F
        out = out * np.linalg.solve(eye - A / z[:, None, None], np.broadcast_to(K, (z.size, 2, 1)))[:, 0, 0]
    out[0] = 1.0
    return out


def divide_response(profile_m, response) -> np.ndarray:
    """``irfft(rfft(profile) / response)``: the profile (M,) with the pick-up's response (M//2 + 1,) removed."""
    p = np.asarray(profile_m, dtype=float)
    h = np.asarray(response, dtype=complex)
    if p.ndim != 1 or h.shape != (p.size // 2 + 1,):
        raise ValueError(f"profile (M,) and response (M//2 + 1,) do not match: {p.shape}, {h.shape}")
    if not np.all(np.isfinite(p)) or not np.all(np.isfinite(h)) or np.any(np.abs(h) < 1e-6):
        raise ValueError("profile and response must be finite and the response non-zero")
    return np.fft.irfft(np.fft.rfft(p) / h, n=p.size)
