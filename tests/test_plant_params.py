"""The machine parameter file reproduces the derived figures of PLANT_PARAMETERS.md (the study's m = 2 kg axis, our y).

Expected values are the study's, checked against independent computations (scipy's ZOH, python-control).
"""

from __future__ import annotations

import copy
import math

import control
import numpy as np
import pytest
import yaml
from scipy.signal import cont2discrete

from micropos_plant.params import DEFAULT_MODEL_PATH, DEFAULT_PARAMS_PATH, ParameterError, load_model, parse_params

T = 1e-3


@pytest.fixture(scope="module")
def params():
    return load_model()


@pytest.fixture(scope="module")
def y(params):
    return params.axes["y"]


def test_reflected_inertia_and_damping(y):
    assert y.reflected_inertia == pytest.approx(1.8061e-5, rel=1e-4)
    assert y.reflected_damping == pytest.approx(9.009e-5, rel=1e-4)
    # the rotor is 0.3 % of Am
    assert y.rotor_inertia_kg_m2 / y.reflected_inertia == pytest.approx(0.0031, abs=0.0002)


def test_continuous_matrices(y):
    A, B, E, C = y.continuous_model()
    expected_A = np.array([[0, 1, 0], [0, -4.988, 1279.0], [0, -13.83, -47485]])
    np.testing.assert_allclose(A, expected_A, rtol=5e-4, atol=1e-12)
    assert B[2, 0] == pytest.approx(5748.5, rel=1e-4)
    assert B[0, 0] == B[1, 0] == 0.0
    np.testing.assert_array_equal(C, [[1.0, 0.0, 0.0]])
    # E: a force of 1 N on the rack gives r / Am of angular acceleration
    assert E[1, 0] == pytest.approx(0.003 / 1.8061e-5, rel=1e-4)


def test_electrical_time_constant(y):
    tau = y.inductance_h / y.resistance_ohm
    assert tau == pytest.approx(21e-6, rel=0.01)
    assert T / tau == pytest.approx(47.5, rel=0.01)


def test_zoh_eigenvalues_and_discrete_zero(y, params):
    assert params.sample_period_s == T
    A, B, _, C = y.continuous_model()
    Ad, Bd, Cd, Dd, _ = cont2discrete((A, B, C, np.zeros((1, 1))), T, method="zoh")
    eig = np.sort(np.abs(np.linalg.eigvals(Ad)))
    assert eig[2] == pytest.approx(1.0, abs=1e-12)
    assert eig[1] == pytest.approx(0.99465, abs=1e-5)
    assert eig[0] < 1e-18                       # ~3e-21: the current is practically algebraic
    zeros = control.zeros(control.ss(Ad, Bd, Cd, Dd, T))
    real = np.sort(np.real(zeros[np.abs(np.imag(zeros)) < 1e-9]))
    assert np.any(np.isclose(real, -1.082, atol=1e-3)), zeros
    assert np.min(real) < -1.0                  # outside the unit circle


def test_breakaway_voltage(y, params):
    assert y.breakaway_voltage() == pytest.approx(1.07, abs=0.005)
    # independently: stall current Ka u / Ra gives Kt i / r = fs
    u = y.static_friction_n * y.pinion_radius_m / y.torque_constant_nm_per_a * y.resistance_ohm / y.amplifier_gain
    assert y.breakaway_voltage() == pytest.approx(u, rel=1e-12)
    # both axes must break away below the paper's lowest saturation, 1.5 V
    assert params.axes["x"].breakaway_voltage() < 1.5


def test_pickup_parameters_documented_figures(params):
    p = params.pickup
    assert math.sqrt(p.arm_stiffness_n_m_per_rad / p.arm_inertia_kg_m2) / (2 * math.pi) == pytest.approx(112.5, abs=0.1)
    assert p.arm_damping_n_m_s_per_rad / (2 * math.sqrt(p.arm_stiffness_n_m_per_rad * p.arm_inertia_kg_m2)) \
        == pytest.approx(0.49, abs=0.01)


@pytest.mark.parametrize("path", [DEFAULT_PARAMS_PATH, DEFAULT_MODEL_PATH], ids=["plant", "model"])
def test_every_value_in_the_file_has_a_comment(path):
    lines = path.read_text().splitlines()
    for line in lines:
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        key, _, value = stripped.partition(":")
        # a leaf with a value; the y axis repeats x's motor datasheet values, all else carries its own comment
        if value.strip() and "#" not in value and not _repeats_x(lines, key):
            pytest.fail(f"{path.name}: {stripped!r} has no source or reason")


def _repeats_x(lines, key):
    return sum(1 for ln in lines if ln.strip().startswith(key + ":")) > 1


def _tree():
    return yaml.safe_load(DEFAULT_PARAMS_PATH.read_text())


@pytest.mark.parametrize(("path", "value", "needle"), [
    (("axes", "y", "coulomb_friction_n"), 2.0, "must not exceed"),
    (("axes", "x", "moving_mass_kg"), float("nan"), "finite"),
    (("pickup", "range_m"), -1.0, "outside its range"),
    (("axes", "y", "end_stops_m"), [0.001, 0.004], "inside end_stops_m"),
    (("machine_kind",), "flying", "machine_kind"),
])
def test_bad_values_are_refused(path, value, needle):
    tree = copy.deepcopy(_tree())
    node = tree
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    with pytest.raises(ParameterError, match=needle):
        parse_params(tree)
