"""State observers of one axis (deadbeat, and a steady-state Kalman gain for noisy sensors), fed with the voltage
actually applied (no windup).

Model ``x+ = Ad x + Bd u + Ed f``, ``y = C x`` with ``x = [gamma (rad), omega (rad/s), i (A)]``, ``y`` the
measured pinion angle (rad) = measured position / r. Two forms (gains from :mod:`micropos_control.deadbeat`):

* ``"current"`` (default): uses the newest measurement, no one-step delay::

      x^[k|k] = x-[k] + Lc (y[k] - C x-[k]),      x-[k+1] = Ad x^[k|k] + Bd u[k] + Ed f[k]

* ``"prediction"``: the textbook form, the estimate for step k uses y up to k-1::

      x^[k+1] = Ad x^[k] + Bd u[k] + Ed f[k] + L (y[k] - C x^[k])

With the deadbeat gains (:class:`DeadbeatObserver`) both errors vanish after n = 3 steps whatever the initial
error (nilpotent error matrix) when ``u`` and ``f`` are the true input and force, at the price of amplifying the
measurement noise (the velocity estimate carries about ``1000 / s`` times the position noise at T = 1 ms).
:class:`KalmanObserver` uses the same current form with the steady-state Kalman gain for white measurement noise
``R = sigma_y^2`` (rad^2) and a white force disturbance ``w`` of ``sigma_f`` (N) entering like ``f``::

    P = Ad P Ad^T - Ad P C^T (C P C^T + R)^-1 C P Ad^T + Ed Ed^T sigma_f^2      (DARE, prior covariance)
    Lc = P C^T (C P C^T + R)^-1

Feeding the saturated, applied ``u`` (not the law's unsaturated request) keeps an observer consistent with the
plant under saturation. Call :meth:`LinearObserver.correct` with y[k], then :meth:`LinearObserver.predict` with
u[k], f[k]; :func:`estimate_noise_std` gives the steady-state spread of the estimate due to measurement noise.
"""

from __future__ import annotations

import math
from operator import mul

import numpy as np
import scipy.linalg

from micropos_control.deadbeat import deadbeat_design
from micropos_control.discretise import DiscreteAxisModel

OBSERVER_FORMS = ("current", "prediction")


