"""Faults the graph survives, each through real node processes (plant, controllers, estimator, centring).

* a controller killed mid-move: the plant's missing-command policy holds its axis at 0 V, the table coasts to
  rest inside its travel, and the move completes once the controller is started again;
* lost feedback: the controller commands 0 V and reports a stale-feedback fault, and resumes when it returns;
* pick-up over range: reported, and the centring takes its coarse step, then centres;
* the estimator killed during a centring: the centring pauses with a status and goes on when it is back;
* an end stop: the plant reports it (feedback and truth), the controller refuses to push into it.

(The recorder killed with SIGKILL is tests/test_recorder.py's.) Graphs run in lock-step mode with a fast
spindle (60 rpm) and a short command timeout (0.3 s) to keep the wall time short.
"""

from __future__ import annotations

import math
import os
import re
import signal
from dataclasses import replace

import pytest
from conftest import requires_ros

pytestmark = requires_ros

RPM = 60.0
COMMAND_TIMEOUT_S = 0.3
WALL_S = 120.0          # generous: the machine is shared and loaded


# ------------------------------------------------------------------------------------------ test-side helpers
STREAMS = ("truth", "states", "diag", "status", "raw", "estimates")
TABLE_STREAMS = ("truth", "states", "diag")


class Watch:
    """The test's view of a running graph: truth, controller states, diagnostics, centring status, pick-up.

    ``streams`` limits what it subscribes to: on a loaded machine a test process that takes in every 1 kHz stream
    falls behind, and its deep queues then drop the oldest samples. It also reports on /plant/progress how far it
    has got in the 1 kHz streams it takes, so that a paced plant (a graph with a centring node) waits for it.
    """

    def __init__(self, node, streams=STREAMS):
        from diagnostic_msgs.msg import DiagnosticArray
        from rosgraph_msgs.msg import Clock as ClockMsg

        from micropos_common import qos, topics
        from micropos_common.batches import per_item
        from micropos_common.progress import ProgressReporter
        from micropos_msgs.msg import (
            CentringStatus,
            ControllerState,
            PickupEstimateBatch,
            PickupSampleBatch,
            PlantTruthBatch,
        )

        self.node = node
        self._reporter = ProgressReporter(node, consumer="fault_test_watch")
        self._newest = {n: -1 for n in ("truth", "raw", "estimates") if n in streams}
        self.truth: dict[int, object] = {}
        self.last_truth = None
        self.states: dict[str, list] = {a: [] for a in topics.AXES}
        self.diag: dict[str, tuple[bytes, str, int]] = {}
        self.diag_history: list[tuple[str, bytes, str]] = []
        self.status: list = []
        self.raw: dict[int, object] = {}
        self.estimates: list = []
        subscribe = {
            "truth": (PlantTruthBatch, topics.PLANT_TRUTH,
                      per_item(self._taken("truth", self._on_truth), self._reporter.flush), qos.STREAM_QOS),
            "diag": (DiagnosticArray, topics.DIAGNOSTICS, self._on_diag, qos.DIAGNOSTICS_QOS),
            "status": (CentringStatus, topics.CENTRING_STATUS, self.status.append, qos.STATUS_QOS),
            "raw": (PickupSampleBatch, topics.PICKUP_RAW,
                    per_item(self._taken("raw", lambda m: self.raw.__setitem__(m.step, m)), self._reporter.flush),
                    qos.STREAM_QOS),
            "estimates": (PickupEstimateBatch, topics.PICKUP_ESTIMATE,
                          per_item(self._taken("estimates", self.estimates.append), self._reporter.flush),
                          qos.STREAM_QOS),
        }
        for name in streams:
            if name == "states":
                for a in topics.AXES:
                    node.create_subscription(ControllerState, topics.controller_state_topic(a), self.states[a].append,
                                             qos.STREAM_QOS)
            else:
                node.create_subscription(*subscribe[name])
        # the plant's step now (the /clock queue is short, so this does not lag behind like the streams may)
        self.clock_step = -1
        node.create_subscription(ClockMsg, topics.CLOCK, self._on_clock, qos.CLOCK_QOS)

    def _taken(self, stream: str, callback):
        def take(msg) -> None:
            callback(msg)
            self._newest[stream] = max(self._newest[stream], msg.step)
            newest = min(self._newest.values())
            if newest >= 0:
                self._reporter.taken(newest)
        return take

    def _on_clock(self, msg) -> None:
        self.clock_step = max(self.clock_step, round((msg.clock.sec * 1_000_000_000 + msg.clock.nanosec) / 1e6))

    def _on_truth(self, msg) -> None:
        self.truth[msg.step] = msg
        if self.last_truth is None or msg.step > self.last_truth.step:
            self.last_truth = msg

    def _on_diag(self, arr) -> None:
        for st in arr.status:
            count = next((int(kv.value) for kv in st.values if kv.key == "count"), 0)
            self.diag[st.name] = (st.level, st.message, count)
            self.diag_history.append((st.name, st.level, st.message))

    @property
    def step(self) -> int:
        return -1 if self.last_truth is None else self.last_truth.step

    def level(self, name: str):
        entry = self.diag.get(name)
        return None if entry is None else entry[0]


