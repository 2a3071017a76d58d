"""``micropos run separation``: the job's request and machine files, and one short run through real processes.

The pure maths the job uses has its own tests beside its modules in micropos_pickup: test_revolution_sampling.py,
test_pickup_response.py, test_orientations.py and test_separation_truth.py (the whole chain on the plant's pure
core among them). Here: the request and its refusals, the run's machine YAML (the machine those tests build, as
the job writes it), and 3 orientations at 60 rpm through the graph.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import pytest
import yaml
from conftest import requires_ros
from helpers.separation_machine import separation_machine

from micropos_bringup.jobs import separation as js
from micropos_pickup.orientations import table_orientations
from micropos_plant.params import load_model, load_params


@pytest.fixture(scope="module")
def request_defaults():
    return js.load_request()


def run_params(req, tmp_path):
    return js.write_machine_files_of_run(req, tmp_path).plant


# ------------------------------------------------------------------------------------------ the request
def test_defaults_come_from_the_config_file_and_overrides_win():
    with open(js.default_config_path(), encoding="utf-8") as f:
        tree = yaml.safe_load(f)
    req = js.load_request()
    assert req.orientations == tree["orientations"] == 12
    assert req.rpm == tree["rpm"] and req.points == tree["points"]
    assert req.spindle_error_harmonics == tuple(tuple(h) for h in tree["spindle_error_harmonics"])
    new = js.load_request(orientations=4, rpm=60.0, seed=None)
    assert (new.orientations, new.rpm, new.seed) == (4, 60.0, tree["seed"])


@pytest.mark.parametrize(("changes", "named"), [
    ({"orientations": 1}, "orientations"),
    ({"orientations": 2.5}, "orientations"),
    ({"rpm": math.nan}, "rpm"),
    ({"rpm": 120.0}, "rpm"),
    ({"points": 4000, "rpm": 30.0}, "points"),          # more bins than samples in a revolution
    ({"signal": "filtered"}, "signal"),
    ({"tolerance_m": -1e-7}, "tolerance_m"),
    ({"seed": -1}, "seed"),
    ({"placement_offset_m": [1e-5, math.inf]}, "placement_offset_m"),
    ({"spindle_error_harmonics": [[1, 1e-8, 0.0]]}, "spindle_error_harmonics[0] order"),
    ({"spindle_error_harmonics": [[200, 1e-8, 0.0]]}, "spindle_error_harmonics[0] order"),
    ({"part_form_harmonics": [[3, math.nan, 0.0]]}, "part_form_harmonics[0] amplitude"),
    ({"part_form_harmonics": [[3, 1e-8]]}, "part_form_harmonics[0]"),
])
def test_bad_requests_are_refused_naming_the_field(changes, named):
    with pytest.raises(ValueError, match=re_escape(named)):
        js.load_request(**changes)


def re_escape(text):
    import re

    return re.escape(text)


def test_config_file_with_an_unknown_or_missing_key_is_refused(tmp_path):
    with open(js.default_config_path(), encoding="utf-8") as f:
        tree = yaml.safe_load(f)
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({**tree, "orientatons": 12}))
    with pytest.raises(ValueError, match="unknown key.*orientatons"):
        js.load_request(bad)
    del tree["rpm"]
    bad.write_text(yaml.safe_dump(tree))
    with pytest.raises(ValueError, match="missing key.*rpm"):
        js.load_request(bad)


def test_run_machine_yaml_carries_the_run_harmonics_speed_and_pose(tmp_path):
    req = js.load_request(rpm=45.0, part_form_harmonics=[[4, 2e-8, 0.5]], placement_offset_m=[1e-5, 2e-5])
    params = run_params(req, tmp_path)
    again = load_params(tmp_path / "plant.yaml")              # what the plant reads
    assert again == params
    assert params.spindle.speed_rpm == 45.0
    assert params.spindle.radial_error_harmonics == req.spindle_error_harmonics
    assert params.part.form_harmonics == ((4, 2e-8, 0.5),)
    assert params.part.offset_m == (1e-5, 2e-5)
    base = load_params()
    assert params.axes == base.axes and params.pickup == base.pickup   # everything else is the machine's
    model = load_params(tmp_path / "model.yaml")              # what the other nodes read: the model, with the run's
    assert model.axes == load_model().axes and model.spindle.speed_rpm == 45.0   # speed, not the plant's axes


def test_the_pure_tests_machine_is_the_one_the_job_runs(tmp_path, request_defaults):
    """helpers/separation_machine.py stands for the job's plant.yaml in the pure separation tests."""
    for kind in ("rotating-stylus", "rotating-table"):
        req = replace(request_defaults, rpm=60.0, machine_kind=kind)
        params = run_params(req, tmp_path / kind)
        expected = separation_machine(60.0, kind)
        assert params == replace(expected, part=replace(expected.part, offset_m=req.placement_offset_m))


