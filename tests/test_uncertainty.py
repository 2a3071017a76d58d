"""The plant and the model: the drawn plants against docs/UNCERTAINTY.md's ranges, the shipped pair, a run's files.

The ranges are checked against the model file read here with yaml (not through the module's own tree walk), and
against the table in docs/UNCERTAINTY.md, which the user reads.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from micropos_bringup.jobs.machine_files import MachineChoice, check_choice, write_machine_files
from micropos_plant.params import ParameterError, default_model_path, default_params_path, load_model, load_params
from micropos_plant.uncertainty import RANGES, draw_plant

ROOT = Path(__file__).resolve().parent.parent
MODEL = yaml.safe_load(default_model_path().read_text())
PLANT = yaml.safe_load(default_params_path().read_text())

# (path, low factor or offset, high, kind) as the issue and docs/UNCERTAINTY.md give them
EXPECTED = {
    "moving_mass_kg": (0.7, 1.3, "scale"), "static_friction_n": (0.5, 2.0, "scale"),
    "viscous_friction_n_s_per_m": (0.5, 2.0, "scale"), "amplifier_gain": (0.9, 1.1, "scale"),
    "motor.torque_constant_nm_per_a": (0.9, 1.1, "scale"), "motor.resistance_ohm": (0.85, 1.15, "scale"),
}


def _value(tree, path):
    for key in path.split("."):
        tree = tree[key]
    return float(tree)


@pytest.mark.parametrize("seed", [0, 1, 7, 123456, 2**31 - 1])
def test_a_drawn_plant_lies_inside_every_range_and_is_a_valid_machine_file(seed, tmp_path):
    plant, drawn = draw_plant(MODEL, seed)
    for axis in ("x", "y"):
        for path, (lo, hi, _) in EXPECTED.items():
            f = _value(plant, f"axes.{axis}.{path}") / _value(MODEL, f"axes.{axis}.{path}")
            assert lo <= f <= hi, (axis, path, f)
        ax = plant["axes"][axis]
        assert 0.6 <= ax["coulomb_friction_n"] / ax["static_friction_n"] <= 0.9
        assert ax["motor"]["back_emf_constant_v_s_per_rad"] == ax["motor"]["torque_constant_nm_per_a"]
    d_eps = plant["coupling"]["orthogonality_error_rad"] - MODEL["coupling"]["orthogonality_error_rad"]
    assert abs(d_eps) <= 3e-4
    assert abs(plant["part"]["radius_m"] - MODEL["part"]["radius_m"]) <= 1e-3
    assert 0.98 <= plant["pickup"]["gain"] <= 1.02
    pk, mk = plant["pickup"], MODEL["pickup"]
    f_res = math.sqrt(pk["arm_stiffness_n_m_per_rad"] / mk["arm_stiffness_n_m_per_rad"])   # same arm inertia
    assert 0.8 <= f_res <= 1.2
    zeta = [t["arm_damping_n_m_s_per_rad"] / (2 * math.sqrt(t["arm_stiffness_n_m_per_rad"] * t["arm_inertia_kg_m2"]))
            for t in (pk, mk)]
    assert zeta[0] == pytest.approx(zeta[1], rel=1e-12)
    # the lower slide carries the upper table: its mass changes with y's
    assert plant["coupling"]["upper_stage_mass_kg"] - MODEL["coupling"]["upper_stage_mass_kg"] == pytest.approx(
        plant["axes"]["y"]["moving_mass_kg"] - MODEL["axes"]["y"]["moving_mass_kg"], abs=1e-12)
    # everything not in a range is the model's
    assert plant["axes"]["x"]["pinion_radius_m"] == MODEL["axes"]["x"]["pinion_radius_m"]
    assert plant["sensors"] == MODEL["sensors"] and plant["spindle"] == MODEL["spindle"]
    path = tmp_path / "plant.yaml"
    path.write_text(yaml.safe_dump(plant))
    assert load_params(path).axes["y"].moving_mass_kg == plant["axes"]["y"]["moving_mass_kg"]
    assert set(drawn) >= {"axes.x.moving_mass_kg", "axes.y.static_friction_n", "pickup.gain"}


def test_draws_are_reproducible_and_spread_over_their_ranges():
    a, _ = draw_plant(MODEL, 5)
    b, _ = draw_plant(MODEL, 5)
    assert a == b
    assert draw_plant(MODEL, 6)[0] != a
    assert yaml.safe_load(default_model_path().read_text()) == MODEL   # the model tree was not changed
    f = np.array([draw_plant(MODEL, s)[0]["axes"]["x"]["static_friction_n"] / MODEL["axes"]["x"]["static_friction_n"]
                  for s in range(400)])
    # log-uniform on [0.5, 2]: half the draws below 1, a quarter below 1/sqrt(2); the extremes reached
    assert 0.42 <= np.mean(f < 1.0) <= 0.58 and 0.18 <= np.mean(f < 2 ** -0.5) <= 0.32
    assert f.min() < 0.53 and f.max() > 1.9


def test_bad_seeds_and_models_are_refused():
    for seed in (-1, 2**31, 1.5, True, "3"):
        with pytest.raises(ValueError, match="seed"):
            draw_plant(MODEL, seed)
    broken = yaml.safe_load(default_model_path().read_text())
    del broken["axes"]["y"]["viscous_friction_n_s_per_m"]
    with pytest.raises(ValueError, match="viscous_friction"):
        draw_plant(broken, 1)


def test_the_docs_table_lists_every_range_with_its_bounds():
    text = (ROOT / "docs" / "UNCERTAINTY.md").read_text()
    for r in RANGES:
        key = r.path.replace("axes.{axis}.", "axes.*.").replace("pickup.arm_resonance", "pickup.arm_stiffness")
        assert key in text, key
        row = next(line for line in text.splitlines() if key in line)
        for bound in (r.lo, r.hi):
            shown = f"{abs(bound):.0e}".replace("e-0", "e-") if r.kind == "offset" else f"{bound:g}"
            assert shown in row, (key, bound, row)


def test_the_shipped_plant_is_not_the_shipped_model_and_lies_inside_the_ranges():
    plant, model = load_params(), load_model()
    assert plant != model
    differ = 0
    for axis in ("x", "y"):
        for path, (lo, hi, _) in EXPECTED.items():
            f = _value(PLANT, f"axes.{axis}.{path}") / _value(MODEL, f"axes.{axis}.{path}")
            assert lo <= f <= hi, (axis, path, f)
            differ += f != 1.0
        ax = PLANT["axes"][axis]
        assert 0.6 <= ax["coulomb_friction_n"] / ax["static_friction_n"] <= 0.9
        # the drive still breaks the slide away at the paper's lowest saturation, 1.5 V: Ka U Kt / (Ra r) > fs
        stall = ax["amplifier_gain"] * 1.5 * ax["motor"]["torque_constant_nm_per_a"] / (
            ax["motor"]["resistance_ohm"] * ax["pinion_radius_m"])
        assert stall > 1.1 * ax["static_friction_n"], (axis, stall)
    assert differ >= 10
    assert plant.pickup.gain != model.pickup.gain == 1.0
    assert plant.coupling.orthogonality_error_rad != model.coupling.orthogonality_error_rad


def test_a_run_writes_its_plant_and_model_and_names_them(tmp_path):
    files = write_machine_files(MachineChoice(), tmp_path / "a")
    assert files.plant == load_params() and files.model == load_model()
    assert files.summary()["plant"]["file"] == str(tmp_path / "a" / "plant.yaml")
    drawn = write_machine_files(MachineChoice(plant_perturbation=11), tmp_path / "b")
    assert drawn.plant == load_params(tmp_path / "b" / "plant.yaml") != load_params()
    assert "seed 11" in drawn.summary()["plant"]["source"]
    assert drawn.plant.axes["x"].moving_mass_kg == draw_plant(MODEL, 11)[0]["axes"]["x"]["moving_mass_kg"]
    given = write_machine_files(MachineChoice(plant_file=str(tmp_path / "b" / "plant.yaml"),
                                              model_file=str(default_params_path())), tmp_path / "c")
    assert given.plant == drawn.plant and given.model == load_params()   # a model that is the exact plant


def test_bad_choices_are_refused_before_anything_runs(tmp_path):
    with pytest.raises(ValueError, match="exclude each other"):
        check_choice(MachineChoice(plant_file="x.yaml", plant_perturbation=1))
    bad = tmp_path / "bad.yaml"
    bad.write_text("axes: {x: 1}\n")
    with pytest.raises(ParameterError):
        write_machine_files(MachineChoice(model_file=str(bad)), tmp_path / "run")
    with pytest.raises(ValueError, match="cannot read"):
        write_machine_files(MachineChoice(plant_file=str(tmp_path / "missing.yaml")), tmp_path / "run")


@pytest.mark.parametrize("job", ["step", "centring", "separation"])
def test_the_cli_refuses_a_bad_plant_or_model_with_exit_2(job, capsys, tmp_path):
    pytest.importorskip("rclpy")
    from micropos_bringup.cli.main import main

    out = tmp_path / "never"
    for args, why in ((["--plant", "/nonexistent/plant.yaml"], "cannot read the plant file"),
                      (["--model", str(tmp_path)], "cannot read the model file"),
                      (["--plant-perturbation", "-4"], "must be an integer"),
                      (["--plant", "a.yaml", "--plant-perturbation", "3"], "exclude each other")):
        assert main(["run", job, *args, "--json", "--out", str(out)]) == 2, args
        captured = capsys.readouterr()
        assert captured.out == "" and f"micropos run {job}:" in captured.err and why in captured.err, captured.err
        assert "Traceback" not in captured.err
    assert not out.exists()