class Graph:
    """Node processes of the graph (GraphRunner) plus a test-side rclpy session with a :class:`Watch`."""

    def __init__(self, run_dir, nodes, overrides, edit=None, streams=STREAMS):
        from micropos_bringup.cli.session import GraphSession
        from micropos_bringup.graph import graph
        from micropos_bringup.runner import GraphRunner

        overrides = {k: dict(v) for k, v in overrides.items()}
        for name in nodes:
            if name != "plant":
                overrides.setdefault(name, {}).setdefault("use_sim_time", True)
        specs = graph(tuple(nodes), overrides)
        if edit is not None:
            specs = [edit(s) for s in specs]
        self.runner = GraphRunner(specs, run_dir)
        self.session = GraphSession("fault_test")
        self.killed: set[str] = set()
        self.streams = streams

    def __enter__(self) -> Graph:
        self.runner.start()
        try:
            self.session.__enter__()
            self.watch = Watch(self.session.node, self.streams)
            self.runner.wait_ready(self.session.node, timeout_s=90.0, spin=self.session.spin)
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc) -> None:
        try:
            self.session.__exit__(None, None, None)
        finally:
            self.runner.stop()

    @property
    def node(self):
        return self.session.node

    def spin_until(self, predicate, timeout_s: float = WALL_S, what: str = "") -> None:
        ok = self.session.spin_until(predicate, timeout_s,
                                     poll=lambda: self.runner.check_alive(allow_exit=tuple(self.killed)))
        assert ok, f"timed out after {timeout_s:g} s waiting for {what or predicate}\n{self.describe()}"

    def describe(self) -> str:
        """What the graph was doing: the last truth and controller states, the diagnostics (for a failure)."""
        w = self.watch
        lines = []
        if w.last_truth is not None:
            t = w.last_truth
            lines.append(f"truth step {t.step}: x {t.x_position:.9f} m (stuck {t.x_stuck}), "
                         f"y {t.y_position:.9f} m (stuck {t.y_stuck})")
        for a, states in w.states.items():
            for st in states[-3:]:
                lines.append(f"{a} state step {st.step}: mode {st.mode} ref {st.reference} est "
                             f"{st.estimated_position} V {st.voltage_applied:+.3f} {st.message}")
        lines += [f"diag {k}: {v}" for k, v in w.diag.items()]
        lines += [f"status {s.cycle}/{s.state}: {s.message}" for s in w.status[-5:]]
        return "\n".join(lines)

    def spin(self, seconds: float) -> None:
        self.session.spin(seconds)

    def kill(self, name: str) -> None:
        """SIGKILL one node process (by its own PID) and wait until it is gone."""
        proc = self.runner.procs[name]
        self.killed.add(name)
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait(timeout=10.0) == -signal.SIGKILL

    def restart(self, name: str) -> None:
        self.runner.restart(name)
        self.killed.discard(name)

    def references(self, x_m: float, y_m: float) -> dict:
        """Latched set-points from the test (kept alive: a restarted controller gets them too)."""
        from micropos_common import qos, topics
        from micropos_msgs.msg import AxisReference

        pubs = {a: self.node.create_publisher(AxisReference, topics.reference_topic(a), qos.LATCHED_QOS)
                for a in topics.AXES}
        self.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 30.0,
                        "the controllers to subscribe to the set-points")
        for a, value in (("x", x_m), ("y", y_m)):
            msg = AxisReference(position=value)
            msg.header.frame_id = a
            pubs[a].publish(msg)
        from rclpy.duration import Duration

        for p in pubs.values():
            assert p.wait_for_all_acked(timeout=Duration(seconds=10.0))
        return pubs

    def start_plant(self, steps: int = 0) -> None:
        from micropos_common import topics
        from micropos_msgs.srv import StartRun

        client = self.node.create_client(StartRun, topics.START_RUN_SERVICE)
        self.spin_until(client.service_is_ready, 30.0, "the plant's start service")
        future = client.call_async(StartRun.Request(steps=steps))
        self.spin_until(future.done, 20.0, "the plant's answer to /plant/start")
        assert future.result().accepted, future.result().message


