"""recorder_node through real processes: a lock-step run recorded message for message, SIGKILL + repair, losses.

The plant runs as its own process, the recorder as another; in the test process the LockStepDriver answers the
plant and a witness node subscribes (raw) to the same topics, so the test knows every message that was
published and its exact CDR bytes. The bags are read back with rosbags, and with the ``mcap`` library (CRCs
checked) plus rclpy's CDR deserializer; the type hashes and .msg texts are compared with the installed ones.
"""

from __future__ import annotations

import json
import re
import signal
import time
from pathlib import Path

import pytest
import yaml
from conftest import requires_ros
from helpers.lockstep import LockStepDriver

pytestmark = requires_ros

STEPS = 300


def _share(package: str) -> Path:
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory(package))


def _installed(type_name: str) -> tuple[str, str]:
    """(the installed .msg text, the RIHS01 hash rosidl generated) of ``pkg/msg/Type``."""
    pkg, _, name = type_name.split("/")
    msg_dir = _share(pkg) / "msg"
    info = json.loads((msg_dir / f"{name}.json").read_text())
    type_hash = next(h["hash_string"] for h in info["type_hashes"] if h["type_name"] == type_name)
    return (msg_dir / f"{name}.msg").read_text(), type_hash


def _lock_step_topics():
    from rosgraph_msgs.msg import Clock

    from micropos_common import qos, topics
    from micropos_msgs.msg import AxisCommand, AxisFeedback, PickupSampleBatch, PlantTruthBatch

    out = {topics.CLOCK: ("rosgraph_msgs/msg/Clock", Clock, qos.CLOCK_QOS),
           topics.PICKUP_RAW: ("micropos_msgs/msg/PickupSampleBatch", PickupSampleBatch, qos.STREAM_QOS),
           topics.PLANT_TRUTH: ("micropos_msgs/msg/PlantTruthBatch", PlantTruthBatch, qos.STREAM_QOS)}
    for axis in topics.AXES:
        out[topics.feedback_topic(axis)] = ("micropos_msgs/msg/AxisFeedback", AxisFeedback, qos.STREAM_QOS)
        out[topics.command_topic(axis)] = ("micropos_msgs/msg/AxisCommand", AxisCommand, qos.STREAM_QOS)
    return out


class Witness:
    """An in-process node that keeps the raw CDR bytes of every message on the given topics, in order."""

    def __init__(self, ros, topics: dict):
        self.node = ros.node("witness")
        self.got: dict[str, list[bytes]] = {name: [] for name in topics}
        for name, (_, cls, qos) in topics.items():
            self.node.create_subscription(cls, name, self.got[name].append, qos, raw=True)


def _steps_of(raws: list[bytes], type_name: str, cls) -> list[int]:
    """The plant steps of the records in ``raws``: a batch's items one by one (micropos_common.batches)."""
    from rclpy.serialization import deserialize_message

    from micropos_common.batches import items_of

    return [int(m.step) for raw in raws for m in items_of(type_name, deserialize_message(raw, cls))]


def _wait_recorder_subscribed(ros, probe, names, timeout_s: float = 20.0) -> None:
    def subscribed() -> bool:
        return all(any(i.node_name == "recorder" for i in probe.get_subscriptions_info_by_topic(t)) for t in names)

    assert ros.spin_until(subscribed, timeout_s), "the recorder did not subscribe to " + ", ".join(
        t for t in names if not any(i.node_name == "recorder" for i in probe.get_subscriptions_info_by_topic(t)))
    ros.spin_for(1.0)  # let the publishers' side of discovery match the recorder's readers too


