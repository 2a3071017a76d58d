"""micropos_pickup.revolution_sampling: one revolution's samples at arbitrary angles onto M equal spindle angles.

Checked against the analytic profile the samples were drawn from (irregular angles, unwrapped, any order), a
brute-force count of empty bins, and the plant's own spindle for the samples in a revolution.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from micropos_pickup.revolution_sampling import (
    MAX_EMPTY_BINS,
    _longest_cyclic_run,
    resample_revolution,
    samples_per_revolution,
    spindle_angles,
)
from micropos_plant.geometry import Spindle


def analytic(terms, theta):
    """sum a cos(n theta - p), evaluated directly."""
    theta = np.asarray(theta, dtype=float)
    return sum(a * np.cos(n * theta - p) for n, a, p in terms)


def rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


TERMS = ((2, 5e-8, 0.3), (3, 3e-8, 1.1), (7, 2e-8, 2.0), (20, 5e-9, 0.4))


def interpolation_bound(terms, points):
    """Second-order error of a bin mean placed at its mean angle (h^2/24 of the curvature) plus linear
    interpolation between bin means (h^2/8), h = 2 pi / M, summed over the harmonics' curvatures a n^2."""
    h = 2 * math.pi / points
    return sum(a * n * n for n, a, _ in terms) * h * h * (1 / 8 + 1 / 24)


@pytest.mark.parametrize(("samples", "points"), [(2000, 360), (1000, 360), (10000, 720), (777, 360)])
def test_resampled_revolution_matches_the_analytic_profile(samples, points):
    rng = np.random.default_rng(samples)
    start = rng.uniform(0, 20.0)                                  # unwrapped, anywhere
    angles = start + 2 * math.pi * (np.arange(samples) + rng.uniform(-0.3, 0.3, samples)) / samples
    values = analytic(TERMS, angles)
    out = resample_revolution(angles, values, points)
    theta = 2 * math.pi * np.arange(points) / points
    err = np.max(np.abs(out - analytic(TERMS, theta)))
    assert err < interpolation_bound(TERMS, points)
    # the plain bin means, taken as the values at the bin centres, are off by slope x (mean angle - centre)
    width = 2 * math.pi / points
    j = np.floor(np.mod(angles, 2 * math.pi) / width + 0.5).astype(int) % points
    plain = np.bincount(j, values, points) / np.bincount(j, minlength=points)
    assert np.max(np.abs(plain - analytic(TERMS, theta))) > 2 * interpolation_bound(TERMS, points)


def test_resampling_ignores_sample_order_and_whole_turns():
    rng = np.random.default_rng(1)
    angles = np.sort(rng.uniform(0, 2 * math.pi, 3000))
    values = analytic(TERMS, angles) + 1e-9 * rng.standard_normal(angles.size)
    a = resample_revolution(angles, values, 360)
    perm = rng.permutation(angles.size)
    b = resample_revolution(angles[perm] + 2 * math.pi * rng.integers(-3, 4, angles.size), values[perm], 360)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-18)


def test_bin_means_average_the_noise():
    rng = np.random.default_rng(2)
    angles = 2 * math.pi * np.arange(20000) / 20000
    out = resample_revolution(angles, 2e-9 * rng.standard_normal(angles.size), 200)   # 100 samples a bin
    assert 0.1e-9 < rms(out) < 0.3e-9                                                 # 2 nm / sqrt(100)


@pytest.mark.parametrize(("angles", "values", "points", "named"), [
    (np.linspace(0, 6.2, 500), np.zeros(400), 360, "same length"),
    (np.linspace(0, 6.2, 500), np.r_[np.zeros(499), np.nan], 360, "values_m[499]"),
    (np.r_[np.linspace(0, 6.2, 499), np.inf], np.zeros(500), 360, "angles_rad[499]"),
    (np.linspace(0, math.pi, 500), np.zeros(500), 360, "consecutive bins"),          # half a revolution
    (np.linspace(0, 6.2, 500), np.zeros(500), 4, "points"),
    (np.array([]), np.array([]), 360, "no samples"),
])
def test_resampling_refuses_malformed_or_incomplete_revolutions(angles, values, points, named):
    with pytest.raises(ValueError, match=re.escape(named)):
        resample_revolution(angles, values, points)


@pytest.mark.parametrize("gap_bins", [MAX_EMPTY_BINS, MAX_EMPTY_BINS + 1])
def test_a_gap_of_at_most_max_empty_bins_is_bridged_and_a_wider_one_refused(gap_bins):
    """Samples 10 to a bin, with ``gap_bins`` whole bins left out: the bridged revolution still follows the
    analytic profile (linear interpolation over the gap), a wider gap is no revolution."""
    points, per_bin = 90, 10
    width = 2 * math.pi / points
    k = np.arange(points * per_bin)
    angles = (k + 0.5) * width / per_bin - width / 2            # bin j holds [theta_j - w/2, theta_j + w/2)
    keep = ~np.isin(k // per_bin, np.arange(40, 40 + gap_bins))
    terms = ((2, 5e-8, 0.3), (3, 3e-8, 1.1))
    if gap_bins > MAX_EMPTY_BINS:
        with pytest.raises(ValueError, match=f"{gap_bins} consecutive bins"):
            resample_revolution(angles[keep], analytic(terms, angles[keep]), points)
        return
    out = resample_revolution(angles[keep], analytic(terms, angles[keep]), points)
    span = (gap_bins + 1) * width                               # interpolated across the gap: h^2/8 of the curvature
    bound = sum(a * n * n for n, a, _ in terms) * span * span / 8 + interpolation_bound(terms, points)
    assert np.max(np.abs(out - analytic(terms, spindle_angles(points)))) < bound


def test_spindle_angles_are_m_equal_steps_from_zero_round_one_turn():
    for points in (8, 360, 7200):
        theta = spindle_angles(points)
        np.testing.assert_allclose(theta, np.linspace(0.0, 2 * math.pi, points, endpoint=False), rtol=0,
                                   atol=1e-12)
        assert abs(np.sum(np.exp(1j * theta))) < 1e-9          # the M-th roots of unity: they close the circle


@pytest.mark.parametrize(("rpm", "period_s"), [(30.0, 1e-3), (6.0, 1e-3), (60.0, 5e-4), (7.0, 1e-3)])
def test_samples_per_revolution_is_what_the_plant_spindle_takes_for_one_turn(rpm, period_s):
    spindle = Spindle(rpm, (), period_s)
    first_of_next = next(k for k in range(1, 10**6) if spindle.angle_and_revolution(k)[1] == 1)
    assert math.ceil(samples_per_revolution(rpm, period_s) - 1e-9) == first_of_next


def test_longest_cyclic_run_against_a_brute_force_count():
    rng = np.random.default_rng(3)
    for _ in range(300):
        n = int(rng.integers(1, 30))
        mask = rng.random(n) < rng.uniform(0.1, 0.9)
        best = 0
        for start in range(n):                                  # walk round from every start
            length = 0
            while length < n and mask[(start + length) % n]:
                length += 1
            best = max(best, length)
        assert _longest_cyclic_run(mask) == best, mask