def _assert_saturation_respected(states) -> None:
    for st in states:
        assert abs(st.voltage_applied) <= st.saturation <= 2.84, (st.step, st.voltage_applied, st.saturation)


# ------------------------------------------------------------------------------------------ controller killed
def test_controller_killed_mid_move_table_coasts_to_rest_then_the_restarted_controller_completes_it(tmp_path):
    from micropos_plant.params import load_params

    params = load_params()
    ax = params.axes["x"]
    r = ax.pinion_radius_m
    start_m, target_m, kill_step = 0.0045, 0.0005, 60
    overrides = {"plant": {"command_timeout_s": COMMAND_TIMEOUT_S, "initial_x_m": start_m, "initial_y_m": 0.0025}}
    with Graph(tmp_path, ("plant", "deadbeat_x", "deadbeat_y"), overrides, streams=TABLE_STREAMS) as g:
        w = g.watch
        _pubs = g.references(target_m, 0.0025)
        # The plant runs exactly kill_step steps and stops there, mid-move: the kill point is deterministic.
        g.start_plant(kill_step)
        g.spin_until(lambda: w.step >= kill_step, WALL_S, "the first leg of the move")
        at_kill = w.truth[kill_step]
        v_kill = at_kill.x_state[1] * r
        assert v_kill < -0.01, f"not mid-move at speed: {v_kill} m/s\n{g.describe()}"  # > 10 mm/s towards the target
        g.kill("deadbeat_x")
        g.start_plant(0)  # on from step kill_step, until stopped; x never answers
        plant_missing = "plant: command missing: x"
        g.spin_until(lambda: w.level(plant_missing) == b"\x02", WALL_S, "the plant's missing-command fault")

        def coasted() -> bool:
            return w.step > kill_step + 300 and all(w.truth[k].x_stuck for k in range(w.step - 100, w.step + 1)
                                                    if k in w.truth)

        g.spin_until(coasted, WALL_S, "the x table to coast to rest")
        rest_step = w.step
        after = [w.truth[k] for k in range(kill_step + 1, rest_step + 1)]
        assert len(after) == rest_step - kill_step, "truth samples were lost"
        # 0 V from the step the dead controller did not answer on (truth k carries the voltage of step k-1)
        assert all(t.x_voltage == 0.0 for t in after)
        speeds = [abs(t.x_state[1] * r) for t in after]
        assert max(speeds) <= abs(v_kill) * (1 + 1e-6)  # only slowing down: no run-away
        assert speeds[-1] == 0.0
        # independent bound: every force on a coasting table opposes its motion, Coulomb friction at least, so it
        # stops within m_eff v^2 / (2 fc) (m_eff: table, pinion and rotor inertia reflected to the rack)
        m_eff = ax.moving_mass_kg + (ax.rotor_inertia_kg_m2 + ax.pinion_inertia_kg_m2) / r ** 2
        travel = at_kill.x_position - after[-1].x_position
        assert 0.0 < travel <= m_eff * v_kill ** 2 / (2 * ax.coulomb_friction_n)
        lo, hi = ax.end_stops_m
        assert all(lo < t.x_position < hi and not t.x_at_stop for t in after)  # no end-stop crash
        assert all(abs(t.y_position - 0.0025) < 1e-6 for t in after)            # y held on

        # the controller comes back: it answers again, the plant takes it back, the move completes
        g.restart("deadbeat_x")
        g.spin_until(lambda: any(name == plant_missing and "axis x answers again" in msg
                                 for name, _level, msg in w.diag_history), WALL_S, "the plant to take x back")

        def completed() -> bool:
            last = w.states["x"][-1] if w.states["x"] else None
            return (last is not None and last.step > rest_step and abs(w.last_truth.x_position - target_m) < 1e-6
                    and w.last_truth.x_stuck)

        g.spin_until(completed, WALL_S, "the restarted controller to complete the move")
        assert any(w.truth[k].x_voltage != 0.0 for k in range(rest_step, w.step) if k in w.truth)
        assert any(name == plant_missing and level == b"\x00" and "axis x answers again" in msg
                   for name, level, msg in w.diag_history)
        _assert_saturation_respected(w.states["x"] + w.states["y"])
        assert all(lo <= t.x_position <= hi for t in w.truth.values())


