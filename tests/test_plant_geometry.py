"""Spindle, part and probe geometry against independent computations (root finding, series, FFT)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from micropos_plant.geometry import (
    MachineGeometry,
    Spindle,
    circle_distance,
    harmonic_sum,
    limacon_deflection,
    surface_distance,
)
from micropos_plant.params import load_model

R = 0.025
BETAS = np.arange(720) * 2 * math.pi / 720


@pytest.fixture(scope="module")
def params():
    return load_model()


def _ray_root(radius_of_angle, ex, ey, beta):
    """Independent: the rho > 0 where the ray rho u(beta) meets the closed curve r(alpha) about (ex, ey)."""
    c, s = math.cos(beta), math.sin(beta)

    def g(rho):
        px, py = rho * c - ex, rho * s - ey
        return math.hypot(px, py) - radius_of_angle(math.atan2(py, px))

    return brentq(g, 0.0, 2 * R, xtol=1e-16, rtol=1e-15)


@pytest.mark.parametrize("e", [10e-6, 2e-3])
def test_off_centre_circle_gives_the_predicted_limacon(e):
    phase = 0.7
    ex, ey = e * math.cos(phase), e * math.sin(phase)
    exact = np.array([circle_distance(R, ex, ey, b) for b in BETAS])
    roots = np.array([_ray_root(lambda _a: R, ex, ey, b) for b in BETAS])
    np.testing.assert_allclose(exact, roots, rtol=0, atol=1e-16)
    d = exact - R
    first = np.array([limacon_deflection(R, ex, ey, b, order=1) for b in BETAS])
    second = np.array([limacon_deflection(R, ex, ey, b, order=2) for b in BETAS])
    assert np.max(np.abs(d - first)) <= e ** 2 / (2 * R) + e ** 4 / (8 * R ** 3) * 1.01
    assert np.max(np.abs(d - first)) >= e ** 2 / (2 * R) * 0.99            # the first order misses e^2/2R
    assert np.max(np.abs(d - second)) <= e ** 4 / (8 * R ** 3) * 1.01 + 1e-17
    # harmonics: first e at the offset's phase, second e^2/(4R) (its sign: -(e x u)^2 / 2R = -e^2/4R (1 - cos 2(.)))
    spec = np.fft.rfft(d) / len(d) * 2
    assert abs(spec[1]) == pytest.approx(e, rel=e ** 2 / R ** 2 + 1e-9)
    assert np.angle(spec[1]) == pytest.approx(-phase, abs=1e-9)       # e cos(beta - phase)
    assert abs(spec[2]) == pytest.approx(e ** 2 / (4 * R), rel=2 * e ** 2 / R ** 2 + 1e-6)
    assert np.mean(d) == pytest.approx(-e ** 2 / (4 * R), rel=2 * e ** 2 / R ** 2 + 1e-6, abs=1e-18)


def test_surface_with_form_error_is_solved_exactly():
    form = ((2, 5e-8, 0.3), (3, 3e-8, 1.1), (5, 1e-8, 2.0), (15, 2e-6, 0.4))   # incl. a coarse 2 um lobe
    psi = 0.9
    ex, ey = 1.5e-3, -0.8e-3

    def rp(alpha):
        return R + sum(a * math.cos(n * (alpha - psi) - p) for n, a, p in form)

    for b in BETAS[::9]:
        rho = surface_distance(R, form, psi, ex, ey, b, iterations=3)
        assert rho == pytest.approx(_ray_root(rp, ex, ey, b), abs=2e-15)
        # the default two iterations are within 1e-12 m even with the 2 um, 15-lobe form
        assert surface_distance(R, form, psi, ex, ey, b) == pytest.approx(rho, abs=1e-12)


def test_reorientation_turns_the_profile(params):
    """A centred part turned by psi on a rotating-stylus machine reads at theta what it read at theta - psi."""
    g = MachineGeometry(params)
    xc, yc = g.centring_point
    psi = math.radians(30)
    before = [g.surface_distance(xc, yc, th) for th in BETAS]
    g.set_part_pose(psi, 0.0, 0.0)
    after = [g.surface_distance(xc, yc, th + psi) for th in BETAS]
    np.testing.assert_allclose(after, before, rtol=0, atol=1e-15)
    assert np.ptp(before) > 1e-8                  # the form is there to be turned


def test_rotate_part_turns_form_and_offset(params):
    g = MachineGeometry(params)
    g.set_part_pose(0.2, 1e-3, 0.0)
    g.rotate_part(math.pi / 2)
    assert g.orientation == pytest.approx(0.2 + math.pi / 2)
    assert g.offset == pytest.approx((0.0, 1e-3), abs=1e-18)


def test_rotating_stylus_table_moves_are_spindle_frame_moves(params):
    p = dataclasses.replace(params, part=dataclasses.replace(params.part, form_harmonics=()))
    g = MachineGeometry(p)
    xc, yc = g.centring_point
    dx = 0.4e-3
    for th in BETAS[::30]:
        assert g.offset_spindle_frame(xc + dx, yc, th) == pytest.approx((dx, 0.0), abs=1e-18)
        rho = g.surface_distance(xc + dx, yc, th)
        assert rho == pytest.approx(dx * math.cos(th) + math.sqrt(R ** 2 - (dx * math.sin(th)) ** 2), abs=1e-15)


def test_rotating_table_maps_table_moves_into_the_spindle_frame(params):
    """The table turns with the spindle: a table x move of dx is, in the spindle frame, Rot(theta) (dx, 0); the
    fixed stylus probes along spindle +x, so it reads dx cos(theta) + sqrt(R^2 - (dx sin theta)^2) + ..."""
    p = dataclasses.replace(params, machine_kind="rotating-table",
                            part=dataclasses.replace(params.part, form_harmonics=()))
    g = MachineGeometry(p)
    xc, yc = g.centring_point
    dx, dy = 0.4e-3, -0.25e-3
    eps = params.coupling.orthogonality_error_rad
    et = (dx + math.sin(eps) * dy, math.cos(eps) * dy)           # slide directions (1, 0), (sin eps, cos eps)
    assert g.offset_table_frame(xc + dx, yc + dy) == pytest.approx(et, abs=1e-18)
    for th in BETAS[::20]:
        es = (math.cos(th) * et[0] - math.sin(th) * et[1], math.sin(th) * et[0] + math.cos(th) * et[1])
        assert g.offset_spindle_frame(xc + dx, yc + dy, th) == pytest.approx(es, abs=1e-18)
        rho = g.surface_distance(xc + dx, yc + dy, th)
        assert rho == pytest.approx(es[0] + math.sqrt(R ** 2 - es[1] ** 2), abs=1e-15)
    # the two kinds see mirror-image profiles of the same table offset: y's sign flips
    s = MachineGeometry(dataclasses.replace(p, machine_kind="rotating-stylus"))
    th = math.pi / 2
    assert g.surface_distance(xc, yc + dy, th) - R == pytest.approx(-(s.surface_distance(xc, yc + dy, th) - R),
                                                                  rel=1e-3)


def test_spindle_angle_revolutions_and_error_motion():
    err = ((1, 2e-8, 0.0), (3, 1e-8, 0.5))
    sp = Spindle(6.0, err, 1e-3)
    assert sp.angle_and_revolution(0) == (0.0, 0)
    th, rev = sp.angle_and_revolution(2500)
    assert th == pytest.approx(math.pi / 2, abs=1e-12) and rev == 0
    th, rev = sp.angle_and_revolution(10000 * 7 + 5000)
    assert th == pytest.approx(math.pi, abs=1e-9) and rev == 7
    for k in range(0, 200000, 997):
        th, rev = sp.angle_and_revolution(k)
        assert 0.0 <= th < 2 * math.pi
        assert rev + th / (2 * math.pi) == pytest.approx(k * 6.0 / 60.0 * 1e-3, abs=1e-9)
    for th in BETAS[::50]:
        assert sp.error(th) == pytest.approx(2e-8 * math.cos(th) + 1e-8 * math.cos(3 * th - 0.5), abs=1e-22)
    assert harmonic_sum((), 1.0) == 0.0


def test_bad_part_pose_is_refused_and_changes_nothing(params):
    g = MachineGeometry(params)
    g.set_part_pose(0.1, 1e-4, 2e-4)
    for bad in ((math.nan, 0.0, 0.0), (0.0, math.inf, 0.0), (0.0, 0.0, 0.02), (0.0, "x", 0.0)):
        with pytest.raises(ValueError):
            g.set_part_pose(*bad)
    with pytest.raises(ValueError):
        g.rotate_part(math.nan)
    assert (g.orientation, g.offset) == (0.1, (1e-4, 2e-4))
    with pytest.raises(ValueError):
        Spindle(0.0, (), 1e-3)
