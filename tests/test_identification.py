"""Identification of a table: the manoeuvre (law ``identify``), the fit, the bag round trip and the CLI's refusals.

The truths are the simulated plants' own parameter files: drawn plants (micropos_plant.uncertainty), a plant whose
motor matches the model's datasheet (then the fit must give the plant's own slide values), and a held-out table
written by someone who had not seen the fit (tests/data/held_out_table.yaml). Where the plant's motor differs from
the datasheet values the fit holds, no position data can tell the force scale: the fit is compared with the slide
values that give the model the plant's voltage-to-motion map, and that map is checked here by simulating both
with the exact integrator, not taken from the code.
"""

from __future__ import annotations

import argparse
import copy
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from micropos_control.excitation import MAX_STEPS
from micropos_control.identification import (
    IDENTIFIED,
    IdentificationError,
    equivalent_values,
    identified_model_tree,
    identify_axis,
)
from micropos_control.interface import Mode, SetpointError
from micropos_control.laws import make_controller
from micropos_control.simulate import simulate_excitation, simulate_step
from micropos_plant.axis import Axis
from micropos_plant.params import default_model_path, load_model, load_params, parse_params
from micropos_plant.uncertainty import draw_plant

REPO = Path(__file__).resolve().parents[1]
HELD_OUT = REPO / "tests" / "data" / "held_out_table.yaml"
MODEL = load_model()
MODEL_TREE = yaml.safe_load(default_model_path().read_text())
T = MODEL.sample_period_s
#: the issue's tolerances
TOLERANCE = {"moving_mass_kg": 0.02, "viscous_friction_n_s_per_m": 0.02, "static_friction_n": 0.05,
             "coulomb_friction_n": 0.05}
SLIDE = tuple(TOLERANCE)


def drawn(seed: int):
    return parse_params(draw_plant(MODEL_TREE, seed)[0], f"seed {seed}")


def with_datasheet_motor(plant_tree: dict) -> dict:
    """``plant_tree`` with every value but the slides' (mass, frictions) set to the model's."""
    tree = copy.deepcopy(MODEL_TREE)
    for a in ("x", "y"):
        for key in SLIDE:
            tree["axes"][a][key] = plant_tree["axes"][a][key]
    return tree


def identify(plant, axis: str, seed: int = 0):
    run = simulate_excitation(MODEL, axis, plant_params=plant, seed=seed)
    assert run.controller.done, run.controller.failed
    return run, identify_axis(axis, run.voltages, run.measured, MODEL.axes[axis], T)


def assert_recovered(fit, truth: dict, what: str) -> None:
    for key, tol in TOLERANCE.items():
        e, true = fit.values[key], truth[key]
        assert abs(e.value / true - 1.0) <= tol, (what, key, e, true)
        assert abs(e.value - true) <= e.ci95, (what, key, e, true)
        assert 0.0 < e.ci95 < tol * true, (what, key, e)


# ------------------------------------------------------------------------------------------------- the manoeuvre
@pytest.mark.parametrize("plant_name", ["default plant", "light and free (seed 6)", "stiff, near its drive (seed 1)"])
def test_the_manoeuvre_stays_inside_its_saturation_its_travel_and_its_time(plant_name):
    plant = {"default plant": load_params(), "light and free (seed 6)": drawn(6),
             "stiff, near its drive (seed 1)": drawn(1)}[plant_name]
    for axis in ("x", "y"):
        run = simulate_excitation(MODEL, axis, plant_params=plant)
        assert run.controller.done and not run.controller.failed
        assert np.max(np.abs(run.voltages)) <= 2.5
        lo, hi = MODEL.axes[axis].working_range_m
        assert lo < run.positions.min() and run.positions.max() < hi
        assert len(run.voltages) <= MAX_STEPS
        assert run.modes[-1] == Mode.HOLD and run.voltages[-1] == 0.0
        # it moved both ways, and came back near where it started (pushes in pairs)
        assert run.positions.max() - run.positions.min() > 1e-3


