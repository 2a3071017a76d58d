"""The recorder's bookkeeping (micropos_bag.recording): topic choice, QoS choice, CDR stamps, sim time, losses.

Oracles: rmw's own QoS compatibility check (rclpy.qos.qos_check_compatible), rclpy's CDR serializer and a
hand-packed big-endian buffer for the stamps, and a brute-force replay of publishers for the loss account.
"""

from __future__ import annotations

import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from micropos_bag.recording import (
    HIDDEN_BY_DEFAULT,
    SIM_STAMP_LEAD_NS,
    LossCounter,
    RecorderConfigError,
    SimTime,
    cdr_time_ns,
    check_topic_names,
    is_wanted,
    mcap_sequence,
    subscription_qos,
    summarize_counts,
)


def test_topic_list_is_checked_and_deduplicated():
    assert check_topic_names(None) == ()
    assert check_topic_names([]) == ()
    assert check_topic_names(["/a", "/b/c", "/a"]) == ("/a", "/b/c")


@pytest.mark.parametrize("bad", ["table/x", "/", "/a/", "/a//b", "/a b", "~/a", "/{ns}/a", ""])
def test_malformed_topic_names_are_refused_by_name(bad):
    with pytest.raises(RecorderConfigError, match="topics"):
        check_topic_names(["/ok", bad])


def test_all_topics_leaves_out_hidden_and_infrastructure_topics():
    assert set(HIDDEN_BY_DEFAULT) == {"/rosout", "/parameter_events"}
    for name in ("/table/x/command", "/clock", "/a_b/c_"):
        assert is_wanted(name)
    for name in ("/rosout", "/parameter_events", "/centring/centre/_action/status", "/_hidden", "/a/_b/c"):
        assert not is_wanted(name)


def test_a_list_records_exactly_what_it_names_hidden_ones_too():
    requested = ("/rosout", "/_hidden", "/table/x/command")
    for name in requested:
        assert is_wanted(name, requested)
    for name in ("/table/y/command", "/clock", "/parameter_events"):
        assert not is_wanted(name, requested)


_POLICIES = st.fixed_dictionaries({
    "reliability": st.sampled_from(["reliable", "best_effort"]),
    "durability": st.sampled_from(["volatile", "transient_local"]),
    "depth": st.integers(1, 5000)})


@settings(max_examples=60, deadline=None)
@given(offered=st.lists(_POLICIES, min_size=1, max_size=4), depth=st.integers(1, 2000))
def test_subscription_qos_matches_every_publisher_and_is_the_strongest_that_does(offered, depth):
    from rclpy.qos import DurabilityPolicy, QoSCompatibility, QoSProfile, ReliabilityPolicy, qos_check_compatible

    def profile(p):
        return QoSProfile(depth=p["depth"], reliability=ReliabilityPolicy[p["reliability"].upper()],
                          durability=DurabilityPolicy[p["durability"].upper()])

    chosen = subscription_qos(offered, depth)
    sub = profile(chosen)
    for p in offered:  # rmw's own check: no publisher is left unmatched
        assert qos_check_compatible(profile(p), sub)[0] != QoSCompatibility.ERROR
    # and no stronger choice would still match all of them
    for stronger in ({**chosen, "reliability": "reliable"}, {**chosen, "durability": "transient_local"}):
        if stronger != chosen:
            assert any(qos_check_compatible(profile(p), profile(stronger))[0] == QoSCompatibility.ERROR
                       for p in offered)
    assert chosen["depth"] >= depth and all(chosen["depth"] >= p["depth"] for p in offered)


def test_subscription_depth_must_be_positive():
    with pytest.raises(RecorderConfigError, match="depth"):
        subscription_qos([], 0)