def test_lost_harmonics_text_is_short():
    assert js.lost_harmonics_text([12, 24, 36]) == "12, 24, 36"
    assert js.lost_harmonics_text(list(range(4, 181, 4))) == "4, 8, 12, 16, ..., 180 (45 orders)"


def test_cli_refuses_bad_arguments_before_starting_anything(capsys, tmp_path):
    pytest.importorskip("rclpy")
    from micropos_bringup.cli.main import main

    out = tmp_path / "never"
    for args in (["--orientations", "1"], ["--rpm", "nan"], ["--tolerance-um", "-1"], ["--points", "5000"]):
        assert main(["run", "separation", *args, "--json", "--out", str(out)]) == 2
        captured = capsys.readouterr()
        assert captured.out == "" and "micropos run separation:" in captured.err
    assert not out.exists()


# ------------------------------------------------------------------------------------------ through the graph
@requires_ros
def test_separation_through_the_running_graph(tmp_path):
    """3 orientations at 60 rpm, 180 points, tolerance 2 um. The part lies 4 um off at orientation 0; once it is
    centred, each turn by 120 deg about the table's centring point moves it 2 x 4 sin(60 deg) = 6.9 um off
    again, so every orientation is re-centred (a table move) before its revolution is measured."""
    req = js.load_request(orientations=3, rpm=60.0, points=180, tolerance_m=2e-6, dwell_s=0.05,
                          placement_offset_m=[4e-6, 0.0], seed=3)
    t0 = time.monotonic()
    summary = js.run_separation(req, tmp_path / "run")
    wall = time.monotonic() - t0
    assert summary["orientations"] == 3
    assert summary["lost_harmonics"][:4] == [3, 6, 9, 12]             # the part's and the spindle's order 3 too
    assert summary["part_form_residual_m"] <= summary["part_goal_m"]
    assert summary["spindle_error_residual_m"] <= summary["spindle_goal_m"]
    assert summary["goal_met"]
    for rec, psi in zip(summary["per_orientation"], table_orientations(3), strict=True):
        assert rec["orientation_rad"] == pytest.approx(psi)
        assert rec["cycles"] >= 2                                      # off-centre: the table moved
        assert rec["true_eccentricity_m"] < 2e-6                       # centred while it was measured
        assert rec["table_motion_m"] < 1e-8                            # and the table stood still
        assert rec["samples"] >= 990
    for key in ("part_ront_m", "spindle_error_ront_m"):
        assert summary[key] > 0
    # the real-time factor's wall time is the run's, inside the job's (start-up and stop around it), and this graph
    # runs between a twentieth of real time and twenty times it on any machine it runs on (seconds, not ms)
    assert 0 < summary["sim_time_s"] / summary["real_time_factor"] < summary["job_time_s"]
    assert 0.05 < summary["real_time_factor"] < 20.0
    for path in summary["plots"] + summary["files"]:
        assert (tmp_path / "run" / path.split("/")[-1]).exists()
    print(f"separation through the graph: {summary['sim_time_s']:.1f} s simulated in {wall:.1f} s wall")
