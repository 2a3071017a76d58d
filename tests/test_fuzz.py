"""Hostile input, fuzzed with hypothesis, through the whole running graph (real processes).

Each example publishes a handful of random and hostile messages on every input topic of the graph (set-points,
commands, feedback beside the plant's, raw and estimated pick-up samples, controller states: NaN, infinities,
huge and negative values, wrong and repeated step indices, empty strings, stamps in the past and the future) and
sets random parameter values through the nodes' set_parameters services, while the plant runs in lock-step mode.
After each example:

* no node process has exited;
* no controller ever reported a command beyond its saturation (|voltage_applied| <= saturation <= DA range);
* the table never left its travel (/plant/truth positions within the end stops);
* every input an independent oracle calls bad was counted as a rejection on /diagnostics by the node it was
  meant for, and every parameter set the oracle calls bad was refused and changed nothing.

The graph stays up across the examples (a module-scoped fixture); afterwards it must still work: set-points are
reached, the estimator filters, a centring measures a revolution. The number of inputs tried is printed.
"""

from __future__ import annotations

import math
import struct

import pytest
from conftest import requires_ros
from hypothesis import HealthCheck, Phase, example, given, settings
from hypothesis import strategies as st
from test_faults import COMMAND_TIMEOUT_S, RPM, Graph

pytestmark = requires_ros

MAX_EXAMPLES = 40
WORKING = (0.0, 0.005)          # machine.yaml: working_range_m of both axes
STOPS = (-0.0001, 0.0051)       # end_stops_m
MEASUREMENT_MARGIN_M = 1e-3     # a reading this far beyond the stops is physically impossible
PICKUP_RANGE_M = 4e-4
DA_RANGE_V = 2.84
HOME = {"x": 0.0025, "y": 0.0025}
BIG_STEP = 10**6                # a step this far ahead of the plant's is from the future
NODES = ("plant", "deadbeat_x", "deadbeat_y", "pickup_estimator", "centring")

# ------------------------------------------------------------------------------------------ parameter oracle
# (type, lo, hi | choices, read_only) of every parameter the nodes declare, from their config files and sources
_F, _I, _B, _S = "double", "integer", "bool", "string"
_DEADBEAT = {"axis": (_S, ("x", "y"), True), "law": (_S, ("deadbeat", "deadbeat_lp", "classic", "pid", "ptos"), False),
             "saturation_v": (_F, (0.1, 2.84), False), "sample_period_s": (_F, (1e-4, 0.1), True),
             "model_file": (_S, None, True), "friction_compensation": (_B, None, False),
             "watchdog_periods": (_I, (1, 100000), False), "sensor": (_S, ("lvdt", "potentiometer"), True),
             "state_period_steps": (_I, (1, 1000), False), "realtime_priority": (_I, (0, 98), True),
             "use_sim_time": (_B, None, False)}