def _mcap_messages(bag_dir: Path):
    """{topic: [(schema, channel, message)]} in file order, CRCs checked, plus the summary and metadata records."""
    from mcap.reader import make_reader

    with open(next(bag_dir.glob("*.mcap")), "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        header = reader.get_header()
        summary = reader.get_summary()
        records = {m.name: m.metadata for m in reader.iter_metadata()}
        by_topic: dict[str, list] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            by_topic.setdefault(channel.topic, []).append((schema, channel, message))
    return header, summary, records, by_topic


def _record_lock_step_run(ros, launch_node, bag_dir: Path, extra_args=(), kill_at: int | None = None):
    """Plant + recorder processes, a latched set-point published before the recorder starts, a STEPS run."""
    from micropos_common import qos, topics
    from micropos_msgs.msg import AxisReference

    watched = _lock_step_topics()
    probe = ros.node("probe")
    latched = probe.create_publisher(AxisReference, topics.reference_topic("x"), qos.LATCHED_QOS)
    reference = AxisReference(position=0.0025)
    reference.header.frame_id = "x"
    latched.publish(reference)  # before the recorder exists: only a transient-local subscription gets it
    plant = launch_node("micropos_plant", "plant_node")
    recorder = launch_node("micropos_bag", "recorder_node", "-p", f"bag_dir:={bag_dir}", *extra_args)
    driver = LockStepDriver(ros)
    witness = Witness(ros, watched)
    # /plant/progress: the driver's READY, as a controller says it
    _wait_recorder_subscribed(ros, probe, [*watched, topics.reference_topic("x"), topics.DIAGNOSTICS,
                                           topics.PLANT_PROGRESS])
    if kill_at is None:
        driver.run(STEPS)
    else:
        from micropos_msgs.srv import StartRun

        assert ros.spin_until(driver.start_client.service_is_ready, 20.0)
        future = driver.start_client.call_async(StartRun.Request(steps=STEPS))
        assert ros.spin_until(future.done, 10.0) and future.result().accepted
        assert ros.spin_until(lambda: len(driver.truth) >= kill_at, 30.0)
        recorder.proc.send_signal(signal.SIGKILL)
        assert ros.spin_until(lambda: driver.truth and driver.truth[-1].step >= STEPS, 60.0)
    truth_type, truth_cls, _ = watched[topics.PLANT_TRUTH]
    assert ros.spin_until(lambda: len(_steps_of(witness.got[topics.PLANT_TRUTH], truth_type, truth_cls)) == STEPS + 1,
                          10.0)
    ros.spin_for(1.0)  # the recorder is another process: give it the time to take the last messages
    return plant, recorder, witness, watched


def test_lock_step_run_is_recorded_message_for_message(ros, launch_node, tmp_path):
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader as RosbagsReader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from micropos_common import topics
    from micropos_msgs.msg import AxisReference
    from micropos_plant.params import load_params

    bag_dir = tmp_path / "run"
    t_start = time.time_ns()
    _, recorder, witness, watched = _record_lock_step_run(ros, launch_node, bag_dir)
    probe = ros.node("probe2")
    assert recorder.stop(signal.SIGINT) == 0, recorder.output()
    t_end = time.time_ns()
    log = recorder.output()
    assert "0 messages lost" in log, log
    reference_topic = topics.reference_topic("x")
    expected_topics = {*watched, reference_topic, topics.DIAGNOSTICS, topics.PLANT_PROGRESS}

    # every step of every lock-step topic once (the protocol: steps 0..N-1, truth also after the last step)
    steps = {name: [deserialize_message(raw, watched[name][1]) for raw in raws] for name, raws in witness.got.items()
             if name != topics.CLOCK}
    for name in steps:
        n = STEPS + 1 if name == topics.PLANT_TRUTH else STEPS
        assert _steps_of(witness.got[name], *watched[name][:2]) == list(range(n)), name

    # rosbags: topics, types, definitions (hash of the stored text = rosidl's), QoS, and the raw bytes in order
    with RosbagsReader(bag_dir) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert set(conns) == expected_topics  # nothing more: /rosout and /parameter_events are left out
        store = get_typestore(Stores.EMPTY)
        for conn in conns.values():
            text, type_hash = _installed(conn.msgtype)
            assert conn.digest == type_hash
            assert conn.msgdef.data.startswith(text)
            store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        for name, (type_name, _, qos) in watched.items():
            assert conns[name].msgtype == type_name
            (offered,) = conns[name].ext.offered_qos_profiles
            assert (offered.reliability.name, offered.durability.name) == (qos.reliability.name, qos.durability.name)
            # history and depth are what discovery tells about a remote publisher (rmw: unknown, 0)
            (graph_says,) = [i.qos_profile for i in probe.get_publishers_info_by_topic(name)
                             if i.node_name != "witness"]
            assert (offered.history.name, offered.depth) == (graph_says.history.name, graph_says.depth)
        (latched,) = conns[reference_topic].ext.offered_qos_profiles
        assert latched.durability.name == "TRANSIENT_LOCAL"
        got: dict[str, list[bytes]] = {}
        decoded_steps: dict[str, list[int]] = {}
        for conn, _, raw in reader.messages():
            got.setdefault(conn.topic, []).append(bytes(raw))
            if conn.topic in steps:
                decoded_steps.setdefault(conn.topic, []).append(store.deserialize_cdr(raw, conn.msgtype).step)
    for name in watched:
        assert got[name] == witness.got[name], name  # message for message, byte for byte, in order
    assert decoded_steps == {name: [m.step for m in msgs] for name, msgs in steps.items()}
    (set_point,) = got[reference_topic]  # the latched set-point published before the recorder started
    assert deserialize_message(set_point, AxisReference).position == 0.0025

    # mcap reader + rclpy: header, schemas, channel metadata, times, sequence numbers, decoded equality
    header, summary, records, by_topic = _mcap_messages(bag_dir)
    assert header.profile == "ros2"
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
    for schema in summary.schemas.values():
        if schema.name.startswith("micropos_msgs/"):
            assert "\n" + "=" * 80 + "\nMSG: std_msgs/Header\n" in schema.data.decode()
    for ch in summary.channels.values():
        assert ch.message_encoding == "cdr"
        assert ch.metadata["topic_type_hash"] == _installed(summary.schemas[ch.schema_id].name)[1]
        profiles = yaml.safe_load(ch.metadata["offered_qos_profiles"])
        if ch.topic in watched:
            assert [(p["reliability"], p["durability"]) for p in profiles] == [("reliable", "volatile")]
    for name, (_, cls, _) in watched.items():
        items = by_topic[name]
        assert [deserialize_message(m.data, cls) for _, _, m in items] == [
            deserialize_message(raw, cls) for raw in witness.got[name]]
        for _, _, m in items:
            assert t_start <= m.publish_time <= m.log_time <= t_end
        seqs = [m.sequence for _, _, m in items]  # the publisher's own numbering: one publisher, no gap
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), name

    # metadata.yaml agrees with the file, carries the loss account and the simulated time span
    meta = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert yaml.safe_load(records["rosbag2"]["serialized_metadata"]) == meta
    stats = summary.statistics
    assert meta["message_count"] == stats.message_count == sum(len(v) for v in by_topic.values())
    assert meta["starting_time"]["nanoseconds_since_epoch"] == stats.message_start_time
    assert meta["duration"]["nanoseconds"] == stats.message_end_time - stats.message_start_time
    counts = {e["topic_metadata"]["name"]: e["message_count"] for e in meta["topics_with_message_count"]}
    assert set(counts) == expected_topics
    assert counts == {name: len(by_topic.get(name, [])) for name in counts}
    custom = meta["custom_data"]
    assert custom["micropos_recorder_lost_messages"] == "0" and custom["micropos_recorder_unchecked_topics"] == ""
    # the recorder was subscribed before the run began: it has every stream message from the first on
    assert not any(name in custom["micropos_recorder_before_first_by_topic"] for name in watched)
    period_ns = round(load_params().sample_period_s * 1e9)
    assert custom["micropos_sim_time_start_ns"] == "0"  # /clock of step 0
    assert custom["micropos_sim_time_end_ns"] == str(STEPS * period_ns)  # the truth after the last step