@pytest.mark.parametrize("start_mm", [3.7, 0.4])
def test_from_an_off_centre_start_the_manoeuvre_stays_inside_its_guard(start_mm):
    run = simulate_excitation(MODEL, "x", plant_params=load_params(), start_m=start_mm * 1e-3)
    assert run.controller.done, run.controller.failed
    guard = run.controller._guard
    assert 0.0025 - guard <= run.positions.min() and run.positions.max() <= 0.0025 + guard
    assert guard <= 0.0022 + 1e-12


def test_a_start_with_no_room_for_a_push_ends_in_fault_before_it():
    run = simulate_excitation(MODEL, "x", plant_params=load_params(), start_m=4.6e-3)
    assert "too near the end" in run.controller.failed
    assert run.modes[-1] == Mode.FAULT and run.voltages[-1] == 0.0
    assert run.positions.max() < 4.61e-3


def test_a_controller_fault_ends_the_programme_with_the_reason():
    ctl = make_controller("identify", MODEL.axes["x"], T, 2.5)
    ctl.set_reference(0.0025)
    for _ in range(300):                         # rest, then the ramp has begun
        out = ctl.update(0.0025)
    assert out.voltage_applied > 0.0
    ctl.fault("stale feedback")
    out = ctl.update(0.0025)
    assert out.mode == Mode.FAULT and out.voltage_applied == 0.0 and "interrupted" in out.message
    assert not ctl.done and "interrupted" in ctl.failed
    ctl.set_reference(0.0025)                    # a new set-point starts it again
    assert ctl.update(0.0025).mode == Mode.APPROACH


def test_a_slide_that_cannot_break_away_ends_in_fault_at_zero_volts():
    # 0.6 V cannot break the default plant's slides away (about 1.25 V needed)
    run = simulate_excitation(MODEL, "x", plant_params=load_params(), saturation_v=0.6)
    assert run.controller.failed and "did not break away" in run.controller.failed
    assert run.modes[-1] == Mode.FAULT and run.voltages[-1] == 0.0
    assert np.max(np.abs(run.voltages)) <= 0.6


def test_a_centre_without_room_for_the_manoeuvre_is_refused_and_changes_nothing():
    ctl = make_controller("identify", MODEL.axes["x"], T, 2.5)
    ctl.set_reference(0.0025)
    before = [ctl.update(0.0025).voltage_applied for _ in range(3)]
    with pytest.raises(SetpointError, match="no room"):
        ctl.set_reference(0.0004)
    assert ctl.reference == 0.0025
    assert before == [0.0, 0.0, 0.0]


# ---------------------------------------------------------------------------------- what position data can tell
@pytest.mark.parametrize("seed", [0, 6, 13])
def test_the_equivalent_slide_moves_the_model_as_the_plant_moves(seed):
    """Independent check of :func:`equivalent_values`: the model axis with those slide values, driven by the same
    voltages, follows the plant axis to 3e-4 of the travel (what is left: the held electrical time constant, about
    20 us, which the fit's ci95 counts); the model's own slide values miss by over 1 %."""
    plant = drawn(seed)
    # full drive and braking, a push near the breakaway voltage, and a slow ramp through it (static friction)
    voltages = np.concatenate([np.full(40, 2.5), np.full(30, -2.5), np.zeros(200), np.full(60, -1.9),
                               np.full(25, 2.5), np.zeros(200), -np.arange(1, 1001) * 2.5e-3, np.zeros(300)])
    for axis in ("x", "y"):
        pa, ma = plant.axes[axis], MODEL.axes[axis]
        eq = equivalent_values(pa, ma)
        twin = replace(ma, **eq)
        paths = {}
        for name, params in (("plant", pa), ("twin", twin), ("model", ma)):
            a = Axis(params, T, initial_position_m=0.0025)
            out = []
            for u in voltages:
                a.step(float(u))
                out.append(a.position)
            paths[name] = np.array(out) - 0.0025
        travel = np.max(np.abs(paths["plant"]))
        assert travel > 2e-4
        assert np.max(np.abs(paths["twin"] - paths["plant"])) <= 3e-4 * travel
        assert np.max(np.abs(paths["model"] - paths["plant"])) >= 1e-2 * travel


