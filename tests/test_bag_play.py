"""``micropos bag play``: a bag written here (rclpy's own serializer, our writer) republished into a subscriber.

The subscriber takes the raw CDR: what it receives must be the bag's bytes (up to the middleware's padding), in
the bag's log-time order, none lost; ``--rate R`` must not go faster than the log times scaled by R; bad input
is refused with exit 2.
"""

from __future__ import annotations

import subprocess
import time

import pytest
from conftest import TOP, requires_ros

from micropos_bag.playback import DEFAULT_QOS, StepPacer, play_qos
from micropos_bag.writer import BagWriter

MICROPOS = str(TOP / "micropos")
OUR_MSGS = {"micropos_msgs": TOP / "src" / "micropos_msgs"}
T0 = 1_700_000_000_000_000_000
STREAM = {"history": "keep_last", "depth": 1000, "reliability": "reliable", "durability": "volatile",
          "liveliness": "automatic"}
LATCHED = {**STREAM, "depth": 1, "durability": "transient_local"}


def test_the_recorded_qos_is_republished_and_a_bag_without_it_gets_the_ros_default():
    from micropos_bag.metadata import qos_profiles_yaml

    assert play_qos(qos_profiles_yaml([STREAM])) == {"history": "keep_last", "depth": 1000,
                                                     "reliability": "reliable", "durability": "volatile"}
    latched = play_qos(qos_profiles_yaml([LATCHED, STREAM]))   # the first publisher's, as ros2 bag play does
    assert latched["durability"] == "transient_local" and latched["depth"] == 1
    assert play_qos("") == DEFAULT_QOS and play_qos("not: [valid") == DEFAULT_QOS


def test_the_pacer_holds_a_step_until_every_consumer_is_within_the_window():
    pacer = StepPacer(50, expect=("centring",), first_step=0)
    assert pacer.may_publish(50) and not pacer.may_publish(51)
    pacer.report("centring", 100)
    pacer.report("job", 60)                      # a second consumer, heard from now
    assert pacer.may_publish(110) and not pacer.may_publish(111)
    pacer.report("centring", 10)                 # a late, older report does not move it back
    pacer.withdraw("job")
    assert pacer.may_publish(150) and not pacer.may_publish(151)
    with pytest.raises(ValueError):
        StepPacer(0)


def test_a_split_at_a_step_puts_every_input_up_to_it_first_and_keeps_log_order_within_each_part():
    from micropos_bag.playback import PlaybackPlan, split_at_step
    from micropos_bag.reader import BagMessage

    # log order as a recorder taking its topics by turns writes it: raw 3 and 4 before the states of 2 and 3
    logged = [("/clock", None), ("/pickup/raw", 1), ("/pickup/raw", 2), ("/pickup/raw", 3), ("/clock", None),
              ("/pickup/raw", 4), ("/state", 2), ("/state", 3), ("/clock", None), ("/pickup/raw", 5)]
    msgs = [BagMessage(topic, f"t/{topic}", i, i, i, bytes([i])) for i, (topic, _) in enumerate(logged)]
    plan = PlaybackPlan([], msgs, [k for _, k in logged], None)
    split, n = split_at_step(plan, 3)
    assert [m.log_time_ns for m in split.messages[:n]] == [0, 1, 2, 3, 4, 6, 7]
    assert [m.log_time_ns for m in split.messages[n:]] == [5, 8, 9]
    assert sorted(m.log_time_ns for m in split.messages) == list(range(len(logged)))   # nothing lost or doubled
    assert split.steps == [plan.steps[m.log_time_ns] for m in split.messages]
    assert split_at_step(plan, -1)[1] == 0 and split_at_step(plan, 99)[1] == len(logged)   # none taken; all


def _write_bag(path, steps: int, period_ns: int) -> list[bytes]:
    from rclpy.serialization import serialize_message

    from micropos_msgs.msg import AxisFeedback

    payloads = []
    with BagWriter(path, share_dirs=OUR_MSGS, fsync=False) as writer:
        writer.add_topic("/table/x/feedback", "micropos_msgs/msg/AxisFeedback", [STREAM])
        for k in range(steps):
            data = serialize_message(AxisFeedback(step=k, position=1e-3 + 1e-7 * k))
            payloads.append(data)
            writer.write("/table/x/feedback", data, T0 + k * period_ns, T0 + k * period_ns)
    return payloads


@requires_ros
@pytest.mark.parametrize("rate", [0.0, 4.0])
def test_play_republishes_every_message_in_order_and_no_faster_than_the_rate(ros, tmp_path, rate):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from micropos_msgs.msg import AxisFeedback

    steps, period_ns = 400, 2_000_000          # 0.8 s recorded
    payloads = _write_bag(tmp_path / "bag", steps, period_ns)
    node = ros.node("listener")
    got: list[tuple[bytes, float]] = []
    node.create_subscription(AxisFeedback, "/table/x/feedback", lambda m: got.append((m, time.monotonic())),
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE), raw=True)
    proc = subprocess.Popen([MICROPOS, "bag", "play", str(tmp_path / "bag"), "--rate", str(rate),
                             "--wait-for-subscribers"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert ros.spin_until(lambda: len(got) >= steps or proc.poll() is not None, 120.0)
        assert ros.spin_until(lambda: len(got) >= steps, 10.0), (len(got), proc.stderr.read())
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0
    # the bag's bytes, in order, none lost (the middleware may pad a message to a multiple of 4 bytes on the wire)
    assert len(got) == steps
    for (data, _), sent in zip(got, payloads, strict=True):
        assert data[:len(sent)] == sent and len(data) - len(sent) < 4 and not any(data[len(sent):])
    if rate > 0:
        span = got[-1][1] - got[0][1]
        assert span >= 0.9 * (steps - 1) * period_ns * 1e-9 / rate


def test_play_refuses_bad_input_with_exit_2(tmp_path):
    _write_bag(tmp_path / "bag", 3, 1_000_000)
    for argv in (["bag", "play", str(tmp_path / "nothing")], ["bag", "play", str(tmp_path / "bag"), "--rate", "-1"],
                 ["bag", "play", str(tmp_path / "bag"), "--rate", "nan"],
                 ["bag", "play", str(tmp_path / "bag"), "--topics", "/no/such/topic"]):
        run = subprocess.run([MICROPOS, *argv], check=False, capture_output=True, text=True, timeout=60)
        assert run.returncode == 2 and "Traceback" not in run.stderr and run.stderr.strip(), (argv, run.stderr)