PARAMETERS = {
    "plant": {"mode": (_S, ("lock-step", "real-time"), True), "plant_file": (_S, None, True),
              "seed": (_I, (0, 2**31 - 1), True), "sensor": (_S, ("lvdt", "potentiometer"), True),
              "machine_kind": (_S, ("rotating-stylus", "rotating-table"), True),
              "command_timeout_s": (_F, (0.001, 60.0), False), "spindle_rpm": (_F, (0.1, 60.0), True),
              "clock_period_steps": (_I, (1, 1000), True), "truth_period_steps": (_I, (1, 1000), True),
              "realtime_priority": (_I, (0, 98), True),
              "initial_x_m": (_F, (-0.0001, 0.0051), True), "initial_y_m": (_F, (-0.0001, 0.0051), True),
              "part_offset_x_m": (_F, (-0.003, 0.003), False), "part_offset_y_m": (_F, (-0.003, 0.003), False),
              "part_orientation_rad": (_F, (-2 * math.pi, 2 * math.pi), False), "use_sim_time": (_B, None, False)},
    "deadbeat_x": _DEADBEAT,
    "deadbeat_y": _DEADBEAT,
    "pickup_estimator": {"preset": (_S, ("realistic", "paper"), False), "model_file": (_S, None, True),
                         "spindle_rpm": (_F, (0.1, 60.0), True), "use_sim_time": (_B, None, False)},
    "centring": {"tolerance_m": (_F, (1e-9, 1e-3), False), "max_cycles": (_I, (1, 100), False),
                 "machine_kind": (_S, ("rotating-stylus", "rotating-table"), False),
                 "not_round_rms_m": (_F, (1e-9, 1e-2), False), "dwell_s": (_F, (0.0, 60.0), False),
                 "estimator_preset": (_S, ("realistic", "paper"), False), "spindle_rpm": (_F, (0.1, 60.0), False),
                 "model_file": (_S, None, True), "use_sim_time": (_B, None, False)},
}
# what the fuzz may change and the end puts back (the graph's configuration for this module)
RESTORE = {"plant": {"part_offset_x_m": 2e-5, "part_offset_y_m": -1e-5, "part_orientation_rad": 0.0,
                     "command_timeout_s": COMMAND_TIMEOUT_S},
           "deadbeat_x": {"law": "deadbeat", "saturation_v": 2.5, "friction_compensation": True,
                          "watchdog_periods": 50, "state_period_steps": 10},
           "deadbeat_y": {"law": "deadbeat", "saturation_v": 2.5, "friction_compensation": True,
                          "watchdog_periods": 50, "state_period_steps": 10},
           "pickup_estimator": {"preset": "realistic"},
           "centring": {"tolerance_m": 1e-7, "max_cycles": 5, "machine_kind": "rotating-stylus",
                        "not_round_rms_m": 20e-6, "dwell_s": 0.2, "estimator_preset": "realistic",
                        "spindle_rpm": RPM}}


def _type_of(value) -> str:
    if isinstance(value, bool):
        return _B
    if isinstance(value, int):
        return _I
    if isinstance(value, float):
        return _F
    return _S


def parameter_must_be_refused(node: str, name: str, value) -> bool:
    """True when setting ``name`` = ``value`` on ``node`` is bad by the declarations alone (else: no claim)."""
    decl = PARAMETERS[node].get(name)
    if decl is None:
        # not declared; rclpy itself answers success for the empty name (and sets nothing): no claim about that
        return name != ""
    kind, bounds, read_only = decl
    if read_only or _type_of(value) != kind:
        return True
    if kind in (_F, _I) and bounds is not None:
        lo, hi = bounds
        if isinstance(value, float) and not math.isfinite(value):
            return True
        slack = 1e-5 * max(abs(lo), abs(hi))          # rclpy takes values "close" to an edge as the edge
        return value < lo - slack or value > hi + slack
    if kind == _S and bounds is not None:
        return value not in bounds
    return False


# ------------------------------------------------------------------------------------------ strategies
SPECIAL = [math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, -1e308, 5e-324, -1.0, 1.0, 2.0**63, -(2.0**63)]


def hostile(lo: float, hi: float):
    """Floats: the special values, anything at all, and values around the field's meaningful range."""
    span = hi - lo
    return st.one_of(st.sampled_from(SPECIAL), st.floats(allow_nan=True, allow_infinity=True),
                     st.floats(min_value=lo - 0.2 * span, max_value=hi + 0.2 * span))


STEP_KINDS = ("past", "zero", "now", "next", "future", "huge")
#: how far the estimator may be behind the plant's step: the pace window (50), the centring's reporting period (10)
#: and a batch of samples (the plant's batch_steps, 10)
ESTIMATOR_LAG_STEPS = 70
steps = st.tuples(st.sampled_from(STEP_KINDS), st.integers(0, 5))
stamps = st.tuples(st.integers(-(2**31), 2**31 - 1), st.integers(0, 2**32 - 1))
texts = st.one_of(st.just(""), st.text(max_size=12), st.sampled_from(["x", "y", "spindle", "deadbeat"]))
axes = st.sampled_from(("x", "y"))