# ------------------------------------------------------------------------------------------ lost feedback
def test_lost_feedback_gives_zero_volts_and_a_fault_and_the_controller_resumes_when_it_returns(tmp_path):
    from micropos_common import qos, topics
    from micropos_msgs.msg import AxisFeedback
    from micropos_plant.params import load_params

    relay_topic = "/fault_test/x/feedback"

    def through_relay(spec):
        if spec.name != "deadbeat_x":
            return spec
        subs = tuple(relay_topic if t == topics.feedback_topic("x") else t for t in spec.subscribes)
        return replace(spec, remappings=((topics.feedback_topic("x"), relay_topic),), subscribes=subs)

    start_m, target_m, pause_at_m = 0.0025, 0.0015, 0.0022
    overrides = {"plant": {"command_timeout_s": COMMAND_TIMEOUT_S}}
    with Graph(tmp_path, ("plant", "deadbeat_x", "deadbeat_y"), overrides, edit=through_relay,
               streams=TABLE_STREAMS) as g:
        w = g.watch
        relay = {"paused": False, "pause_step": None, "resume_step": None, "dropped": 0}
        pub = g.node.create_publisher(AxisFeedback, relay_topic, qos.STREAM_QOS)

        def forward(msg) -> None:
            if relay["pause_step"] is None and msg.position <= pause_at_m:
                relay["paused"], relay["pause_step"] = True, msg.step
            if relay["paused"]:
                relay["dropped"] += 1
                return
            if relay["pause_step"] is not None and relay["resume_step"] is None:
                relay["resume_step"] = msg.step
            pub.publish(msg)

        g.node.create_subscription(AxisFeedback, topics.feedback_topic("x"), forward, qos.STREAM_QOS)
        g.spin_until(lambda: pub.get_subscription_count() > 0, 30.0, "deadbeat_x on the relay")
        _pubs = g.references(target_m, 0.0025)
        g.start_plant(0)
        g.spin_until(lambda: relay["paused"], WALL_S, "the move to reach the pause point")
        pause_step = relay["pause_step"]
        assert w.truth.get(pause_step) is None or w.truth[pause_step].x_position < start_m
        stale = "deadbeat_x: stale feedback"

        def faulted() -> bool:
            return (w.level(stale) == b"\x02" and w.step >= pause_step + 150
                    and any(s.fault and s.step > pause_step for s in w.states["x"]))

        g.spin_until(faulted, WALL_S, "the stale-feedback fault")
        relay["paused"] = False
        g.spin_until(lambda: relay["resume_step"] is not None, WALL_S, "feedback to flow again")
        resume_step = relay["resume_step"]
        g.spin_until(lambda: w.level(stale) == b"\x00", WALL_S, "the fault to clear")

        def completed() -> bool:
            t = w.last_truth
            return t.step > resume_step + 100 and abs(t.x_position - target_m) < 1e-6 and t.x_stuck

        g.spin_until(completed, WALL_S, "the move to complete after the feedback came back")
        # (the relay runs in this test process: on a loaded machine it may itself be late now and then, and the
        # controller is right to call that stale too; so the fault is waited for to clear again at the end)
        g.spin_until(lambda: w.level(stale) == b"\x00" and not w.states["x"][-1].fault, WALL_S,
                     "the controller to be out of its fault at the end")
        during = [s for s in w.states["x"] if pause_step <= s.step < resume_step]
        assert during, "the controller said nothing while its feedback was lost"
        assert all(s.voltage_applied == 0.0 and s.fault and s.mode == s.MODE_FAULT for s in during)
        # the plant applied 0 V to x from the first unanswered step until the answer to the returned feedback
        applied = [w.truth[k].x_voltage for k in range(pause_step + 1, resume_step + 1) if k in w.truth]
        assert applied and all(v == 0.0 for v in applied)
        # the feedback back is answered by the law again, not by the fault (the first samples may be skipped as
        # stale while the plant runs on without x)
        answer = next(s for s in w.states["x"] if s.step >= resume_step and not s.fault)
        # (within 1000 steps: the plant ran on without x, and the controller first skips the backlog as stale, which
        # under load took 450 steps once)
        assert answer.mode != answer.MODE_FAULT and answer.step < resume_step + 1000
        assert "feedback back" in w.diag[stale][1]
        _assert_saturation_respected(w.states["x"] + w.states["y"])
        lo, hi = load_params().axes["x"].end_stops_m
        assert all(lo < t.x_position < hi for t in w.truth.values())


