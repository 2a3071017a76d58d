"""The live view: the graph served to Foxglove over its WebSocket protocol (issue 14, item 1).

The client is our own protocol client (micropos_live.protocol_client, written from the protocol's specification,
not the server's library); the server is foxglove-sdk's, inside the live node. Payloads are decoded with rosbags
from the schema text the server advertised, and compared with what an rclpy subscriber of the same topics received.
"""

from __future__ import annotations

import json
import re
import socket
import subprocess
import threading
import time

import pytest
from conftest import TOP, requires_ros
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from micropos_live.watchers import Watchers

MICROPOS = str(TOP / "micropos")


def test_watchers_count_each_client_once_and_forget_a_topic_when_its_last_client_leaves():
    w = Watchers()
    g0 = w.generation
    w.subscribe(1, "/a")
    w.subscribe(1, "/a")          # a repeat changes nothing
    w.subscribe(2, "/a")
    w.subscribe(2, "/b")
    assert w.wanted() == {"/a", "/b"} and w.clients("/a") == 2 and w.generation > g0
    g1 = w.generation
    w.unsubscribe(3, "/a")        # a client that never subscribed
    w.unsubscribe(1, "/c")        # a topic nobody watches
    assert w.generation == g1
    w.unsubscribe(1, "/a")
    assert w.wanted() == {"/a", "/b"} and w.clients("/a") == 1
    w.unsubscribe(2, "/a")
    w.unsubscribe(2, "/b")
    assert w.wanted() == frozenset() and w.clients("/a") == 0


def _field_names(definition: str) -> set[str]:
    """The field names of a message type's top level, read from its ros2msg text as a user reads the .msg
    (constants, ``TYPE NAME=VALUE``, are not fields)."""
    root = definition.split("\n" + "=" * 80 + "\n", maxsplit=1)[0]
    names = set()
    for raw in root.splitlines():
        words = raw.split("#", 1)[0].split()
        if len(words) >= 2 and "=" not in words[1]:
            names.add(words[1])
    return names


