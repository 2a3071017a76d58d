"""The paper's step and an automatic centring through real processes (plant, controllers, estimator, centring)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import cpu_hogs, requires_ros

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


def _centring(run_dir):
    """One centring through the graph, recorded into ``run_dir / "bag"``: (summary, bag directory)."""
    from micropos_bringup.jobs.centring import CentringRequest, run_centring

    req = CentringRequest(eccentricity_m=(4e-4, -3e-4), seed=2, rpm=60.0, max_cycles=4)
    return run_centring(req, run_dir, run_dir / "bag"), run_dir / "bag"


@pytest.fixture(scope="module")
def recorded_centring(tmp_path_factory):
    """One centring through the graph, recorded: (summary, bag directory)."""
    return _centring(tmp_path_factory.mktemp("centring"))


def test_centring_through_the_graph(recorded_centring):
    summary, _ = recorded_centring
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


def test_the_centring_run_starts_once_its_consumers_hear_the_plant_and_none_loses_the_first_samples(
        recorded_centring):
    """Read back with rosbags: the estimator answered every pick-up sample from the run's first, and the plant
    never ran on without a consumer (before the READY handshake the estimator's reader matched the plant late in
    most runs, lost steps 0-50, and the plant waited 2 s for the centring, then ran unpaced)."""
    summary, bag = recorded_centring
    steps: dict[str, list[int]] = {"/pickup/raw": [], "/pickup/estimate": []}
    faults = []
    for topic, msg in _decoded(bag, (*steps, "/diagnostics")):
        if topic == "/diagnostics":
            faults += [st.name for st in msg.status if "progress missing" in st.name
                       or "readers not matched" in st.name]
        else:   # a batch (micropos_common.batches): its items one by one
            steps[topic] += [int(m.step) for m in (msg.samples if topic == "/pickup/raw" else msg.estimates)]
    raw, est = steps["/pickup/raw"], steps["/pickup/estimate"]
    # every sample once, from step 0 (in log-time order a repaired sample may come after the next one)
    for name, got in (("raw", raw), ("estimates", est)):
        missing = sorted(set(range(max(got) + 1)) - set(got))
        assert sorted(got) == list(range(len(got))), (name, min(got), len(got), len(set(got)), missing[:10])
    assert len(est) >= summary["final_step"]
    assert faults == []
    assert summary["max_estimator_lag_steps"] <= 100


def _decoded(bag, topics):
    """(topic, message) of ``topics`` in ``bag``, in log-time order, read with rosbags (not our reader) from the
    definitions the bag stores."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        for conn in conns:
            store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        for conn, _, raw in reader.messages(connections=conns):
            yield conn.topic, store.deserialize_cdr(raw, conn.msgtype)


def _set_points(bag):
    """Every set-point the centring sent, in order: (topic, position m, apply_at_step), read with rosbags."""
    return [(topic, m.position, m.apply_at_step)
            for topic, m in _decoded(bag, ("/table/x/reference", "/table/y/reference"))]


def _late_set_points(bag) -> list[str]:
    return [st.message for _, msg in _decoded(bag, ("/diagnostics",)) for st in msg.status
            if "set-point late" in st.name]


def test_the_same_centring_on_a_loaded_machine_repeats_the_recorded_one_bit_for_bit(recorded_centring, tmp_path):
    """Lock-step runs are reproducible: with both cores kept busy by two other processes, the same request measures
    the same revolutions, sends the same set-points for the same steps and ends with the same figures, to the last
    bit. (Before the set-points named their step and the centring started before the plant, the table moved at
    whatever step a set-point happened to reach its controller: the same seed ended 30 nm or 64 nm off-centre.)"""
    summary, bag = recorded_centring
    with cpu_hogs(2):
        loaded, loaded_bag = _centring(tmp_path)
    assert _late_set_points(bag) == [] and _late_set_points(loaded_bag) == []
    sent = _set_points(bag)
    assert len(sent) == 2 * (summary["cycles"] - 1) and all(step > 0 for _, _, step in sent)
    assert _set_points(loaded_bag) == sent
    assert _recorded_decisions(loaded_bag) == _recorded_decisions(bag)
    for key in ("true_final_eccentricity_m", "measured_final_eccentricity_m", "cycles"):
        assert loaded[key] == summary[key], key


def _recorded_decisions(bag):
    """The recorded centring's eccentricity per measured revolution, read with rosbags (not our reader)."""
    out, seen = [], set()
    for _, st in _decoded(bag, ("/centring/status",)):
        key = (st.cycle, st.state, st.message)
        if st.state in (2, 3, 4, 6) and key not in seen:    # moving, centred, failed, coarse
            seen.add(key)
            out.append(st.eccentricity)
    return out


