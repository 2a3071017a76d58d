"""``run identify`` through the graph (plant and both controllers as processes, recorded by the recorder node),
then ``identify`` on the bag it wrote: the manoeuvre keeps its limits and the fit finds the simulated table.

The truth is the plant file the run used (the default plant, machine.yaml, whose motor differs from the model's
datasheet values by a few percent: the fit is compared with the slide values that give the model that plant's
voltage-to-motion map, which tests/test_identification.py checks by simulation).
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from conftest import requires_ros

pytestmark = requires_ros

TOLERANCE = {"moving_mass_kg": 0.02, "viscous_friction_n_s_per_m": 0.02, "static_friction_n": 0.05,
             "coulomb_friction_n": 0.05}


def test_run_identify_through_the_graph_then_identify_the_bag(tmp_path, capsys):
    from micropos_bag.axis_streams import read_axis_streams
    from micropos_bringup.cli import identify_cmd
    from micropos_bringup.jobs.identify import IdentifyRequest, run_identify
    from micropos_control.identification import equivalent_values
    from micropos_plant.params import load_model, load_params

    bag = tmp_path / "bag"
    summary = run_identify(IdentifyRequest(axes=("y",)), tmp_path / "run", bag)
    plant, model = load_params(summary["plant"]["file"]), load_model(summary["model"]["file"])
    assert plant == load_params() and model == load_model()
    values = summary["axes"]["y"]
    truth = equivalent_values(plant.axes["y"], model.axes["y"])
    for key, tol in TOLERANCE.items():
        assert abs(values[key]["value"] / truth[key] - 1.0) <= tol, (key, values[key], truth[key])
        assert abs(values[key]["value"] - truth[key]) <= values[key]["ci95"], (key, values[key], truth[key])
    assert summary["fit_rms_m"] < 2e-8
    # the recorded loop: never beyond the saturation; x, without a set-point, held 0 V and did not move
    streams = read_axis_streams(bag)
    y, x = streams["y"], streams["x"]
    assert np.max(np.abs(y.voltages)) <= 2.5 and np.ptp(y.measured) > 1e-3
    assert np.all(x.voltages == 0.0) and np.ptp(x.measured) < 2e-7      # noise and 10 nm steps: a slip is um
    # the identified model is a model file; `identify BAG` on the same bag says the same
    identified = load_model(summary["identified_model"])
    assert identified.axes["y"].moving_mass_kg == values["moving_mass_kg"]["value"]
    parser = argparse.ArgumentParser(prog="micropos")
    identify_cmd.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["identify", str(bag), "--axis", "y", "--json"])
    assert args.func(args) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["axes"]["y"] == values
    # a bag without the manoeuvre of x: refused, with the reason
    args = parser.parse_args(["identify", str(bag), "--axis", "x"])
    assert args.func(args) == 2
    assert "no identification manoeuvre" in capsys.readouterr().err


def test_a_slide_the_drive_cannot_break_away_fails_the_run_with_the_reason(tmp_path):
    import pytest

    from micropos_bringup.jobs.graph_job import JobError
    from micropos_bringup.jobs.identify import IdentifyRequest, run_identify

    # 0.6 V cannot break the default plant's x slide away (about 1.25 V needed): the programme ends in FAULT at 0 V
    # and the controller says why on /diagnostics
    with pytest.raises(JobError, match=r"did not break away.*\(/diagnostics: axis x: identify: the slide did not"):
        run_identify(IdentifyRequest(axes=("x",), saturation_v=0.6), tmp_path / "run", tmp_path / "bag")