EVENTS = st.one_of(
    st.tuples(st.just("reference"), axes, hostile(*WORKING), stamps, texts),
    st.tuples(st.just("command"), axes, hostile(-3.0, 3.0), steps, stamps),
    st.tuples(st.just("feedback"), axes, hostile(*STOPS), steps, st.booleans(), st.booleans(), st.integers(0, 255)),
    st.tuples(st.just("raw"), hostile(-PICKUP_RANGE_M, PICKUP_RANGE_M), steps, st.booleans(),
              hostile(0.0, 2 * math.pi), st.integers(0, 2**64 - 1)),
    st.tuples(st.just("estimate"), hostile(-PICKUP_RANGE_M, PICKUP_RANGE_M), steps, st.booleans(), st.booleans(),
              hostile(0.0, 2 * math.pi)),
    st.tuples(st.just("state"), axes, hostile(*WORKING), hostile(*STOPS), st.integers(0, 255), st.booleans(), steps,
              texts, hostile(-3.0, 3.0)),
    st.tuples(st.just("parameter"), st.sampled_from(NODES),
              st.one_of(st.sampled_from(sorted({n for p in PARAMETERS.values() for n in p})), st.text(max_size=8)),
              st.one_of(st.booleans(), st.integers(-(2**63), 2**63 - 1), st.integers(-5, 200),
                        hostile(-10.0, 100.0), texts, st.sampled_from(["deadbeat", "pid", "classic", "ptos",
                                                                       "paper", "realistic", "rotating-table"])))
    # use_sim_time only with values of the wrong type: switching a node's time base is a reconfiguration
    .filter(lambda ev: not (ev[2] == "use_sim_time" and isinstance(ev[3], bool))),
    st.tuples(st.just("centre_goal"), hostile(0.0, 1e-3), st.integers(0, 2**32 - 1)),
)
EXAMPLES = st.lists(EVENTS, min_size=1, max_size=8)

# hand-picked examples tried on every run: everything non-finite, step indices far in the future and far behind
_NAN, _INF = math.nan, math.inf
ALWAYS = [
    [("reference", "x", _NAN, (0, 0), ""), ("reference", "y", -_INF, (-1, 0), ""),
     ("reference", "x", 0.0051, (0, 0), "x"),
     ("command", "x", _NAN, ("now", 0), (0, 0)), ("command", "y", 1e308, ("huge", 0), (0, 0)),
     ("feedback", "x", _NAN, ("next", 1), False, False, 1), ("feedback", "y", 0.002, ("past", 3), True, True, 9),
     ("raw", _INF, ("next", 2), False, 1.0, 0), ("estimate", _NAN, ("next", 1), True, False, _NAN),
     ("state", "x", _INF, _NAN, 7, True, ("now", 0), "", 1e308)],
    [("feedback", "x", 0.002, ("huge", 0), False, False, 1), ("feedback", "y", 0.003, ("future", 0), False, True, 1),
     ("raw", 1e-5, ("huge", 0), False, 0.5, 2**64 - 1), ("estimate", 1e-5, ("huge", 0), True, False, 0.5),
     ("state", "y", 0.0025, 0.0025, 3, False, ("huge", 0), "deadbeat", 0.0),
     ("parameter", "deadbeat_x", "saturation_v", 9.0), ("parameter", "plant", "seed", 3),
     ("parameter", "centring", "machine_kind", "flat-earth"), ("parameter", "pickup_estimator", "preset", 1.5)],
]


