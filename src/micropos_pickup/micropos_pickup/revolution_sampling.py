"""One revolution of pick-up samples at arbitrary spindle angles -> ``M`` equally spaced angles.

Pure core (numpy only). SI units: angles in rad, values in m.

:func:`resample_revolution`: samples of one revolution -> ``M`` equally spaced spindle angles
``theta_j = 2 pi j / M`` (:func:`spindle_angles`), by bin means. Bin ``j`` holds the samples with angle in
``[theta_j - pi/M, theta_j + pi/M)``; its mean value is placed at its samples' mean angle, and the bin means are
interpolated linearly and periodically onto ``theta_j`` (so an uneven number of samples per bin shifts nothing).
Averaging over a bin scales harmonic ``k`` by about ``sinc(k / M)``: 1 - 6e-4 at k = 7, M = 360. A revolution
that leaves more than ``max_empty_bins`` consecutive bins empty is refused: it is not a full turn.

This is what the separation job (``micropos run separation``) does with each revolution it measures before the
profiles go to :func:`micropos_pickup.separation.separate`.
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi
#: A revolution is refused when its samples leave more than this many bins empty in a row.
MAX_EMPTY_BINS = 3


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def samples_per_revolution(rpm: float, sample_period_s: float) -> float:
    """``60 / (rpm T)``: pick-up samples in one spindle revolution."""
    return 60.0 / (rpm * sample_period_s)


def spindle_angles(points: int) -> np.ndarray:
    """``theta_j = 2 pi j / M`` (rad), shape (M,)."""
    return TWO_PI * np.arange(points) / points


def resample_revolution(angles_rad, values_m, points: int, max_empty_bins: int = MAX_EMPTY_BINS) -> np.ndarray:
    """Samples of one revolution at spindle angles ``angles_rad`` (S,) (any multiple of 2 pi) -> (M,) bin means.

    See the module docstring for the method. Raises ValueError (shapes, non-finite values, fewer points than
    8, or more than ``max_empty_bins`` consecutive bins without a sample: the revolution is incomplete).
    """
    if not _is_int(points) or points < 8:
        raise ValueError(f"points must be an integer >= 8, got {points!r}")
    try:
        a = np.asarray(angles_rad, dtype=float)
        v = np.asarray(values_m, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"angles and values must be numbers: {exc}") from None
    if a.ndim != 1 or v.shape != a.shape:
        raise ValueError(f"angles_rad and values_m must be 1-D of the same length, got {a.shape} and {v.shape}")
    if a.size == 0:
        raise ValueError("no samples to resample")
    for name, x in (("angles_rad", a), ("values_m", v)):
        bad = np.flatnonzero(~np.isfinite(x))
        if bad.size:
            raise ValueError(f"{name}[{int(bad[0])}] is not finite: {x[bad[0]]}")
    width = TWO_PI / points
    wrapped = np.mod(a, TWO_PI)
    j = np.floor(wrapped / width + 0.5).astype(np.int64) % points
    offset = np.mod(wrapped - j * width + math.pi, TWO_PI) - math.pi      # in [-width/2, width/2)
    count = np.bincount(j, minlength=points)
    occupied = count > 0
    empty_run = _longest_cyclic_run(~occupied)
    if empty_run > max_empty_bins:
        raise ValueError(f"the samples leave {empty_run} consecutive bins of {math.degrees(width):.3g} deg empty "
                         f"(at most {max_empty_bins} allowed): not a full revolution")
    mean_v = np.bincount(j, weights=v, minlength=points)[occupied] / count[occupied]
    mean_a = (np.arange(points)[occupied] * width
              + np.bincount(j, weights=offset, minlength=points)[occupied] / count[occupied])
    return np.interp(spindle_angles(points), mean_a, mean_v, period=TWO_PI)


def _longest_cyclic_run(mask: np.ndarray) -> int:
    if mask.all():
        return int(mask.size)
    if not mask.any():
        return 0
    doubled = np.concatenate([mask, mask]).astype(np.int8)
    edges = np.diff(np.concatenate([[0], doubled, [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return int(min((ends - starts).max(), mask.size))
