"""The paper's step and an automatic centring through real processes (plant, controllers, estimator, centring)."""

from __future__ import annotations

import math

import numpy as np
from conftest import requires_ros

pytestmark = requires_ros


def test_step_through_the_graph_meets_the_goals_and_equals_the_pure_simulation(tmp_path):
    from micropos_bringup.jobs import step as step_job
    from micropos_control.simulate import simulate_step
    from micropos_plant.params import load_model, load_params

    captured = {}
    original = step_job.summarise

    def keep(req, params, truth, states):
        captured["truth"] = truth
        captured["states"] = states
        return original(req, params, truth, states)

    step_job.summarise = keep
    try:
        req = step_job.StepRequest(axis="x", from_m=0.005, to_m=0.0, duration_s=1.5, seed=3)
        summary = step_job.run_step(req, tmp_path)
    finally:
        step_job.summarise = original
    # the goals for the default law with the LVDT-class sensor
    assert summary["settle_time_s"] <= 1.15 * summary["min_time_bound_s"], summary
    assert summary["overshoot_m"] <= 1e-6
    assert summary["final_error_m"] <= 1e-7
    assert summary["saturated_fraction_at_rest"] == 0.0
    assert summary["max_abs_command_v"] <= 2.5
    assert all(p.endswith(".png") for p in summary["plots"])

    # the plant simulated the default plant and the controllers designed from the default model, which differ
    assert load_params(summary["plant"]["file"]) == load_params()
    assert load_params(summary["model"]["file"]) == load_model() != load_params()
    assert summary["model"]["source"].endswith("model.yaml") and summary["plant"]["source"].endswith("machine.yaml")

    # the graph adds no numerical difference in lock-step mode: the pure-core simulation with the same seed, the
    # same model and the same plant follows the very same trajectory
    sim = simulate_step(load_model(), "deadbeat", "x", 0.005, 0.0, 2.5, "lvdt", plant_params=load_params(), seed=3,
                        max_duration_s=1.5, hold_s=10.0)
    truth = sorted(captured["truth"], key=lambda t: t.step)
    graph_x = np.array([t.x_position for t in truth])
    n = min(len(graph_x), len(sim.positions))
    assert n > 1000
    # (seen once in ~20 runs: the graph one step late from step 0; the first states say whether the controller had
    # its set-point at step 0 or what else it did)
    first = {a: [(st.step, st.mode, st.message, st.voltage_applied) for st in captured["states"][a][:3]]
             for a in ("x", "y")}
    assert np.max(np.abs(graph_x[:n] - sim.positions[:n])) <= 1e-9, (first, graph_x[:4], sim.positions[:4])
    assert math.isclose(summary["settle_time_s"], sim.metrics["settle_time_s"], abs_tol=1e-9)


def test_centring_through_the_graph(tmp_path):
    from micropos_bringup.jobs.centring import CentringRequest, run_centring

    req = CentringRequest(eccentricity_m=(4e-4, -3e-4), seed=2, rpm=30.0, max_cycles=4)
    summary = run_centring(req, tmp_path)
    assert summary["centred"], summary["message"]
    assert summary["cycles"] <= 3
    assert summary["true_final_eccentricity_m"] <= 1e-7
    assert abs(summary["measured_final_eccentricity_m"] - summary["true_final_eccentricity_m"]) <= 2e-8
    assert summary["estimator_rms_ratio"] < 1.0  # the filter beats the raw pick-up while the table is still
    # both controllers measured every step of the run: compute figures of the worse axis, and of each
    by_axis = summary["law_compute_by_axis"]
    for axis in ("x", "y"):
        f = by_axis[axis]
        assert f["law_compute_steps"] >= summary["final_step"], (axis, f, summary["final_step"])
        assert 0.0 < f["law_compute_p50_s"] <= f["law_compute_p99_s"] <= f["law_compute_max_s"]
        assert 0.0 < f["law_compute_cpu_p50_s"] <= f["law_compute_cpu_p99_s"] <= f["law_compute_cpu_max_s"]
    assert summary["law_compute_p99_s"] == max(by_axis[a]["law_compute_p99_s"] for a in ("x", "y"))