def test_layout_file_is_the_generated_one_and_every_path_names_a_field_of_its_topic():
    from micropos_bag.schema import message_definition
    from micropos_live.layout import SERIES, X_PATHS, layout_json

    text = (TOP / "docs" / "foxglove_layout.json").read_text()
    assert text == layout_json(), "docs/foxglove_layout.json is stale: micropos live --layout > it"
    layout = json.loads(text)
    found = set(re.findall(r'"(/[a-z_/]+\.[a-z_]+(?:\[:\]\.[a-z_]+)?)"', text))
    wanted = {p for paths in SERIES.values() for p in paths} | set(X_PATHS.values())
    assert wanted <= found and layout["content"]["type"] == "split"
    types = {"feedback": "AxisFeedback", "reference": "AxisReference", "command": "AxisCommand",
             "controller_state": "ControllerState", "raw": "PickupSampleBatch", "estimate": "PickupEstimateBatch"}
    items = {"PickupSampleBatch": ("samples", "PickupSample"), "PickupEstimateBatch": ("estimates", "PickupEstimate")}
    share = {"micropos_msgs": TOP / "src" / "micropos_msgs"}
    for path in found:
        topic, field = path.split(".", 1)
        type_name = types[topic.rsplit("/", 1)[1]]
        if "[:]." in field:      # a batch: every item's field
            array, field = field.split("[:].")
            assert (array, field) and items[type_name][0] == array, path
            assert array in _field_names(message_definition(f"micropos_msgs/msg/{type_name}", share)), path
            type_name = items[type_name][1]
        assert field in _field_names(message_definition(f"micropos_msgs/msg/{type_name}", share)), path


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@requires_ros
def test_a_client_watches_the_table_move_decoding_with_the_advertised_schemas(tmp_path):
    """Connect, subscribe, decode with the advertised schema, see the table move: every feedback the client got
    is the message an rclpy subscriber got for that step, none lost or reordered."""
    from micropos_bringup.jobs.graph_job import GraphJob, LiveView
    from micropos_common import qos, topics
    from micropos_common.progress import ProgressReporter
    from micropos_live.protocol_client import FoxgloveClient
    from micropos_msgs.msg import AxisFeedback, AxisReference

    steps = 1200
    overrides = {"plant": {"initial_x_m": 0.005, "initial_y_m": 0.0025}}
    watched = (topics.feedback_topic("x"), topics.command_topic("x"), topics.PLANT_TRUTH)
    overrides["live"] = {"max_rate_hz": 0.0}   # every message, not the sampled view
    with GraphJob(("plant", "deadbeat_x", "deadbeat_y"), overrides, tmp_path, live=LiveView(port=0)) as job:
        assert job.live_url and job.live_url.startswith("ws://127.0.0.1:")
        ros_feedback: dict[int, float] = {}
        job.node.create_subscription(AxisFeedback, topics.feedback_topic("x"),
                                     lambda m: ros_feedback.__setitem__(m.step, m.position), qos.STREAM_QOS)
        client = FoxgloveClient(job.live_url)
        assert client.wait_for(lambda: client.server_info is not None
                               and all(client.channel(t) for t in watched), 20.0), sorted(
            c.topic for c in client.channels.values())
        for t in watched:
            ch = client.channel(t)
            assert ch.encoding == "cdr" and ch.schema_encoding == "ros2msg" and ch.schema_name.count("/") == 2
        client.subscribe([client.channel(t) for t in watched])
        # the live node subscribes on demand: wait until the graph shows its readers (2 on the feedback: it and
        # the controller; the job's own is a third)
        assert job.spin_until(lambda: job.node.count_subscribers(topics.feedback_topic("x")) >= 3
                              and job.node.count_subscribers(topics.command_topic("x")) >= 2
                              and job.node.count_subscribers(topics.PLANT_TRUTH) >= 1, 20.0)
        got: list = []
        # the job takes every step in twice (rclpy, the client): it paces the plant by the slower of the two, so
        # that neither falls a queue behind on a busy machine
        reporter = ProgressReporter(job.node)
        store = get_typestore(Stores.EMPTY)

        def decoded(m):
            if m.channel.schema_name not in store.fielddefs:
                store.register(get_types_from_msg(m.channel.schema, m.channel.schema_name))
            return store.deserialize_cdr(m.payload, m.channel.schema_name)

        def client_truth_step() -> int:
            """The newest step of the truth batches the client got (-1: none yet)."""
            truth = [m for m in list(got) if m.channel.topic == topics.PLANT_TRUTH]
            return int(decoded(truth[-1]).step) if truth else -1

        def report() -> None:
            client_step = client_truth_step()
            if ros_feedback and client_step >= 0:
                reporter.taken(min(max(ros_feedback), client_step))

        job.node.create_timer(0.005, report)
        done = threading.Event()
        reader = threading.Thread(target=client.wait_for, args=(done.is_set, 120.0, got.append), daemon=True)
        reader.start()
        ref = job.node.create_publisher(AxisReference, topics.reference_topic("x"), qos.LATCHED_QOS)
        ref.publish(AxisReference(position=0.001))
        job.wait_subscribed([ref])
        job.start_plant(steps, truth_readers=0)
        # the run's last truth (step `steps`, after its last step) closes the last batch
        assert job.spin_until(lambda: len(ros_feedback) >= steps and client_truth_step() >= steps, 120.0)
        done.set()
        reader.join()
        client.close()
    by_topic: dict[str, list] = {t: [] for t in watched}
    for m in list(got):
        by_topic[m.channel.topic].append(decoded(m))
    feedback = by_topic[topics.feedback_topic("x")]
    assert [f.step for f in feedback] == list(range(len(feedback))) and len(feedback) >= steps
    assert all(f.position == ros_feedback[f.step] for f in feedback)
    truth = [state for batch in by_topic[topics.PLANT_TRUTH] for state in batch.states]   # batches of the steps
    assert [t.step for t in truth] == list(range(steps + 1))
    assert truth[0].x_position == pytest.approx(0.005, abs=1e-9)
    assert abs(truth[-1].x_position - 0.001) < 1e-6            # it moved 4 mm and settled on the set-point
    commands = by_topic[topics.command_topic("x")]
    assert max(abs(c.voltage) for c in commands) > 1.0
    # every step's command from the first the client got on, in order, none twice (the plant waits for the readers
    # of its own streams, not for a controller's writer to match the live node's reader: seen once in CI, the first
    # 10 steps' commands went out before that match, once 22), and that match came within the run's first sixth
    got_steps = [c.step for c in commands]
    first = got_steps[0]
    assert first <= steps // 6 and all(a < b for a, b in zip(got_steps, got_steps[1:], strict=False)), got_steps[:30]
    assert set(range(first, steps)) <= set(got_steps), sorted(set(range(first, steps)) - set(got_steps))[:20]