# ------------------------------------------------------------------------------------------ centring faults
STATE_MEASURING, STATE_MOVING, STATE_CENTRED, STATE_FAILED, STATE_PAUSED, STATE_COARSE = 1, 2, 3, 4, 5, 6
OFFSET_M = (1.2e-3, 0.0)   # three times the pick-up's 0.4 mm range


def _stamp_step(msg) -> int:
    return round((msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec) / 1e-3)


@pytest.fixture(scope="module")
def centring_run(tmp_path_factory):
    """One centring from 1.2 mm off-centre; the estimator is killed after the coarse step, then restarted.

    It dies half a second (simulated) after the coarse step was reported: while the table moves and settles, or
    in the dwell before cycle 2's revolution, or during it (the test process may lag behind the plant on a loaded
    machine, so where exactly is not fixed; the assertions hold for each).
    """
    overrides = {
        "plant": {"part_offset_x_m": OFFSET_M[0], "part_offset_y_m": OFFSET_M[1], "spindle_rpm": RPM, "seed": 4,
                  "command_timeout_s": COMMAND_TIMEOUT_S},
        "pickup_estimator": {"spindle_rpm": RPM},
        "centring": {"spindle_rpm": RPM, "max_cycles": 6},
    }
    nodes = ("plant", "deadbeat_x", "deadbeat_y", "pickup_estimator", "centring")
    out: dict = {}
    streams = ("truth", "diag", "status", "raw", "estimates")
    with Graph(tmp_path_factory.mktemp("centring_faults"), nodes, overrides, streams=streams) as g:
        from std_srvs.srv import Trigger

        from micropos_common import topics

        w = g.watch
        client = g.node.create_client(Trigger, topics.CENTRE_SERVICE)
        g.spin_until(client.service_is_ready, 30.0, "the centring start service")
        g.start_plant(0)
        future = client.call_async(Trigger.Request())
        g.spin_until(future.done, 20.0, "the centring to start")
        assert future.result().success, future.result().message

        def finished() -> bool:
            return any(s.state in (STATE_CENTRED, STATE_FAILED) for s in w.status)

        g.spin_until(lambda: finished() or any(s.state == STATE_COARSE for s in w.status), WALL_S,
                     "the coarse step")
        assert not finished(), [s.message for s in w.status]
        coarse_at = next(_stamp_step(s) for s in w.status if s.state == STATE_COARSE)
        g.spin_until(lambda: w.clock_step >= coarse_at + 500, WALL_S, "half a second after the coarse step")
        seen = len(w.status)
        g.kill("pickup_estimator")
        g.spin_until(lambda: finished() or any(s.state == STATE_PAUSED for s in w.status[seen:]), WALL_S,
                     "a PAUSED status")
        paused_at = w.clock_step
        g.spin_until(lambda: w.clock_step >= paused_at + 300, WALL_S, "more simulated time without the estimator")
        out["status_before_restart"] = list(w.status)
        g.restart("pickup_estimator")
        g.spin_until(finished, 3 * WALL_S, "the centring to finish")
        g.spin(0.5)
        out.update(status=list(w.status), raw=dict(w.raw), estimates=list(w.estimates), diag=dict(w.diag),
                   diag_history=list(w.diag_history), truth=dict(w.truth))
    return out