def test_replay_of_the_recorded_centring_agrees_on_every_revolution_and_shows_a_changed_estimator(
        recorded_centring, tmp_path):
    from micropos_bringup.jobs.replay import run_centring_replay

    summary, bag = recorded_centring
    recorded = _recorded_decisions(bag)
    assert len(recorded) == summary["cycles"]
    same = run_centring_replay(bag, tmp_path / "same")
    # started where the recorded centring was: with the same steps of its inputs taken in (the recorder may log
    # the start status some steps late, and a start one controller state off measures another revolution)
    assert same["recorded_start_steps_taken"] is not None, same["notes"]
    assert same["start_steps_taken"] == same["recorded_start_steps_taken"], same["statuses"][:2]
    assert same["recorded_first_cycle_eccentricity_m"] == recorded[0]
    said = [(st["steps_taken"], st["state"], st["message"][:90]) for st in same["statuses"][:6]]
    assert abs(same["first_cycle_difference_m"]) <= 1e-9, (said, same["pacing_stalls"])
    assert same["node_settings"]["pickup_estimator"]["spindle_rpm"] == 60.0     # as the recording job set it
    assert [c.get("recorded_eccentricity_m") for c in same["cycles"]] == recorded
    # and so does every later one: the recorded moves are those the replayed centring commands, for the same steps
    assert all(abs(c["difference_m"]) <= 1e-9 for c in same["cycles"]), same["cycles"]
    other = run_centring_replay(bag, tmp_path / "other", {"pickup_estimator": {"preset": "paper"}})
    assert abs(other["first_cycle_difference_m"]) > 1e-9        # another estimator decides otherwise, and says so
    assert other["node_settings"]["pickup_estimator"]["preset"] == "paper"


def test_replay_refuses_a_bag_recorded_before_the_samples_travelled_in_batches(tmp_path):
    """/pickup/raw of the per-step type: the estimator could not hear it; said, exit-2 material, no graph started."""
    from mcap.writer import Writer

    from micropos_bag.schema import message_definition
    from micropos_bringup.jobs.replay import ReplayError, run_centring_replay

    (tmp_path / "old").mkdir()
    with open(tmp_path / "old" / "old.mcap", "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="micropos before batches")
        for topic, type_name in (("/pickup/raw", "micropos_msgs/msg/PickupSample"),
                                 ("/centring/status", "micropos_msgs/msg/CentringStatus")):
            sid = w.register_schema(type_name, "ros2msg", message_definition(type_name).encode())
            w.add_message(w.register_channel(topic, "cdr", sid), log_time=1, publish_time=1, data=b"\x00\x01\x00\x00")
        w.finish()
    with pytest.raises(ReplayError, match="recorded before the samples travelled in batches"):
        run_centring_replay(tmp_path / "old", tmp_path / "run")
    assert not (tmp_path / "run").exists() or not any((tmp_path / "run").iterdir())


def test_replay_refuses_a_bag_of_another_tool(tmp_path):
    """A bag written by the mcap library, with a topic of its own: exit-2 material, no graph started."""
    from mcap.writer import Writer

    from micropos_bringup.jobs.replay import ReplayError, run_centring_replay

    (tmp_path / "foreign").mkdir()
    with open(tmp_path / "foreign" / "foreign.mcap", "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="another tool")
        sid = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data\n")
        cid = w.register_channel("/chatter", "cdr", sid)
        w.add_message(cid, log_time=1, publish_time=1, data=b"\x00\x01\x00\x00\x03\x00\x00\x00hi\x00")
        w.finish()
    with pytest.raises(ReplayError, match="/pickup/raw"):
        run_centring_replay(tmp_path / "foreign", tmp_path / "run")


def test_replay_settings_take_the_recorded_parameters_a_moved_model_file_and_the_users_changes(tmp_path):
    from micropos_bringup.jobs.replay import ReplayError, replay_settings

    run = tmp_path / "run"
    (run / "bag").mkdir(parents=True)
    (run / "model.yaml").write_text("# the run folder's model\n")
    recorded = {"pickup_estimator": {"spindle_rpm": 30.0, "model_file": "/gone/elsewhere/model.yaml"},
                "centring": {"tolerance_m": 2e-7}, "plant": {"seed": 4}}
    settings, notes = replay_settings(recorded, run / "bag", {"centring": {"max_cycles": 2}})
    assert settings["pickup_estimator"] == {"spindle_rpm": 30.0, "model_file": str(run / "model.yaml"),
                                            "use_sim_time": True}
    assert settings["centring"] == {"tolerance_m": 2e-7, "max_cycles": 2, "use_sim_time": True}
    assert set(settings) == {"pickup_estimator", "centring"} and notes == []
    (run / "model.yaml").unlink()
    settings, notes = replay_settings(recorded, run / "bag", {})
    assert "model_file" not in settings["pickup_estimator"] and "gone" in notes[0]
    settings, notes = replay_settings(None, run / "bag", {})
    assert settings["centring"] == {"use_sim_time": True} and "defaults" in notes[0]
    with pytest.raises(ReplayError, match="plant"):
        replay_settings(recorded, run / "bag", {"plant": {"seed": 1}})