def test_with_the_datasheet_right_the_fit_gives_the_plants_own_slide_values():
    tree = with_datasheet_motor(draw_plant(MODEL_TREE, 4)[0])
    plant = parse_params(tree, "seed 4's slides, the datasheet's motor")
    for axis in ("x", "y"):
        _, fit = identify(plant, axis)
        truth = {key: tree["axes"][axis][key] for key in SLIDE}
        assert_recovered(fit, truth, f"seed 4 {axis}")


@pytest.mark.parametrize("seed", [1, 2, 9, 17])
def test_drawn_plants_are_identified_within_the_goals(seed):
    plant = drawn(seed)
    for axis in ("x", "y"):
        _, fit = identify(plant, axis, seed)
        assert_recovered(fit, equivalent_values(plant.axes[axis], MODEL.axes[axis]), f"seed {seed} {axis}")
        # the per-direction values of a symmetric slide agree, each within its own interval
        for kind in ("static", "coulomb"):
            pos, neg = fit.values[f"{kind}_friction_positive_n"], fit.values[f"{kind}_friction_negative_n"]
            assert abs(pos.value - neg.value) <= pos.ci95 + neg.ci95
        # the residual is the sensor's noise and quantisation (5 nm, 10 nm steps: 5.8 nm), not a model error
        assert fit.fit_rms_m < 3 * 5.8e-9


def test_the_held_out_table_is_identified():
    table = yaml.safe_load(HELD_OUT.read_text())
    plant = parse_params(table, str(HELD_OUT))
    own = parse_params(with_datasheet_motor(table), "held-out slides, datasheet motor")
    for axis in ("x", "y"):
        # as written: its motor is not the datasheet's, so the fit is in the datasheet's force scale
        _, fit = identify(plant, axis)
        assert_recovered(fit, equivalent_values(plant.axes[axis], MODEL.axes[axis]), f"held-out {axis}")
        # its masses and frictions on the datasheet's motor: the fit gives the file's own numbers
        _, fit = identify(own, axis)
        assert_recovered(fit, {key: table["axes"][axis][key] for key in SLIDE}, f"held-out slides {axis}")


def test_the_identified_model_is_a_model_file_every_node_takes():
    plant = drawn(2)
    values = {}
    for axis in ("x", "y"):
        _, fit = identify(plant, axis)
        values[axis] = {k: e.value for k, e in fit.values.items()}
        assert set(fit.values) == set(IDENTIFIED)
    tree = identified_model_tree(MODEL_TREE, values)
    model = parse_params(tree, "identified")
    for axis in ("x", "y"):
        for key in SLIDE:
            assert getattr(model.axes[axis], key) == values[axis][key]
    assert model.axes["x"].torque_constant_nm_per_a == MODEL.axes["x"].torque_constant_nm_per_a
    assert MODEL_TREE["axes"]["x"]["moving_mass_kg"] == 3.1          # the input tree is not changed


# ------------------------------------------------------------------------------------------------- refusals
def test_data_without_the_manoeuvre_are_refused():
    run = simulate_step(MODEL, "deadbeat", "x", 0.005, 0.0, plant_params=load_params(), max_duration_s=1.0)
    with pytest.raises(IdentificationError, match="no breakaway ramp"):
        identify_axis("x", run.voltages, run.measured, MODEL.axes["x"], T)


def test_a_manoeuvre_cut_short_or_broken_is_refused():
    run = simulate_excitation(MODEL, "y", plant_params=load_params())
    from micropos_control.identification import find_motions
    pushes = [m for m in find_motions(run.voltages) if m.kind == "push"]
    cut = pushes[2].start
    with pytest.raises(IdentificationError, match="fewer than two pushes"):
        identify_axis("y", run.voltages[:cut], run.measured[:cut], MODEL.axes["y"], T)
    bad = run.measured.copy()
    bad[500] = np.nan
    with pytest.raises(IdentificationError, match="not all finite"):
        identify_axis("y", run.voltages, bad, MODEL.axes["y"], T)
    with pytest.raises(IdentificationError, match="commands against"):
        identify_axis("y", run.voltages[:-1], run.measured, MODEL.axes["y"], T)