@settings(max_examples=40, deadline=None)
@given(sec=st.integers(0, 2**31 - 1), nsec=st.integers(0, 999_999_999))
def test_stamp_at_offset_4_is_what_rclpy_serialized(sec, nsec):
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Header

    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = sec, nsec
    header = Header(frame_id="table")
    header.stamp.sec, header.stamp.nanosec = sec, nsec
    for msg in (clock, header):
        assert cdr_time_ns(serialize_message(msg)) == sec * 10**9 + nsec


def test_stamp_of_big_endian_and_bad_buffers():
    big = b"\x00\x00\x00\x00" + struct.pack(">iI", 12, 345)
    assert cdr_time_ns(big) == 12 * 10**9 + 345
    assert cdr_time_ns(b"\x00\x01\x00\x00" + struct.pack("<iI", 1, 2)[:7]) is None  # short
    assert cdr_time_ns(b"\x00\x01\x00\x00" + struct.pack("<iI", -1, 2)) is None  # negative second
    assert cdr_time_ns(b"\x00\x01\x00\x00" + struct.pack("<iI", 1, 10**9)) is None  # nanosec out of range
    assert cdr_time_ns(b"\x00\x07\x00\x00" + struct.pack("<iI", 1, 2)) is None  # unknown encapsulation


def _le(t_ns: int) -> bytes:
    return b"\x00\x01\x00\x00" + struct.pack("<iI", *divmod(t_ns, 10**9)) + b"\x00" * 8


def test_sim_time_follows_clock_and_trusts_only_simulated_stamps():
    sim = SimTime()
    assert sim.of_stamped(_le(5_000_000)) is None and sim.of_other(b"") is None  # no /clock yet
    assert sim.of_clock(_le(7_000_000)) == 7_000_000
    assert sim.of_stamped(_le(8_000_000)) == 8_000_000  # one step ahead of the clock that came later
    assert sim.of_stamped(_le(7_000_000 + SIM_STAMP_LEAD_NS + 1)) == 7_000_000  # too far ahead: not sim time
    assert sim.of_stamped(_le(1_700_000_000 * 10**9)) == 7_000_000  # a wall-clock stamp
    assert sim.of_other(b"\x00\x01\x00\x00") == 7_000_000
    assert sim.of_clock(b"\x00\x01") == 7_000_000  # a malformed /clock keeps the last one


@settings(max_examples=80, deadline=None)
@given(data=st.data(), n_publishers=st.integers(1, 4))
def test_loss_account_equals_a_brute_force_replay(data, n_publishers):
    published = {p: data.draw(st.integers(1, 40), label=f"published by {p}") for p in range(n_publishers)}
    delivered = {p: sorted(data.draw(st.sets(st.integers(1, n), max_size=n), label=f"delivered of {p}"))
                 for p, n in published.items()}
    # interleave the publishers' deliveries in a random order, each publisher's in its own order
    queues = {p: list(seqs) for p, seqs in delivered.items() if seqs}
    order = []
    while queues:
        p = data.draw(st.sampled_from(sorted(queues)))
        order.append((p, queues[p].pop(0)))
        if not queues[p]:
            del queues[p]
    counter = LossCounter()
    reported = sum(counter.observe("/t", ("gid", p), seq) for p, seq in order)
    expected_lost = sum(s[-1] - s[0] + 1 - len(s) for s in delivered.values() if s)
    expected_before = sum(s[0] - 1 for s in delivered.values() if s)
    assert counter.total == reported == expected_lost
    assert counter.before_first.get("/t", 0) == expected_before


def test_a_restarted_publisher_starts_a_new_baseline():
    counter = LossCounter()
    for seq in (1, 2, 3, 1, 2, 4):
        counter.observe("/t", "gid", seq)
    assert counter.lost == {"/t": 1}
    counter.forget("gid")
    assert counter.observe("/t", "gid", 9) == 0 and counter.total == 1


def test_small_helpers():
    assert mcap_sequence(None) is None
    assert mcap_sequence(2**32 + 5) == 5
    assert summarize_counts({"/b": 2, "/a": 1, "/c": 0}) == "/a=1,/b=2"