def test_pickup_over_range_is_reported_and_centring_takes_its_coarse_step_then_centres(centring_run):
    run = centring_run
    status = run["status"]
    coarse = [s for s in status if s.state == STATE_COARSE]
    assert coarse, [s.message for s in status]
    first = coarse[0]
    assert first.message.startswith("cycle 1:") and "over range" in first.message, first.message
    # Over range where the limacon e cos(theta - phi) exceeds the range: the share of one revolution is
    # 1 - (2/pi) asin(range / e). Measured on the raw samples of the last revolution before the table moved, and
    # as the centring node reported it.
    e, rng = math.hypot(*OFFSET_M), 4e-4
    expected = 1.0 - 2.0 / math.pi * math.asin(rng / e)
    truth, raw = run["truth"], run["raw"]
    x0 = truth[min(truth)].x_position
    moved = min(k for k, t in truth.items() if abs(t.x_position - x0) > 1e-6)
    # a whole revolution (1000 samples at 60 rpm) before the move, every sample of it received
    start = next((k for k in range(0, moved - 999) if all(j in raw for j in range(k, k + 1000))), None)
    assert start is not None, f"no complete revolution of raw samples before step {moved}"
    rev = [raw[k] for k in range(start, start + 1000)]
    share = sum(m.over_range for m in rev) / len(rev)
    assert abs(share - expected) < 0.02, (share, expected)
    assert all(abs(m.deflection) <= rng * (1 + 1e-9) for m in rev)  # the readings are clipped at the range
    said = re.search(r"over range on ([0-9.]+) %", first.message)
    assert said and abs(float(said.group(1)) / 100 - expected) < 0.02, first.message
    # the estimator reported the samples it skipped
    assert any(name == "pickup_estimator: sample skipped" and "over range" in msg
               for name, _lvl, msg in run["diag_history"]), run["diag"].keys()
    # the coarse step brought the stylus into range for good, and the centring then centred the part in fine
    # cycles, the truth agreeing
    assert sum(s.state == STATE_COARSE for s in status) == 1, [(_stamp_step(s), s.state, s.message) for s in status]
    cycle_2 = next(_stamp_step(s) for s in status if s.cycle == 2 and "measuring one revolution" in s.message)
    assert max(k for k, m in raw.items() if m.over_range) < cycle_2
    final = status[-1]
    assert final.state == STATE_CENTRED, final.message
    assert final.eccentricity <= 1e-7
    last = truth[max(truth)]
    assert math.hypot(last.part_offset_x, last.part_offset_y) <= 1.5e-7