# ----------------------------------------------------------------------------------- a bag, and the CLI on it
def write_manoeuvre_bag(bag_dir: Path, runs: dict, *, law: str = "identify", drop_step: int | None = None,
                        stop_at: int | None = None, plant_report: tuple | None = None,
                        command_type: str = "micropos_msgs/msg/AxisCommand") -> None:
    """A bag of our message types holding each axis' simulated manoeuvre one after the other (as run identify
    records it: the other axis at 0 V), serialized by rosbags from the .msg sources. ``plant_report`` ``(step,
    key, message)``: a plant status on /diagnostics at that step; ``command_type``: the commands' type (a wrong one
    carries the position field only)."""
    from rosbags.typesys import get_types_from_msg
    from test_bag_cmd import OUR_MSGS, build, make_store, stamp

    from micropos_bag.schema import message_definition
    from micropos_bag.writer import BagWriter

    store = make_store()     # our message types, the axis' three among them
    diag = "diagnostic_msgs/msg/DiagnosticArray"
    for type_name in (diag, "diagnostic_msgs/msg/DiagnosticStatus", "diagnostic_msgs/msg/KeyValue"):
        store.register(get_types_from_msg(message_definition(type_name, OUR_MSGS), type_name))
    types = {f"/table/{a}/{kind}": f"micropos_msgs/msg/{name}" for a in ("x", "y")
             for kind, name in (("command", "AxisCommand"), ("feedback", "AxisFeedback"),
                                ("controller_state", "ControllerState"))}
    for a in ("x", "y"):
        types[f"/table/{a}/command"] = command_type
    types["/diagnostics"] = diag

    offset = {"x": 0, "y": len(runs["x"].voltages) if "x" in runs else 0}
    with BagWriter(bag_dir, share_dirs=OUR_MSGS, fsync=False) as writer:
        for topic, type_name in types.items():
            writer.add_topic(topic, type_name, [], "")
        for axis, run in runs.items():
            for i, (u, y, mode, text) in enumerate(zip(run.voltages, run.measured, run.modes, run.messages,
                                                       strict=True)):
                k = offset[axis] + i
                if stop_at is not None and k >= stop_at:
                    break
                log = 1_700_000_000_000_000_000 + k * 1_000_000
                command = {"voltage": float(u)} if command_type.endswith("AxisCommand") else {"position": float(u)}
                items = [("feedback", {"position": float(y)}), ("command", command),
                         ("controller_state", {"law": law, "mode": int(mode), "voltage_applied": float(u),
                                               "message": text})]
                for kind, values in items:
                    if k == drop_step and kind == "command":
                        continue
                    topic = f"/table/{axis}/{kind}"
                    fields = {"header": stamp(store, k), **values}
                    if types[topic] != "micropos_msgs/msg/AxisReference":
                        fields["step"] = k
                    msg = build(store, types[topic], **fields)
                    writer.write(topic, bytes(store.serialize_cdr(msg, types[topic])), log, log, k * 1_000_000)
                if plant_report is not None and k == plant_report[0]:
                    status = build(store, "diagnostic_msgs/msg/DiagnosticStatus", level=2,
                                   name=f"plant: {plant_report[1]}", message=plant_report[2])
                    msg = build(store, diag, header=stamp(store, k), status=[status])
                    writer.write("/diagnostics", bytes(store.serialize_cdr(msg, diag)), log, log, k * 1_000_000)


def cli(argv, capsys):
    from micropos_bringup.cli import identify_cmd

    parser = argparse.ArgumentParser(prog="micropos")
    identify_cmd.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    status = args.func(args)
    out = capsys.readouterr()
    return status, out.out, out.err


@pytest.fixture(scope="module")
def manoeuvre_runs():
    plant = drawn(2)
    return plant, {a: simulate_excitation(MODEL, a, plant_params=plant) for a in ("x", "y")}