def steady_state_kalman_gain(model: DiscreteAxisModel, measurement_sigma_rad: float,
                             force_sigma_n: float) -> np.ndarray:
    """Current-form steady-state Kalman gain (3,) for the noise levels in the module docstring."""
    for name, v in (("measurement_sigma_rad", measurement_sigma_rad), ("force_sigma_n", force_sigma_n)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
            raise ValueError(f"{name} must be a positive number, got {v!r}")
    q = model.ed @ model.ed.T * force_sigma_n ** 2
    # a floor on the other directions keeps the DARE well posed (the current is nearly algebraic)
    q = q + np.diag([0.0, 0.0, 1e-18])
    r = np.array([[measurement_sigma_rad ** 2]])
    p = scipy.linalg.solve_discrete_are(model.ad.T, model.c.T, q, r)
    s = float((model.c @ p @ model.c.T)[0, 0] + r[0, 0])
    return (p @ model.c.T)[:, 0] / s


class LinearObserver:
    """Observer of a :class:`DiscreteAxisModel` with a fixed gain (3,), current or prediction form.

    The first :meth:`correct` after construction or :meth:`reset` initialises the estimate to
    ``[y, 0, 0]`` (the axis at rest) unless :meth:`initialise` was called.
    """

    def __init__(self, model: DiscreteAxisModel, gain: np.ndarray, form: str = "current"):
        if form not in OBSERVER_FORMS:
            raise ValueError(f"observer form must be one of {OBSERVER_FORMS}, got {form!r}")
        gain = np.asarray(gain, dtype=float).reshape(-1)
        if gain.shape != (model.order,) or not np.all(np.isfinite(gain)):
            raise ValueError(f"observer gain must be {model.order} finite numbers, got {gain!r}")
        self.model = model
        self.form = form
        self.gain = gain.copy()
        # the loop's arithmetic is on Python floats (DiscreteAxisModel.step_floats: no numpy call per step)
        self._gain = tuple(self.gain.tolist())
        self._c = tuple(model.c[0].tolist())
        self._x = [0.0] * model.order   # current: x-[k] (before correct) / x^[k|k] (after); prediction: x^[k]
        self._innovation = 0.0
        self._initialised = False
        self._corrected = False

    def reset(self) -> None:
        """Forget the estimate; the next :meth:`correct` starts from rest at the measurement."""
        self._x = [0.0] * self.model.order
        self._innovation = 0.0
        self._initialised = False
        self._corrected = False

    def initialise(self, x0: np.ndarray) -> None:
        """Set the estimate of the current step to ``x0`` (3,), before :meth:`correct` is called for it."""
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        if x0.shape != (self.model.order,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"observer: initial state must be {self.model.order} finite numbers, got {x0!r}")
        self._x = x0.tolist()
        self._initialised = True
        self._corrected = False

    @property
    def initialised(self) -> bool:
        return self._initialised

    @property
    def estimate(self) -> np.ndarray:
        """The estimate used for control at the current step (3,): x^[k|k] (current) or x^[k|k-1] (prediction)."""
        return np.array(self._x)

    @property
    def innovation(self) -> float:
        """Last output error ``y - C x-`` (rad)."""
        return self._innovation

    def correct(self, y: float) -> np.ndarray:
        """Take the measurement ``y`` (rad) of this step; returns the estimate for control (3,)."""
        if isinstance(y, bool) or not isinstance(y, (int, float, np.floating)) or not math.isfinite(y):
            raise ValueError(f"observer: measurement must be a finite number, got {y!r}")
        if self._corrected:
            raise RuntimeError("observer: correct() called twice without predict()")
        y = float(y)
        if not self._initialised:
            self._x = [y] + [0.0] * (self.model.order - 1)
            self._initialised = True
        self._innovation = innovation = y - sum(map(mul, self._c, self._x))
        if self.form == "current":
            self._x = [x + g * innovation for x, g in zip(self._x, self._gain, strict=True)]
        self._corrected = True
        return np.array(self._x)

    def predict(self, u: float, f: float = 0.0) -> np.ndarray:
        """Advance over the period with the applied voltage ``u`` (V) and known force ``f`` (N); returns x-[k+1]."""
        for name, v in (("u", u), ("f", f)):
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not math.isfinite(v):
                raise ValueError(f"observer: {name} must be a finite number, got {v!r}")
        if not self._corrected:
            raise RuntimeError("observer: predict() called before correct()")
        x_next = self.model.step_floats(self._x, float(u), float(f))
        if self.form == "prediction":
            innovation = self._innovation
            x_next = [x + g * innovation for x, g in zip(x_next, self._gain, strict=True)]
        self._x = x_next
        self._corrected = False
        return np.array(x_next)


class DeadbeatObserver(LinearObserver):
    """Deadbeat observer: the gain of :func:`micropos_control.deadbeat.deadbeat_design` for the chosen form."""

    def __init__(self, model: DiscreteAxisModel, form: str = "current"):
        if form not in OBSERVER_FORMS:
            raise ValueError(f"observer form must be one of {OBSERVER_FORMS}, got {form!r}")
        design = deadbeat_design(model)
        super().__init__(model, (design.l_current if form == "current" else design.l_prediction)[:, 0], form)


class KalmanObserver(LinearObserver):
    """Current-form observer with the steady-state Kalman gain (:func:`steady_state_kalman_gain`)."""

    def __init__(self, model: DiscreteAxisModel, measurement_sigma_m: float, force_sigma_n: float = 0.1):
        sigma_rad = float(measurement_sigma_m) / model.pinion_radius_m
        super().__init__(model, steady_state_kalman_gain(model, sigma_rad, force_sigma_n), "current")


def estimate_noise_std(observer: LinearObserver, measurement_sigma_m: float) -> np.ndarray:
    """Steady-state standard deviation (3,) of the estimate driven by white measurement noise of sigma (m).

    Error recursion with the noise n (rad): current form ``e+ = (I - L C) Ad e - L n``, prediction form
    ``e+ = (Ad - L C) e - L n``; its covariance solves the discrete Lyapunov equation ``S = F S F^T + L L^T s^2``.
    """
    m = observer.model
    lc = observer.gain.reshape(-1, 1)
    f = (np.eye(m.order) - lc @ m.c) @ m.ad if observer.form == "current" else m.ad - lc @ m.c
    s2 = (float(measurement_sigma_m) / m.pinion_radius_m) ** 2
    cov = scipy.linalg.solve_discrete_lyapunov(f, lc @ lc.T * s2)
    return np.sqrt(np.maximum(np.diag(cov), 0.0))