def test_estimator_killed_during_centring_pauses_it_and_it_goes_on_when_the_estimator_is_back(centring_run):
    run = centring_run
    # the estimator's absence, from the estimates the test received: the longest gap in their steps
    steps = sorted({m.step for m in run["estimates"]})
    gaps = [(b - a, a, b) for a, b in zip(steps, steps[1:], strict=False)]
    length, last_before, first_after = max(gaps)
    assert length >= 800, f"the estimator was away for only {length} steps"
    before = run["status_before_restart"]
    # (on a loaded machine the estimates may also lag behind the controller states for a while before that, and
    # the centring pauses then too: the pause that counts here is the one after the last estimate before the gap)
    paused = [s for s in before if s.state == STATE_PAUSED and _stamp_step(s) > last_before]
    assert paused, [s.message for s in before]
    assert "estimator" in paused[0].message, paused[0].message
    # no estimate for pause_after_s (0.5 s), then PAUSED (the centring's last estimate may be a few steps older
    # than the test's)
    assert _stamp_step(paused[0]) >= last_before + 450
    # paused, not failed, while the estimator was away
    assert not any(s.state in (STATE_CENTRED, STATE_FAILED) for s in before)
    later = run["status"][len(before):]
    back = next((s for s in later if "estimates back" in s.message), None)
    assert back is not None, [s.message for s in later]
    back_step = int(re.search(r"estimates back at step (\d+)", back.message).group(1))
    assert last_before + 500 < back_step <= first_after + 1000
    # a revolution cut by the kill is not used: the paused cycle's result comes a whole revolution after the
    # estimates came back, and the run goes on to centre the part
    result = next((s for s in later if s.state in (STATE_MOVING, STATE_CENTRED)), None)
    assert result is not None, [(_stamp_step(s), s.state, s.message) for s in later]
    assert result.message.startswith(f"cycle {paused[0].cycle}:"), result.message
    assert _stamp_step(result) >= back_step + 990
    assert run["status"][-1].state == STATE_CENTRED, run["status"][-1].message


# ------------------------------------------------------------------------------------------ end stops
def test_plant_reports_a_table_pushed_into_its_end_stop_and_holds_it_there(ros, launch_node):
    from helpers.lockstep import LockStepDriver

    from micropos_common import topics
    from micropos_plant.params import load_params

    lo, hi = load_params().axes["x"].end_stops_m
    launch_node("micropos_plant", "plant_node", "-p", "initial_x_m:=0.005", "-p", "initial_y_m:=0.0002",
                "-p", f"command_timeout_s:={COMMAND_TIMEOUT_S}")

    def voltage(i: int, k: int) -> float:
        # x: pushed up into its stop, then pulled back; y: pushed down into its lower stop
        if i == 0:
            return 2.5 if k < 250 else (-2.5 if k < 300 else 0.0)
        return -2.5 if k < 250 else 0.0

    driver = LockStepDriver(ros, voltage=voltage)
    feedback = {a: {} for a in topics.AXES}
    answer = driver.on_feedback

    def record(i, msg) -> None:   # the feedback the driver answers: every step's, or the plant would not go on
        feedback[topics.AXES[i]][msg.step] = msg
        answer(i, msg)

    driver.on_feedback = record   # (a second subscription could match after the run has started)
    truth = {t.step: t for t in driver.run(400)}
    assert ros.spin_until(lambda: len(feedback["x"]) >= 400, 10.0)
    at_stop = [k for k, t in truth.items() if t.x_at_stop]
    assert at_stop, "x never reached its upper stop"
    assert all(lo <= t.x_position <= hi and lo <= t.y_position <= hi for t in truth.values())
    for k in at_stop:  # resting on the stop: exactly there, still, and said so in the feedback at the same step
        assert truth[k].x_position == pytest.approx(hi, abs=1e-12) and truth[k].x_state[1] == 0.0
        assert feedback["x"][k].at_upper_stop and not feedback["x"][k].at_lower_stop
        assert feedback["x"][k].position == pytest.approx(hi, abs=1e-7)
    assert all(not feedback["x"][k].at_upper_stop for k in feedback["x"] if k in truth and not truth[k].x_at_stop)
    assert max(at_stop) < 300 and not truth[399].x_at_stop and truth[399].x_position < hi - 1e-6  # pulled away
    assert any(t.y_at_stop for t in truth.values())
    assert any(feedback["y"][k].at_lower_stop for k in feedback["y"])
    assert all(t.y_position >= lo for t in truth.values())