def test_identify_reads_the_bag_fits_it_and_writes_a_model(manoeuvre_runs, tmp_path, capsys):
    plant, runs = manoeuvre_runs
    bag = tmp_path / "bag"
    write_manoeuvre_bag(bag, runs)
    out_file = tmp_path / "identified.yaml"
    status, out, err = cli(["identify", str(bag), "--json", "--out", str(out_file)], capsys)
    assert status == 0, err
    result = json.loads(out)
    assert set(result["axes"]) == {"x", "y"}
    assert "torque_constant_nm_per_a" in result["held_fixed"] and result["fit_rms_m"] < 2e-8
    identified = load_model(out_file)
    for axis in ("x", "y"):
        values = result["axes"][axis]
        assert set(values) == set(IDENTIFIED) and all(set(v) == {"value", "ci95"} for v in values.values())
        # what the bag gave is what the arrays give: the round trip loses nothing
        direct = identify_axis(axis, runs[axis].voltages, runs[axis].measured, MODEL.axes[axis], T)
        for key, e in direct.values.items():
            assert values[key]["value"] == pytest.approx(e.value, rel=1e-12)
        truth = equivalent_values(plant.axes[axis], MODEL.axes[axis])
        for key, tol in TOLERANCE.items():
            assert abs(values[key]["value"] / truth[key] - 1) <= tol
            assert getattr(identified.axes[axis], key) == values[key]["value"]
    status, out, _ = cli(["identify", str(bag), "--axis", "y"], capsys)
    assert status == 0 and "moving_mass_kg" in out and "axis x" not in out


@pytest.mark.parametrize("case, message", [
    ("no manoeuvre", "no identification manoeuvre"),
    ("cut short", "cut short"),
    ("lost sample", "lost 1 of"),
])
def test_identify_refuses_a_bag_without_a_whole_manoeuvre(manoeuvre_runs, tmp_path, capsys, case, message):
    _, runs = manoeuvre_runs
    bag = tmp_path / "bag"
    if case == "no manoeuvre":
        write_manoeuvre_bag(bag, runs, law="deadbeat")
    elif case == "cut short":
        write_manoeuvre_bag(bag, {"x": runs["x"]}, stop_at=1500)
    else:
        write_manoeuvre_bag(bag, {"x": runs["x"]}, drop_step=700)
    status, out, err = cli(["identify", str(bag), "--axis", "x", "--json"], capsys)
    assert status == 2 and out == ""
    assert message in err


def test_identify_refuses_a_failed_manoeuvre(tmp_path, capsys):
    run = simulate_excitation(MODEL, "x", plant_params=load_params(), saturation_v=0.6)
    write_manoeuvre_bag(tmp_path / "bag", {"x": run})
    status, _, err = cli(["identify", str(tmp_path / "bag"), "--axis", "x"], capsys)
    assert status == 2 and "the manoeuvre failed" in err and "did not break away" in err


def test_identify_refuses_a_bag_whose_plant_did_not_apply_the_commands(manoeuvre_runs, tmp_path, capsys):
    _, runs = manoeuvre_runs
    bag = tmp_path / "bag"
    write_manoeuvre_bag(bag, {"x": runs["x"]}, plant_report=(900, "command missing: x", "step 900: no command from "
                                                                 "axis x within 1 s: holding 0 V until it answers"))
    status, _, err = cli(["identify", str(bag), "--axis", "x"], capsys)
    assert status == 2 and "not what the table got" in err and "command missing" in err


def test_identify_refuses_what_is_not_a_bag_a_loop_or_a_model(manoeuvre_runs, tmp_path, capsys):
    status, _, err = cli(["identify", str(tmp_path / "missing")], capsys)
    assert status == 2 and "does not exist" in err
    _, runs = manoeuvre_runs
    write_manoeuvre_bag(tmp_path / "bag", {"x": runs["x"]})
    bad_model = tmp_path / "model.yaml"
    bad_model.write_text("axes: [1, 2]\n")
    status, _, err = cli(["identify", str(tmp_path / "bag"), "--model", str(bad_model)], capsys)
    assert status == 2 and str(bad_model) in err
    write_manoeuvre_bag(tmp_path / "wrong", {"x": runs["x"]}, command_type="micropos_msgs/msg/AxisReference")
    status, _, err = cli(["identify", str(tmp_path / "wrong"), "--axis", "x"], capsys)
    assert status == 2 and "carries micropos_msgs/msg/AxisReference" in err