def test_sigkill_mid_run_then_repair_recovers_a_prefix_of_every_topic(ros, launch_node, tmp_path):
    from rosbags.rosbag2 import Reader as RosbagsReader

    from micropos_bag import repair_bag
    from micropos_common import topics

    bag_dir = tmp_path / "killed"
    kill_at = STEPS // 2
    _, recorder, witness, watched = _record_lock_step_run(
        ros, launch_node, bag_dir, ("-p", "chunk_interval_s:=0.05", "-p", "compression:=lz4"), kill_at=kill_at)
    assert recorder.proc.wait(timeout=10) == -signal.SIGKILL
    assert not (bag_dir / "metadata.yaml").exists()  # it never got to close
    report = repair_bag(bag_dir)
    assert not report.was_intact and report.recovered_messages > 0
    _, summary, _, by_topic = _mcap_messages(bag_dir)
    assert {ci.compression for ci in summary.chunk_indexes} == {"lz4"}
    for name in watched:
        recovered = [m.data for _, _, m in by_topic.get(name, [])]
        assert recovered == witness.got[name][:len(recovered)], name  # exactly what came first, nothing else
    # every chunk closed 50 ms of log time before the kill is back; allow a generous lag of the recorder
    truth_type, truth_cls, _ = watched[topics.PLANT_TRUTH]
    recovered_truth = _steps_of([m.data for _, _, m in by_topic[topics.PLANT_TRUTH]], truth_type, truth_cls)
    assert len(recovered_truth) >= kill_at // 2, report
    with RosbagsReader(bag_dir) as reader:
        assert reader.message_count == report.recovered_messages
        assert {c.topic for c in reader.connections} >= set(by_topic)