def test_controller_never_pushes_into_an_end_stop_and_reports_it(ros, launch_node):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.duration import Duration

    from micropos_common import qos, topics
    from micropos_msgs.msg import AxisCommand, AxisFeedback, AxisReference, ControllerState
    proc = launch_node("micropos_control", "deadbeat_node", "-p", "axis:=x", "-p", "watchdog_periods:=100000")
    node = ros.node("end_stop_test")
    commands: dict[int, float] = {}
    states: dict[int, object] = {}
    diag: dict[str, tuple] = {}
    node.create_subscription(AxisCommand, topics.command_topic("x"), lambda m: commands.__setitem__(m.step, m.voltage),
                             qos.STREAM_QOS)
    node.create_subscription(ControllerState, topics.controller_state_topic("x"),
                             lambda m: states.__setitem__(m.step, m), qos.STREAM_QOS)

    def on_diag(arr):
        for st in arr.status:
            diag[st.name] = (st.level, st.message)

    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diag, qos.DIAGNOSTICS_QOS)
    ref_pub = node.create_publisher(AxisReference, topics.reference_topic("x"), qos.LATCHED_QOS)
    fb_pub = node.create_publisher(AxisFeedback, topics.feedback_topic("x"), qos.STREAM_QOS)
    assert ros.spin_until(lambda: ref_pub.get_subscription_count() > 0 and fb_pub.get_subscription_count() > 0
                          and node.count_publishers(topics.command_topic("x")) > 0, 30.0), proc.output()
    step = 0

    def set_reference(value: float) -> None:
        ref_pub.publish(AxisReference(position=value))
        assert ref_pub.wait_for_all_acked(timeout=Duration(seconds=10.0))
        ros.spin_for(0.3)

    def feed(position: float, upper: bool, lower: bool, n: int = 3) -> list[int]:
        nonlocal step
        sent = []
        for _ in range(n):
            step += 1
            fb = AxisFeedback(step=step, position=position, at_upper_stop=upper, at_lower_stop=lower)
            fb.header.frame_id = "x"
            fb_pub.publish(fb)
            sent.append(step)
            assert ros.spin_until(lambda s=step: s in commands and s in states, 10.0), proc.output()
        return sent

    set_reference(0.005)
    into_upper = feed(0.004, True, False)    # the sensor reads below the set-point, the flag says upper stop
    free_up = feed(0.004, False, False)      # no stop: the same error gives a push up
    away_from_lower = feed(0.004, False, True)
    set_reference(0.001)
    into_lower = feed(0.004, False, True)    # pushing down while resting on the lower stop
    away_from_upper = feed(0.0051, True, False)
    for s in into_upper + into_lower:
        assert commands[s] == 0.0, (s, commands[s])
        assert states[s].fault and states[s].mode == ControllerState.MODE_FAULT and "end stop" in states[s].message
    # the same errors without a stop in the way, or pushing away from the stop, are let through
    for steps, reference, sign in ((free_up, 0.005, 1.0), (away_from_lower, 0.005, 1.0),
                                   (away_from_upper, 0.001, -1.0)):
        for s in steps:
            assert states[s].reference == reference
            assert commands[s] * sign > 0.0, (s, commands[s])
            assert not states[s].fault
    assert [states[s].reference for s in into_upper + into_lower] == [0.005] * 3 + [0.001] * 3
    assert all(abs(v) <= 2.5 for v in commands.values())
    assert ros.spin_until(lambda: diag.get("deadbeat: end stop", (None,))[0] == DiagnosticStatus.ERROR, 5.0), diag
    assert proc.proc.poll() is None  # alive throughout