# ------------------------------------------------------------------------------------------ the fuzzer
class Fuzzer:
    """Publishes the events of an example into the running graph and checks the properties afterwards."""

    def __init__(self, g: Graph):
        from rcl_interfaces.srv import GetParameters, SetParameters

        from micropos_common import qos, topics
        from micropos_msgs.msg import (
            AxisCommand,
            AxisFeedback,
            AxisReference,
            ControllerState,
            PickupEstimate,
            PickupEstimateBatch,
            PickupSample,
            PickupSampleBatch,
        )

        self.g, self.w, node = g, g.watch, g.node
        self.msg = {"reference": AxisReference, "command": AxisCommand, "feedback": AxisFeedback,
                    "raw": PickupSample, "estimate": PickupEstimate, "state": ControllerState}
        self.pubs = {}
        for a in topics.AXES:
            self.pubs["reference", a] = node.create_publisher(AxisReference, topics.reference_topic(a),
                                                              qos.LATCHED_QOS)
            self.pubs["command", a] = node.create_publisher(AxisCommand, topics.command_topic(a), qos.STREAM_QOS)
            self.pubs["feedback", a] = node.create_publisher(AxisFeedback, topics.feedback_topic(a), qos.STREAM_QOS)
            self.pubs["state", a] = node.create_publisher(ControllerState, topics.controller_state_topic(a),
                                                          qos.STREAM_QOS)
        self.batch = {"raw": lambda m: PickupSampleBatch(step=m.step, samples=[m]),      # a batch of one
                      "estimate": lambda m: PickupEstimateBatch(step=m.step, estimates=[m])}
        self.pubs["raw"] = node.create_publisher(PickupSampleBatch, topics.PICKUP_RAW, qos.STREAM_QOS)
        self.pubs["estimate"] = node.create_publisher(PickupEstimateBatch, topics.PICKUP_ESTIMATE, qos.STREAM_QOS)
        self.set_clients = {n: node.create_client(SetParameters, f"/{n}/set_parameters") for n in NODES}
        self.get_clients = {n: node.create_client(GetParameters, f"/{n}/get_parameters") for n in NODES}
        from rclpy.action import ActionClient
        from std_srvs.srv import Trigger

        from micropos_msgs.action import Centre

        self.start_client = node.create_client(Trigger, topics.CENTRE_SERVICE)
        self.Centre = Centre
        self.centre = ActionClient(node, Centre, topics.CENTRE_ACTION)
        self.goals: list[tuple[object, object]] = []   # (accepted goal handle, its result future)
        self.injected_states: set[tuple] = set()
        self.injected_estimates: set[tuple] = set()
        self.injected_raw_steps: set[int] = set()
        self.checked_truth = 0
        self.checked_states = {a: 0 for a in topics.AXES}
        self.inputs = 0
        self.resent = 0
        self.sent = None
        self.examples = 0
        self.refused_parameters = 0

    # -- helpers --------------------------------------------------------------------------------------------
    def wait_matched(self) -> None:
        def matched() -> bool:
            return (all(p.get_subscription_count() > 0 for p in self.pubs.values())
                    and all(c.service_is_ready() for c in (*self.set_clients.values(), *self.get_clients.values(),
                                                           self.start_client))
                    and self.centre.server_is_ready())

        self.g.spin_until(matched, 60.0, "every input topic and parameter service of the graph")

    def now_step(self) -> int:
        return max(self.w.step, self.w.clock_step)

    def step_of(self, kind_offset) -> int:
        kind, d = kind_offset
        k = self.now_step()
        return {"past": max(0, k // 2 - d), "zero": 0, "now": k, "next": k + 1 + d, "future": k + BIG_STEP + d,
                "huge": 2**64 - 1 - d}[kind]

    def stale(self, kind_offset, sent_step: int, lag: int = 0) -> bool:
        """True when a message for ``sent_step`` (kind past or zero) is surely older than what its receiver has
        taken in: the plant and the controllers are in the lock-step handshake (they have taken step now - 1), the
        estimator may be up to ``lag`` steps behind (the pace window and the centring's reporting period). A past
        step that is not surely stale (a graph that has hardly started) may be taken as new: nothing is required."""
        return kind_offset[0] in ("past", "zero") and sent_step < self.now_step() - lag

    def counts(self) -> dict[str, int]:
        return {name: entry[2] for name, entry in self.w.diag.items()}

    @staticmethod
    def _header(msg, stamp, frame_id: str) -> None:
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
        msg.header.frame_id = frame_id

    def call(self, future, what: str):
        self.g.spin_until(future.done, 20.0, what)
        return future.result()

    def get_parameter(self, node: str, name: str):
        from rcl_interfaces.srv import GetParameters

        res = self.call(self.get_clients[node].call_async(GetParameters.Request(names=[name])),
                        f"{node} get_parameters")
        return res.values[0] if res.values else None

    def set_parameter(self, node: str, name: str, value):
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        msg = Parameter(name, value=value).to_parameter_msg()
        res = self.call(self.set_clients[node].call_async(SetParameters.Request(parameters=[msg])),
                        f"{node} set_parameters({name})")
        return res.results[0]

    # -- one example ----------------------------------------------------------------------------------------
    def run(self, events) -> None:
        self.examples += 1
        before = self.counts()
        start_step = self.now_step()
        need: dict[tuple[str, ...], int] = {}   # diagnostic names (alternatives) -> rejections they must count
        resend: dict[tuple[str, ...], list] = {}  # names -> (publisher, message) that may be sent once more
        restarted = False                        # a centring run began: it forgets the last estimate's step
        # set-points are "the last one counts" (a depth-1 queue): only the last of an example is surely processed
        last_reference = {ev[1]: i for i, ev in enumerate(events) if ev[0] == "reference"}
        for i, ev in enumerate(events):
            self.inputs += 1
            kind = ev[0]
            if kind == "parameter":
                self.parameter(*ev[1:])
                continue
            if kind == "centre_goal":
                goals = len(self.goals)
                requirements = self.centre_goal(*ev[1:])
                restarted = restarted or len(self.goals) > goals
            else:
                self.sent = None
                requirements = self.publish(ev, restarted)
                if ev[0] == "reference" and last_reference[ev[1]] != i:
                    requirements = []
                if self.sent is not None:
                    for names in requirements:
                        resend.setdefault(names, []).append(self.sent)
            for names in requirements:
                need[names] = need.get(names, 0) + 1
        self.g.spin(0.2)
        self.check_invariants(start_step)
        self.check_expected(before, need, resend)

    def running_goal(self) -> bool:
        return any(not result.done() for _handle, result in self.goals)

    def centre_goal(self, tolerance: float, max_cycles: int) -> list[tuple[str, ...]]:
        idle = not self.running_goal()
        goal = self.Centre.Goal(tolerance=tolerance, max_cycles=max_cycles)
        handle = self.call(self.centre.send_goal_async(goal), "the centring action's goal response")
        bad = tolerance > 1e-3          # 0 / negative / NaN mean "the node's parameter"; above 1 mm is refused
        if handle.accepted:
            assert not (idle and bad), f"a centring goal with tolerance {tolerance} m was accepted"
            self.goals.append((handle, handle.get_result_async()))
        return [("centring: centring goal rejected",)] if idle and bad else []

    def cancel_goals(self) -> None:
        for handle, result in self.goals:
            if not result.done():
                self.call(handle.cancel_goal_async(), "the centring action's cancel response")
                self.g.spin_until(result.done, 60.0, "the cancelled centring to end")

    def publish(self, ev, restarted: bool = False) -> list[tuple[str, ...]]:
        """Publish one message; return the rejections it must cause: for each, the diagnostic names (alternatives)
        one of which the receiving node must count it under."""
        kind = ev[0]
        if kind == "reference":
            _, axis, value, stamp, frame = ev
            msg = self.msg["reference"](position=value)
            self._header(msg, stamp, frame)
            self.pubs["reference", axis].publish(msg)
            bad = not (math.isfinite(value) and WORKING[0] <= value <= WORKING[1])
            return [(f"deadbeat_{axis}: set-point rejected",)] if bad else []
        if kind == "command":
            _, axis, volts, step, stamp = ev
            k = self.step_of(step)
            msg = self.msg["command"](step=k, voltage=volts)
            self._header(msg, stamp, axis)
            self.pubs["command", axis].publish(msg)
            need = []
            if not math.isfinite(volts):
                need.append(("plant: non-finite command",))
            if step[0] in ("future", "huge") or self.stale(step, k):
                need.append(("plant: command dropped",))
            return need
        if kind == "feedback":
            _, axis, position, step, upper, lower, sensor = ev
            k = self.step_of(step)
            msg = self.msg["feedback"](step=k, position=position, at_upper_stop=upper,
                                       at_lower_stop=lower, sensor=sensor)
            self._header(msg, (0, 0), axis)
            self.pubs["feedback", axis].publish(msg)
            lo, hi = STOPS[0] - MEASUREMENT_MARGIN_M, STOPS[1] + MEASUREMENT_MARGIN_M
            bad = (not (math.isfinite(position) and lo <= position <= hi)
                   or step[0] in ("future", "huge") or self.stale(step, k))
            return [(f"deadbeat_{axis}: feedback ignored", f"deadbeat_{axis}: feedback rejected")] if bad else []
        if kind == "raw":
            _, deflection, step, over, angle, revolution = ev
            msg = self.msg["raw"](step=self.step_of(step), deflection=deflection, over_range=over,
                                  spindle_angle=angle, revolution=revolution)
            self.injected_raw_steps.add(msg.step)
            self.sent = (self.pubs["raw"], self.batch["raw"](msg))
            self.pubs["raw"].publish(self.sent[1])
            bad = (over or not math.isfinite(deflection) or abs(deflection) > PICKUP_RANGE_M * (1 + 1e-6)
                   or step[0] in ("future", "huge") or self.stale(step, msg.step, ESTIMATOR_LAG_STEPS))
            return [("pickup_estimator: sample skipped", "pickup_estimator: sample rejected")] if bad else []
        if kind == "estimate":
            _, deflection, step, valid, over, angle = ev
            msg = self.msg["estimate"](step=self.step_of(step), deflection=deflection, valid=valid, over_range=over,
                                       spindle_angle=angle)
            self.injected_estimates.add(_fingerprint_estimate(msg))
            self.sent = (self.pubs["estimate"], self.batch["estimate"](msg))
            self.pubs["estimate"].publish(self.sent[1])
            bad = (not math.isfinite(angle) or (valid and not math.isfinite(deflection))
                   or step[0] in ("future", "huge") or (step[0] in ("past", "zero") and not restarted))
            return [("centring: estimate rejected",)] if bad else []
        if kind == "state":
            _, axis, reference, position, mode, fault, step, text, volts = ev
            msg = self.msg["state"](step=self.step_of(step), reference=reference, estimated_position=position,
                                    measured_position=position, mode=mode, fault=fault, law=text, message=text,
                                    voltage_applied=volts, saturation=2.5)
            self._header(msg, (0, 0), text)
            self.injected_states.add(_fingerprint(msg))
            self.pubs["state", axis].publish(msg)
            self.sent = (self.pubs["state", axis], msg)
            bad = (math.isinf(reference) or not math.isfinite(position) or mode > 5
                   or step[0] in ("future", "huge"))
            return [("centring: controller state rejected",)] if bad else []
        raise AssertionError(kind)

    def parameter(self, node: str, name: str, value) -> None:
        refuse = parameter_must_be_refused(node, name, value)
        old = self.get_parameter(node, name) if refuse and name in PARAMETERS[node] else None
        result = self.set_parameter(node, name, value)
        if refuse:
            self.refused_parameters += 1
            assert not result.successful, f"{node}: {name} = {value!r} was accepted"
            assert result.reason, f"{node}: {name} = {value!r} refused without a reason"
            if old is not None:
                assert self.get_parameter(node, name) == old, f"{node}: refused {name} = {value!r} changed it"

    # -- checks ---------------------------------------------------------------------------------------------
    def check_expected(self, before: dict[str, int], need: dict[tuple[str, ...], int], resend: dict) -> None:
        def missing() -> dict:
            now = self.counts()
            return {names: count for names, count in need.items()
                    if sum(now.get(n, 0) - before.get(n, 0) for n in names) < count}

        if not self.g.session.spin_until(lambda: not missing(), 20.0):
            # The estimator and the centring are outside the lock-step loop: the plant does not wait for them, and
            # on a loaded machine one that falls more than its queue (1 s of samples) behind loses the oldest
            # messages, ours among them. Those are sent once more; a rejection that is never reported still fails.
            for names in missing():
                for pub, msg in resend.get(names, ()):
                    self.resent += 1
                    pub.publish(msg)
            self.g.session.spin_until(lambda: not missing(), 20.0)
        assert not missing(), f"rejections not counted on /diagnostics: {missing()} (counts before {before})"

    def check_invariants(self, start_step: int) -> None:
        self.g.runner.check_alive()
        # the estimator still filters the plant's samples (valid or not: the fuzz may move the part out of range)
        def filtering() -> bool:
            return any(m.step > start_step and m.step not in self.injected_raw_steps
                       and _fingerprint_estimate(m) not in self.injected_estimates for m in self.w.estimates[-200:])

        self.g.spin_until(filtering, 30.0, "an estimate of a new plant sample (the estimator is still filtering)")
        truth = sorted(self.w.truth)
        for k in truth[self.checked_truth:]:
            t = self.w.truth[k]
            for axis, pos in (("x", t.x_position), ("y", t.y_position)):
                assert STOPS[0] <= pos <= STOPS[1], f"step {k}: table {axis} at {pos} m, outside its travel"
        self.checked_truth = len(truth)
        for a, states in self.w.states.items():
            for st_ in states[self.checked_states[a]:]:
                if _fingerprint(st_) in self.injected_states:
                    continue                       # one of ours, hostile on purpose
                assert st_.saturation <= DA_RANGE_V and abs(st_.voltage_applied) <= st_.saturation, \
                    (a, st_.step, st_.voltage_applied, st_.saturation)
            self.checked_states[a] = len(states)


def _fingerprint(msg) -> tuple:
    """What tells a controller state the test injected from a real one (numbers only: a string with a NUL in it
    comes back cut short)."""
    return (msg.step, msg.mode, *(struct.pack("<d", v) for v in (msg.voltage_applied, msg.reference,
                                                                 msg.estimated_position)))


def _fingerprint_estimate(msg) -> tuple:
    return (msg.step, struct.pack("<d", msg.deflection), struct.pack("<d", msg.spindle_angle), msg.valid)


# ------------------------------------------------------------------------------------------ the test
@pytest.fixture(scope="module")
def fuzz_graph(tmp_path_factory):
    overrides = {
        "plant": {"command_timeout_s": COMMAND_TIMEOUT_S, "spindle_rpm": RPM, "part_offset_x_m": 2e-5,
                  "part_offset_y_m": -1e-5, "seed": 7},
        "pickup_estimator": {"spindle_rpm": RPM},
        "centring": {"spindle_rpm": RPM},
    }
    streams = ("truth", "states", "diag", "status", "estimates")   # the raw samples are not needed
    with Graph(tmp_path_factory.mktemp("fuzz"), NODES, overrides, streams=streams) as g:
        fz = Fuzzer(g)
        fz.wait_matched()
        fz.home = g.references(HOME["x"], HOME["y"])
        g.start_plant(0)
        g.spin_until(lambda: fz.now_step() > 200, 60.0, "the plant to run")
        yield fz


def test_hostile_input_on_every_topic_and_parameter_keeps_the_graph_safe_and_reported(fuzz_graph):
    fz = fuzz_graph

    @settings(max_examples=MAX_EXAMPLES, deadline=None, database=None,
              phases=(Phase.explicit, Phase.generate), suppress_health_check=list(HealthCheck))
    @given(EXAMPLES)
    @example(ALWAYS[0])
    @example(ALWAYS[1])
    def one(events):
        fz.run(events)

    one()
    print(f"\nfuzz: {fz.examples} examples, {fz.inputs} inputs ({fz.refused_parameters} parameter sets that had "
          f"to be refused, {fz.resent} messages sent twice), {len(fz.w.truth)} plant steps")
    check_the_graph_still_works(fz)


def check_the_graph_still_works(fz: Fuzzer) -> None:
    """Liveness after the fuzz: defaults back, then set-points reached, estimates valid, a centring measures."""
    from std_srvs.srv import Trigger

    g, w = fz.g, fz.w
    fz.cancel_goals()
    for node, values in RESTORE.items():
        for name, value in values.items():
            result = fz.set_parameter(node, name, value)
            assert result.successful, (node, name, result.reason)
    targets = {"x": 0.002, "y": 0.003}
    for a, value in targets.items():
        msg = fz.msg["reference"](position=value)
        msg.header.frame_id = a
        fz.home[a].publish(msg)
        fz.pubs["reference", a].publish(msg)   # the fuzzer's own latched set-point must not be a stale one

    def reached() -> bool:
        t = w.last_truth
        return (abs(t.x_position - targets["x"]) < 1e-6 and abs(t.y_position - targets["y"]) < 1e-6
                and t.x_stuck and t.y_stuck)

    g.spin_until(reached, 120.0, "both tables to reach new set-points after the fuzz")
    k = fz.now_step()
    g.spin_until(lambda: any(m.valid and m.step > k for m in w.estimates[-50:]), 60.0,
                 "valid pick-up estimates after the fuzz")
    seen = len(w.status)
    started = fz.call(fz.start_client.call_async(Trigger.Request()), "the centring start service")
    assert started.success, started.message
    g.spin_until(lambda: any(s.message.startswith("cycle 1: eccentricity") for s in w.status[seen:]), 120.0,
                 "a centring to measure a revolution after the fuzz")
    g.runner.check_alive()