@requires_ros
def test_run_step_live_serves_while_it_runs_and_json_stays_alone_on_stdout(tmp_path):
    from micropos_live.protocol_client import FoxgloveClient

    proc = subprocess.Popen([MICROPOS, "run", "step", "--live", "0", "--json", "--duration-s", "3",
                             "--out", str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        port_file = tmp_path / "live_port"
        deadline = time.monotonic() + 120
        while not port_file.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert port_file.exists(), proc.stderr.read() if proc.poll() is not None else "no port file"
        # the job writes the port once its live node serves, then starts the run: the graph is there
        got: list = []
        with FoxgloveClient(f"ws://127.0.0.1:{int(port_file.read_text())}") as client:
            assert client.wait_for(lambda: client.channel("/table/x/feedback") is not None, 30.0)
            assert client.server_info["name"] == "micropos"
            channel = client.channel("/table/x/feedback")
            client.subscribe([channel])
            client.wait_for(lambda: False, 180.0, got.append)   # until the job ends and the server closes
        out, err = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    summary = json.loads(out)
    assert summary["final_error_m"] < 1e-7
    assert re.search(r"live view on ws://127\.0\.0\.1:\d+", err)
    # the default view is sampled: the latest feedback 50 times a second, in step order
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(channel.schema, channel.schema_name))
    steps = [store.deserialize_cdr(m.payload, channel.schema_name).step for m in got]
    assert len(steps) >= 10 and steps == sorted(set(steps)), steps[:20]
    span_s = (got[-1].log_time_ns - got[0].log_time_ns) * 1e-9
    gaps = [later - earlier for earlier, later in zip(steps, steps[1:], strict=False)]
    assert (len(got) - 1) / span_s <= 55.0 and max(gaps) > 1


@requires_ros
def test_a_port_taken_fails_the_job_naming_the_live_node_and_bad_options_change_nothing(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        run = subprocess.run([MICROPOS, "run", "step", "--live", str(port), "--duration-s", "0.2",
                              "--out", str(tmp_path)], check=False, capture_output=True, text=True,
                             timeout=180)
    assert run.returncode == 1 and "live" in run.stderr and "Traceback" not in run.stderr, run.stderr
    assert "cannot serve the live view" in (tmp_path / "logs" / "live.log").read_text()
    for argv in (["run", "step", "--live", "70000"], ["run", "centring", "--live-host", "", "--live"],
                 ["live", "--port", "-1"], ["live", "--domain", "999"]):
        bad = subprocess.run([MICROPOS, *argv], check=False, capture_output=True, text=True, timeout=60)
        assert bad.returncode == 2 and "Traceback" not in bad.stderr, (argv, bad.stderr)


def test_the_client_refuses_a_server_that_does_not_speak_the_protocol():
    from micropos_live.protocol_client import FoxgloveClient

    port = _free_port()
    with socket.socket() as s:
        s.bind(("127.0.0.1", port))
        s.listen()

        def answer():
            conn, _ = s.accept()
            conn.recv(4096)
            conn.sendall(b"HTTP/1.1 404 Not Found\r\nContent-Length: 0\r\n\r\n")
            conn.close()

        t = threading.Thread(target=answer, daemon=True)
        t.start()
        with pytest.raises(Exception, match="404|Handshake"):
            FoxgloveClient(f"ws://127.0.0.1:{port}", timeout_s=5.0)
