"""A simulated separation against its truth: the true part form and spindle error, and the residuals.

Pure core (numpy only). SI units: angles in rad, profiles in m.

:func:`true_profiles`: the truth on the angles ``theta_j`` in separation.py's convention
``m_n(theta) = f(theta - phi_n) + s(theta)``: rotating stylus ``f(theta) = sum a cos(n theta - p)`` of the part's
form and ``phi_n = psi_n``; rotating table (the probe reads the part at ``-theta``) ``f(theta) = sum a cos(n theta
+ p)`` and ``phi_n = -psi_n``; ``s`` is the spindle's error harmonics (the machine file's).

:func:`evaluate`: separates the measured profiles and compares both outputs with that truth over the separable
harmonics. The goal (issue): both residuals at most 1 nm or 5 % of the true profile's RMS, whichever is larger.
"""

from __future__ import annotations

import numpy as np

from micropos_pickup.orientations import separation_orientations
from micropos_pickup.revolution_sampling import spindle_angles
from micropos_pickup.separation import separate, separation_report
from micropos_plant.geometry import harmonic_sum
from micropos_plant.params import MACHINE_KINDS

#: Goal of the issue: both residuals at most 1 nm or 5 % of the true profile's RMS, whichever is larger.
GOAL_FLOOR_M = 1e-9
GOAL_FRACTION = 0.05


def true_profiles(params, points: int, machine_kind: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(f, s)`` (M,) each at ``theta_j``: the part's form as it lies at orientation 0 and the spindle error.

    In separation.py's convention (this module's docstring); from ``params.part.form_harmonics`` and
    ``params.spindle.radial_error_harmonics`` with :func:`micropos_plant.geometry.harmonic_sum`.
    """
    kind = params.machine_kind if machine_kind is None else machine_kind
    if kind not in MACHINE_KINDS:
        raise ValueError(f"machine_kind must be one of {MACHINE_KINDS}, got {kind!r}")
    sign = -1.0 if kind == "rotating-table" else 1.0
    theta = spindle_angles(points)
    form = np.array([harmonic_sum(params.part.form_harmonics, sign * t) for t in theta])
    spindle = np.array([harmonic_sum(params.spindle.radial_error_harmonics, t) for t in theta])
    return form, spindle


def _separable_rms(result, profile) -> float:
    part = np.fft.irfft(np.fft.rfft(profile) * result.separable_mask, n=profile.size)
    return float(np.sqrt(np.mean(part * part)))


def evaluate(profiles, psi_rad, params, machine_kind: str | None = None) -> tuple[dict, object, tuple]:
    """Separate ``profiles`` (N, M) measured at table orientations ``psi_rad`` (N,) and compare with the truth.

    Returns ``(report, result, (true_part, true_spindle))``: the report has separation.py's keys
    (:func:`micropos_pickup.separation.separation_report`) plus ``true_part_rms_m``, ``true_spindle_rms_m``
    (RMS of the truth over the separable harmonics), ``part_goal_m``, ``spindle_goal_m`` (max(1 nm, 5 % of
    that)), ``goal_met`` and ``lost_harmonics_note``.
    """
    kind = params.machine_kind if machine_kind is None else machine_kind
    p = np.asarray(profiles, dtype=float)
    if p.ndim != 2:
        raise ValueError(f"profiles must have shape (N orientations, M angles), got {p.shape}")
    result = separate(p, separation_orientations(psi_rad, kind))
    true_part, true_spindle = true_profiles(params, p.shape[1], kind)
    report = separation_report(result, true_part, true_spindle)
    part_rms, spin_rms = _separable_rms(result, true_part), _separable_rms(result, true_spindle)
    report["true_part_rms_m"] = part_rms
    report["true_spindle_rms_m"] = spin_rms
    report["part_goal_m"] = max(GOAL_FLOOR_M, GOAL_FRACTION * part_rms)
    report["spindle_goal_m"] = max(GOAL_FLOOR_M, GOAL_FRACTION * spin_rms)
    report["goal_met"] = bool(report["part_form_residual_m"] <= report["part_goal_m"]
                              and report["spindle_error_residual_m"] <= report["spindle_goal_m"])
    n = p.shape[0]
    report["lost_harmonics_note"] = (
        f"harmonics that are multiples of N = {n} (and the Nyquist order M/2 = {p.shape[1] // 2}) cannot be "
        f"separated with {n} equally spaced orientations: every orientation sees them alike, so the part's and "
        f"the spindle's share cannot be told apart; they are given to neither output (their combined content "
        f"has a peak to valley of {report['unseparated_ront_m'] * 1e9:.3g} nm)")
    return report, result, (true_part, true_spindle)