def test_lost_messages_are_counted_reported_and_written_down(ros, launch_node, tmp_path):
    """A recorder with a one-deep queue cannot keep up with a burst: what it lost is said to the message in the bag
    and in the log at close, and on /diagnostics as the count grows."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String

    from micropos_common import qos, topics

    burst = 20_000
    bag_dir = tmp_path / "lossy"
    node = ros.node("flood")
    # keep-last 1 on both sides: a sample not taken before the next one arrives is gone
    pub = node.create_publisher(String, "/burst", QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
    statuses: list = []
    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, lambda m: statuses.extend(m.status),
                             qos.DIAGNOSTICS_QOS)
    recorder = launch_node("micropos_bag", "recorder_node", "-p", f"bag_dir:={bag_dir}",
                           "-p", "topics:=['/burst']", "-p", "queue_depth:=1")
    pub.publish(String(data="warm-up"))  # the recorder's first message of this publisher: its baseline
    assert ros.spin_until(lambda: pub.get_subscription_count() > 0, 20.0), recorder.output()
    ros.spin_for(1.0)
    pub.publish(String(data="after match"))
    ros.spin_for(0.5)
    for i in range(burst):
        pub.publish(String(data=f"burst {i}"))
    published = burst + 2  # publication sequence numbers 1 (warm-up), 2 (after the match), 3 ... burst + 2

    def lost_status():
        found = [s for s in statuses if s.name == "recorder: messages lost"]
        return found[-1] if found else None

    assert ros.spin_until(lambda: lost_status() is not None, 10.0), recorder.output()
    assert recorder.stop(signal.SIGTERM) == 0, recorder.output()  # SIGTERM finishes the bag as SIGINT does
    status = lost_status()
    assert status.level == DiagnosticStatus.ERROR
    meta = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    lost = int(meta["custom_data"]["micropos_recorder_lost_messages"])
    assert meta["custom_data"]["micropos_recorder_lost_by_topic"] == f"/burst={lost}"
    _, summary, _, by_topic = _mcap_messages(bag_dir)
    messages = [m for _, _, m in by_topic["/burst"]]
    assert summary.statistics.message_count == len(messages) == meta["message_count"]  # a finished file
    seqs = [m.sequence for m in messages]
    assert seqs == sorted(set(seqs))
    assert lost > 0 and lost == sum(b - a - 1 for a, b in zip(seqs, seqs[1:], strict=False))
    # everything published from the recorder's first message on is either in the bag or counted lost
    first = seqs[0]
    assert first <= 2
    assert len(messages) + lost == published - first + 1
    assert deserialize_message(messages[-1].data, String).data == f"burst {burst - 1}"  # keep-last keeps the newest
    # /diagnostics says the count as it grows (at most once a second: the last report may precede the last
    # losses, on a loaded machine by seconds); the log at close says the final count
    reported = [int(re.search(r"(\d+) messages lost", s.message).group(1)) for s in statuses
                if s.name == "recorder: messages lost"]
    assert reported == sorted(reported) and 0 < reported[-1] <= lost
    assert f"{lost} messages lost" in recorder.output()


@pytest.mark.parametrize(("args", "what"), [
    (("-p", "topics:=['table/x/command']"), "topics"),
    (("-p", "topics:=['/ok', '/a b']"), "topics"),
    (("-p", "queue_depth:=0"), "queue_depth"),
    (("-p", "chunk_interval_s:=0.0"), "chunk_interval_s"),
])
def test_bad_parameters_are_refused_by_name(launch_node, tmp_path, args, what):
    proc = launch_node("micropos_bag", "recorder_node", "-p", f"bag_dir:={tmp_path / 'b'}", *args)
    assert proc.proc.wait(timeout=20) == 2, proc.output()
    out = proc.output()
    assert "refused to start" in out and what in out, out
    assert not (tmp_path / "b").exists()  # refused before anything was created


def test_an_existing_bag_is_not_overwritten(launch_node, tmp_path):
    bag_dir = tmp_path / "old"
    bag_dir.mkdir()
    (bag_dir / "old_0.mcap").write_bytes(b"precious")
    proc = launch_node("micropos_bag", "recorder_node", "-p", f"bag_dir:={bag_dir}")
    assert proc.proc.wait(timeout=20) == 2, proc.output()
    assert "bag_dir" in proc.output() and "not empty" in proc.output()
    assert (bag_dir / "old_0.mcap").read_bytes() == b"precious"
