"""plant_node: the simulated machine on the ROS graph, and in lock-step mode its master clock.

Publishes ``/clock``, ``/table/{x,y}/feedback``, ``/pickup/raw`` and ``/plant/truth``; subscribes to
``/table/{x,y}/command``; the pick-up samples and the truth go out in batches of ``batch_steps`` steps (default 10;
:mod:`micropos_common.batches`: cut after step k when (k + 1) % batch_steps == 0 and after a run's last step), the
feedback every step. The handshake's feedback and commands go out and come in as CDR bytes
(:mod:`micropos_common.handshake_cdr`); a command that neither it nor rclpy can read is rejected on /diagnostics.
Services ``/plant/start`` (micropos_msgs/StartRun) and
``/plant/set_part_pose`` (micropos_msgs/SetPartPose); faults and rejected inputs on ``/diagnostics``.

A run's first step goes out once every reader the graph shows on the plant's streams has matched the plant's
writers, the plant's command readers have matched every command writer the graph shows, and, in lock-step, every
node that both reads an axis' feedback and writes its commands (a controller, a test's driver; and every node
named in ``controllers``, which the graph sets, as this node's view of the graph may lag) has said
``Progress.READY`` on ``/plant/progress`` (its feedback reader and command writer matched on its own side,
:mod:`micropos_common.progress`). It waits at most ``readers_wait_s`` (default ``READERS_WAIT_S``), then starts
with a warning on /diagnostics. A reader matched late would miss step 0 (a controller that did left the plant
waiting ``command_timeout_s`` for its command, then running on with that axis at 0 V).

Lock-step protocol (``mode: lock-step``, the default): after ``/plant/start`` the plant publishes everything
for step k (/clock t_k first, on every ``clock_period_steps``-th step and on the first: the nodes' clocks need
no finer grain, as every message carries its step and stamp; the pick-up sample and the truth of step k join
their batch, which goes out when step k ends it), waits until both axes' commands carrying step
index k have arrived, integrates [t_k, t_k+1) and publishes step k+1. A command with another step index is
dropped and counted. Missing-command policy: if a step's commands have not all arrived within
``command_timeout_s`` of wall time (changeable at run time), the missing axes get 0 V for that step, the plant
steps on, and the miss is reported on /diagnostics. A missing axis is then *absent*: later steps do not wait
for it and hold its voltage at 0 V, until any command from it arrives again (a restarted controller rejoins at
the step it answers). A dead controller thus lets its table coast to rest instead of stalling the graph or
running away. Results do not depend on machine load: the same seed and the same commands give the same
/plant/truth, bit for bit.

Pacing by its consumers (``pace_window_steps`` N > 0, set by the graph when a centring node runs): the plant
does not publish step k before every consumer it has heard from on ``/plant/progress`` (micropos_msgs/Progress:
the centring node, a job collecting the streams, a test) has reported step k - N or later. They are not in the
handshake, and on a busy machine they used to fall seconds behind (the centring then paused, "no pick-up
estimate"; a job's keep-last queues dropped samples): with the window no consumer falls more than N steps plus
its reporting period and a batch behind, by design (the window must be at least ``batch_steps`` + 10,
:mod:`micropos_common.batches`, Pacing). The consumers named in ``pace_consumers`` (the graph names the estimator
and the centring) are waited for from the first step of a run, as if they had reported the run's first step; any
other consumer from its first report on. Before a run's first step the plant also waits (at most
``READERS_WAIT_S``) until each named consumer has said READY, its inputs matched on its own side: that its own
writers matched a reader does not mean the reader matched them, and the samples a reader misses that way are
lost for good (the estimator missed the first 50 steps of most centrings, which then waited 2 s for a report that
could not come). A consumer still behind after ``command_timeout_s`` of wall time is taken as absent
(on /diagnostics), and the plant runs on without it until it reports again.

Real-time mode (``mode: real-time``): a wall timer steps the plant every sample period with the
newest command of each axis; missed deadlines and the timer's jitter are reported.
"""

from __future__ import annotations

from micropos_common.lifeline import watch_from_start

watch_from_start()  # first: the job's lifeline is watched while the rest of the node imports

import math
import sys
import time
from dataclasses import replace

from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg

from micropos_common import batches, handshake_cdr, qos, topics
from micropos_common.diagnostics import Diagnostics
from micropos_common.lifecycle import StartupError, run
from micropos_common.parameters import ParameterSet
from micropos_msgs.msg import (
    AxisCommand,
    AxisFeedback,
    PickupSample,
    PickupSampleBatch,
    PlantTruth,
    PlantTruthBatch,
    Progress,
)
from micropos_msgs.srv import SetPartPose, StartRun
from micropos_plant.machine import Machine
from micropos_plant.params import ParameterError, load_params

STALL_S = 0.5
"""A gap this long between two runs of the 50 ms command-timeout check means the plant's own process was stalled."""
READERS_WAIT_S = 10.0
"""A run's first step waits at most this long (wall time) until every reader the graph shows on the plant's
streams has matched the plant's writer: DDS matching can lag the graph under load, and a reader matched late
misses step 0 (seen: a test's /plant/truth one row short); and until each consumer named in pace_consumers has
said READY. It is a wait on a condition, over at once on a calm machine; 2 s was too short on a loaded one (a
centring's inputs not READY after 2 s in one CI-like run, which then lost its first samples and stalled)."""
CLOSE_ACK_S = 1.0
"""At the plant's stop, how long it waits for its readers to acknowledge the last partial batch (a condition: over at
once when they have it)."""
POSE_PARAMS = ("part_offset_x_m", "part_offset_y_m", "part_orientation_rad")


def _node_names(text: str) -> tuple[str, ...]:
    """The node names of a comma-separated parameter (blanks dropped)."""
    return tuple(n.strip() for n in text.split(",") if n.strip())


def _stamp(msg, t_ns: int) -> None:
    msg.sec, msg.nanosec = divmod(t_ns, 1_000_000_000)


class PlantNode(Node):
    def __init__(self):
        super().__init__("plant")
        p = ParameterSet(self)
        self.mode = p.choice("mode", "lock-step", ("lock-step", "real-time"),
                             "lock-step: the plant is the clock and waits for every command; real-time: wall timer",
                             read_only=True)
        plant_file = p.string("plant_file", "", "the machine the plant simulates (machine.yaml format); "
                              "empty = micropos_plant/config/machine.yaml", read_only=True)
        seed = p.int("seed", 0, 0, 2**31 - 1, "seed of every random number of the simulation", read_only=True)
        sensor = p.choice("sensor", "lvdt", ("lvdt", "potentiometer"), "axis position sensor", read_only=True)
        machine_kind = p.choice("machine_kind", "rotating-stylus", ("rotating-stylus", "rotating-table"),
                                "roundness machine kind", read_only=True)
        self.command_timeout_s = p.float("command_timeout_s", 2.0, 0.001, 60.0,
                                         "lock-step: wall time to wait for a step's commands before holding 0 V")
        self.clock_period_steps = p.int("clock_period_steps", 10, 1, 1000,
                                        "publish /clock every this many steps (1: every step; every message "
                                        "carries its own step and stamp)", read_only=True)
        self.truth_period_steps = p.int("truth_period_steps", 1, 1, 1000,
                                        "publish /plant/truth every this many steps (1: every step) and on the "
                                        "run's last", read_only=True)
        self.pace_window_steps = p.int(
            "pace_window_steps", 0, 0, 100000, "lock-step: publish step k only once every consumer reporting on "
            "/plant/progress has reported step k - N; 0: wait for none", read_only=True)
        self.batch_steps = p.int("batch_steps", batches.DEFAULT_BATCH_STEPS, 1, batches.MAX_BATCH_STEPS,
                                 "pick-up samples and truth go out in batches of this many steps (1: a message "
                                 "a step); feedback goes out every step", read_only=True)
        try:
            batches.check_batch_steps(self.batch_steps, self.pace_window_steps)
        except ValueError as exc:
            raise StartupError(str(exc)) from exc
        consumers = p.string("pace_consumers", "", "lock-step, with pace_window_steps: the consumers (node names, "
                             "comma-separated) waited for from a run's first step, before their first report",
                             read_only=True)
        self.pace_consumers = _node_names(consumers)
        controllers = p.string("controllers", "", "lock-step: the nodes answering the feedback (node names, "
                               "comma-separated): a run's first step waits for each one's READY, whether this "
                               "node's view of the graph shows it yet or not", read_only=True)
        self.controllers = _node_names(controllers)
        self.readers_wait_s = p.float("readers_wait_s", READERS_WAIT_S, 0.0, 600.0,
                                      "wall time a run's first step waits at most for its readers to match and "
                                      "its controllers to say READY (then it starts, with a warning)")
        p.int("realtime_priority", 0, 0, 98, "SCHED_FIFO priority of every thread of this process (0: normal "
              "scheduling; needs CAP_SYS_NICE or an rtprio limit)", read_only=True)
        rpm = p.float("spindle_rpm", 6.0, 0.1, 60.0, "spindle speed (rpm)", read_only=True)
        x0 = p.float("initial_x_m", 0.0025, -0.0001, 0.0051, "table x position at start (m)", read_only=True)
        y0 = p.float("initial_y_m", 0.0025, -0.0001, 0.0051, "table y position at start (m)", read_only=True)
        ox = p.float("part_offset_x_m", 0.0, -0.003, 0.003, "part-centre offset from the table's centring point, "
                     "x (m)")
        oy = p.float("part_offset_y_m", 0.0, -0.003, 0.003, "part-centre offset, y (m)")
        orient = p.float("part_orientation_rad", 0.0, -2 * math.pi, 2 * math.pi, "part orientation on the table")
        try:
            base = load_params(plant_file or None)
        except ParameterError as exc:
            raise StartupError(str(exc)) from exc
        params = replace(base, sensors=replace(base.sensors, kind=sensor), machine_kind=machine_kind,
                         spindle=replace(base.spindle, speed_rpm=rpm))
        try:
            self.machine = Machine(params, seed, initial_position_m=(x0, y0))
            self.machine.set_part_pose(orient, ox, oy)
            self.machine.reset()  # start at rest on the part as placed (no stylus transient at step 0)
        except ValueError as exc:
            raise StartupError(str(exc)) from exc
        self.period_ns = round(params.sample_period_s * 1e9)
        self.diag = Diagnostics(self, "plant")
        self.add_on_set_parameters_callback(self._on_parameters)
        self.add_post_set_parameters_callback(self._after_parameters)

        self.clock_pub = self.create_publisher(ClockMsg, topics.CLOCK, qos.CLOCK_QOS)
        # the handshake as CDR bytes (micropos_common.handshake_cdr: rclpy's conversion of a message object costs
        # more than the rest of the step); on the wire these are AxisFeedback and AxisCommand as any reader knows them
        self.feedback_pubs = [self.create_publisher(AxisFeedback, topics.feedback_topic(a), qos.STREAM_WRITER_QOS)
                              for a in topics.AXES]
        self.feedback_writers = [handshake_cdr.FeedbackWriter(a) for a in topics.AXES]
        self.raw_pub = self.create_publisher(PickupSampleBatch, topics.PICKUP_RAW, qos.STREAM_WRITER_QOS)
        self.truth_pub = self.create_publisher(PlantTruthBatch, topics.PLANT_TRUTH, qos.STREAM_WRITER_QOS)
        self.raw_batch: list[PickupSample] = []     # this batch's samples and truth, not yet sent
        self.truth_batch: list[PlantTruth] = []
        self.stream_pubs = (self.clock_pub, *self.feedback_pubs, self.raw_pub, self.truth_pub)
        self.command_subs = [
            self.create_subscription(AxisCommand, topics.command_topic(a),
                                     lambda data, i=i: self.on_command(i, data), qos.STREAM_QOS, raw=True)
            for i, a in enumerate(topics.AXES)]
        self.pacers: dict[str, int] = {}            # consumer -> newest step it reported (those we wait for)
        self.ready_consumers: set[str] = set()      # consumers that said READY or reported a step (inputs matched)
        self.held_since: float | None = None        # wall time since which the next step waits for a consumer
        self.run_start_step = 0
        if self.mode == "lock-step":   # READY from the controllers; with a pace window, the consumers' steps too
            self.progress_sub = self.create_subscription(Progress, topics.PLANT_PROGRESS, self.on_progress,
                                                         qos.STREAM_QOS)
        self.start_srv = self.create_service(StartRun, topics.START_RUN_SERVICE, self.on_start)
        self.pose_srv = self.create_service(SetPartPose, topics.SET_PART_POSE_SERVICE, self.on_set_part_pose)

        self.running = False
        self.starting = False        # a run accepted, its first step waiting for the readers to match
        self.truth_readers = 0       # /plant/truth readers the run's request asked to be matched first
        self.start_wait_since = 0.0
        self.start_timer = None
        self.clock_published = False
        self.end_step: int | None = None
        self.pending: list[float | None] = [None, None]
        self.absent = [False, False]
        self.latest = [0.0, 0.0]
        self.wait_since = 0.0
        self.last_check: float | None = None
        self.wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.dropped = 0
        if self.mode == "lock-step":
            self.timeout_timer = self.create_timer(0.05, self.on_timeout_check, clock=self.wall)
            # steps on by itself (1 ms wall) while no axis answers, so the tables coast to rest
            self.free_run_timer = self.create_timer(0.001, self.on_free_run, clock=self.wall)
            self.free_run_timer.cancel()
        else:
            self.deadline_misses = 0
            self.ticks = 0
            self.last_tick = None
            self.max_jitter_s = 0.0
            self.rt_timer = None

    # -- parameters and services ---------------------------------------------------------------
    def _after_parameters(self, params) -> None:
        """command_timeout_s needs no check beyond its declared range: applied once the whole set was accepted."""
        for param in params:
            if param.name == "command_timeout_s":
                self.command_timeout_s = param.value

    def _on_parameters(self, params) -> SetParametersResult:
        pose = {p.name: p.value for p in params if p.name in POSE_PARAMS}
        if not pose:
            return SetParametersResult(successful=True)
        cur = {n: self.get_parameter(n).value for n in POSE_PARAMS}
        cur.update(pose)
        try:
            self.machine.set_part_pose(cur["part_orientation_rad"], cur["part_offset_x_m"], cur["part_offset_y_m"])
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def on_set_part_pose(self, request, response):
        try:
            self.machine.set_part_pose(request.orientation, request.offset_x, request.offset_y)
        except ValueError as exc:
            response.success, response.message = False, str(exc)
            self.diag.reject("part pose rejected", str(exc))
            return response
        response.success = True
        response.message = (f"part at orientation {request.orientation:.6f} rad, offset "
                            f"({request.offset_x:.3e}, {request.offset_y:.3e}) m")
        return response

    def on_start(self, request, response):
        if self.running:
            response.accepted, response.message = False, f"a run is already going (step {self.machine.k})"
            return response
        self.end_step = self.machine.k + request.steps if request.steps > 0 else None
        self.truth_readers = int(request.truth_readers)
        self.running = True
        self.clock_published = False   # every run starts with a /clock, whatever its first step
        self.pending = [None, None]
        self.absent = [False, False]
        response.accepted = True
        response.message = (f"{self.mode} run from step {self.machine.k}"
                            + (f" for {request.steps} steps" if request.steps else " until stopped"))
        if self.mode == "lock-step":
            self.run_start_step = self.machine.k
            self.held_since = None
            for consumer in self.pace_consumers:
                self.pacers.setdefault(consumer, self.machine.k)   # waited for before it has said anything
        self.starting = True
        self.start_wait_since = time.monotonic()
        self._begin_when_matched()
        return response

    def _unmatched_readers(self) -> list[str]:
        """The streams whose writer has matched fewer readers than the graph shows on its topic, or, for /plant/truth,
        than the run's request asked for ("topic m of n")."""
        out = []
        for pub in self.stream_pubs:
            shown, matched = self.count_subscribers(pub.topic_name), pub.get_subscription_count()
            if pub.topic_name == topics.PLANT_TRUTH:
                shown = max(shown, self.truth_readers)      # the caller's own readers, shown or not yet
            if matched < shown:
                out.append(f"{pub.topic_name} {matched} of {shown}")
        if self.mode != "lock-step":
            return out
        if self.pace_window_steps:
            out += [f"{c}'s inputs" for c in self.pace_consumers if c not in self.ready_consumers]
        answerers = set(self.controllers)
        for i, axis in enumerate(topics.AXES):
            command, feedback = topics.command_topic(axis), topics.feedback_topic(axis)
            shown, matched = self.count_publishers(command), self.command_subs[i].get_publisher_count()
            if matched < shown:          # our reader's side of the match: a command sent before it is lost
                out.append(f"{command} writers {matched} of {shown}")
            writers = {e.node_name for e in self.get_publishers_info_by_topic(command)}
            answerers |= writers & {e.node_name for e in self.get_subscriptions_info_by_topic(feedback)}
        return out + [f"{name}'s READY" for name in sorted(answerers - self.ready_consumers)]

    def _begin_when_matched(self) -> None:
        """Start the accepted run once every reader the graph shows has matched (at most READERS_WAIT_S)."""
        unmatched = self._unmatched_readers()
        if unmatched and time.monotonic() - self.start_wait_since < self.readers_wait_s:
            if self.start_timer is None:
                self.start_timer = self.create_timer(0.002, self._begin_when_matched, clock=self.wall)
            return
        if self.start_timer is not None:
            self.destroy_timer(self.start_timer)
            self.start_timer = None
        if unmatched:
            self.diag.reject("readers not matched", f"run from step {self.machine.k} started after "
                                                    f"{self.readers_wait_s} s still waiting for: "
                                                    f"{', '.join(unmatched)} "
                                                    "(readers matched, or a consumer READY): they may miss its "
                                                    "first messages")
        self.starting = False
        if self.mode == "lock-step":
            self._publish_or_hold()
        else:
            self.rt_timer = self.create_timer(self.period_ns * 1e-9, self.on_tick, clock=self.wall)

    # -- lock-step -----------------------------------------------------------------------------
    def on_command(self, i: int, data: bytes) -> None:
        """One command of axis ``i``, as the CDR of an AxisCommand."""
        axis = topics.AXES[i]
        try:
            msg = handshake_cdr.read(data, handshake_cdr.decode_command, _slow_command)
        except handshake_cdr.CdrError as exc:
            self.diag.reject("command unreadable", f"axis {axis}: not an AxisCommand either reader knows: {exc}")
            return
        u = msg.voltage
        if not math.isfinite(u):
            self.diag.reject("non-finite command", f"axis {axis} step {msg.step}: voltage {u} applied as 0 V")
            u = 0.0
        if self.mode == "real-time":
            self.latest[i] = u
            return
        if not self.running:
            self.diag.reject("command without a run", f"axis {axis} step {msg.step}: no run is going; dropped")
            return
        if self.starting:
            self.diag.reject("command dropped", f"axis {axis} step {msg.step}: the run's first step has not gone out")
            return
        if self.absent[i]:
            self.absent[i] = False
            self.diag.clear(f"command missing: {axis}", f"axis {axis} answers again (step {msg.step})")
        if msg.step != self.machine.k or self.pending[i] is not None:
            self.dropped += 1
            why = "duplicate" if msg.step == self.machine.k else f"waiting for step {self.machine.k}"
            self.diag.reject("command dropped", f"axis {axis} step {msg.step} ({why}); {self.dropped} dropped")
            return
        self.pending[i] = u
        self._advance_if_complete()

    def _advance_if_complete(self) -> None:
        if self.held_since is not None:
            return  # step k has not gone out yet: it waits for a consumer
        if all(v is not None or gone for v, gone in zip(self.pending, self.absent, strict=True)):
            self.pending = [0.0 if v is None else v for v in self.pending]
            self.advance()

    def on_timeout_check(self) -> None:
        now = time.monotonic()
        gap = now - self.last_check if self.last_check is not None else 0.0
        self.last_check = now
        if gap > STALL_S:
            # This process itself did not run for `gap` (the machine or the host stalled it, not a controller): that
            # time does not count against the commands, and the ones that arrived meanwhile are taken first.
            self.wait_since += gap
            if self.held_since is not None:
                self.held_since += gap
            return
        if self.starting:
            return   # the run's first step has not gone out: nothing to wait for yet
        if self.running and self.held_since is not None:
            if now - self.held_since >= self.command_timeout_s:
                late = sorted(c for c, k in self.pacers.items() if self.machine.k - k > self.pace_window_steps)
                for consumer in late:
                    self.diag.fault(f"progress missing: {consumer}",
                                    f"step {self.machine.k}: {consumer} reported nothing after step "
                                    f"{self.pacers.pop(consumer)} within {self.command_timeout_s} s: running on "
                                    "without waiting for it until it reports again")
                self._publish_or_hold()
            return
        if not self.running or now - self.wait_since < self.command_timeout_s:
            return
        missing = [i for i in (0, 1) if self.pending[i] is None]
        for i in missing:
            self.absent[i] = True
        for i in missing:
            self.diag.fault(f"command missing: {topics.AXES[i]}",
                            f"step {self.machine.k}: no command from axis {topics.AXES[i]} within "
                            f"{self.command_timeout_s} s: holding 0 V until it answers again")
        self._advance_if_complete()

    def advance(self) -> None:
        ux, uy = self.pending
        self.pending = [None, None]
        self.machine.step(ux, uy)
        if self.end_step is not None and self.machine.k >= self.end_step:
            self.running = False
            self.truth_batch.append(self._truth(self.machine.sample()))
            self.flush_batches()
            self.get_logger().info(f"run finished at step {self.machine.k}")
            return
        self._publish_or_hold()

    def _behind_consumers(self) -> bool:
        """True while step k may not go out yet: a consumer has not reported step k - pace_window_steps."""
        if not self.pace_window_steps or not self.pacers:
            return False
        done = max(self.run_start_step, min(self.pacers.values()))
        return self.machine.k - done > self.pace_window_steps

    def _publish_or_hold(self) -> None:
        if self._behind_consumers():
            if self.held_since is None:
                self.held_since = time.monotonic()
                self.free_run_timer.cancel()  # nothing to step while held; the CPU is the consumers'
            return
        self.held_since = None
        self.wait_since = time.monotonic()
        self.publish_step()
        if all(self.absent) and self.free_run_timer.is_canceled():
            self.free_run_timer.reset()

    def on_progress(self, msg: Progress) -> None:
        step, consumer = int(msg.step), str(msg.consumer)[:100] or "(unnamed)"
        if step == Progress.READY:      # its inputs have matched: a run may start
            self.ready_consumers.add(consumer)
            return
        if not self.pace_window_steps:  # unpaced: only READY counts
            return
        if step == Progress.WITHDRAW:   # done: no longer waited for
            self.pacers.pop(consumer, None)
            if self.running and self.held_since is not None:
                self._publish_or_hold()
            return
        if step > self.machine.k:
            self.diag.reject("progress rejected", f"{consumer}: step {step} is ahead of the plant's step "
                                                  f"{self.machine.k}")
            return
        self.ready_consumers.add(consumer)   # it has taken samples in: its inputs have matched
        if consumer not in self.pacers:
            self.diag.clear(f"progress missing: {consumer}", f"{consumer} reports (step {step}): waited for")
        self.pacers[consumer] = max(self.pacers.get(consumer, step), step)
        if self.running and self.held_since is not None:
            self._publish_or_hold()

    def on_free_run(self) -> None:
        if self.running and all(self.absent):
            self._advance_if_complete()
        else:
            self.free_run_timer.cancel()

    # -- real-time -----------------------------------------------------------------------------
    def on_tick(self) -> None:
        now = time.monotonic()
        if self.last_tick is not None:
            dt = now - self.last_tick
            jitter = abs(dt - self.period_ns * 1e-9)
            self.max_jitter_s = max(self.max_jitter_s, jitter)
            if dt > 1.5 * self.period_ns * 1e-9:
                self.deadline_misses += 1
                self.diag.reject("deadline missed", f"{self.deadline_misses} of {self.ticks} periods late; "
                                                    f"max jitter {self.max_jitter_s * 1e6:.0f} us")
        self.last_tick = now
        self.ticks += 1
        self.machine.step(*self.latest)
        self.publish_step()
        if self.end_step is not None and self.machine.k >= self.end_step:
            self.running = False
            self.destroy_timer(self.rt_timer)
            if self.machine.k % self.truth_period_steps:
                self.truth_batch.append(self._truth(self.machine.sample()))  # the run's last step always goes out
            self.flush_batches()

    # -- publishing ----------------------------------------------------------------------------
    def publish_step(self) -> None:
        s = self.machine.sample()
        t_ns = s.step * self.period_ns
        if s.step % self.clock_period_steps == 0 or not self.clock_published:
            clock = ClockMsg()
            _stamp(clock.clock, t_ns)
            self.clock_pub.publish(clock)
            self.clock_published = True
        sec, nanosec = divmod(t_ns, 1_000_000_000)
        x, y = self.feedback_writers
        self.feedback_pubs[0].publish(x.pack(sec, nanosec, s.step, s.x_measured, s.sensor, s.x_at_lower_stop,
                                             s.x_at_upper_stop))
        self.feedback_pubs[1].publish(y.pack(sec, nanosec, s.step, s.y_measured, s.sensor, s.y_at_lower_stop,
                                             s.y_at_upper_stop))
        raw = PickupSample()
        _stamp(raw.header.stamp, t_ns)
        raw.header.frame_id = "spindle"
        raw.step = s.step
        raw.spindle_angle = s.spindle_angle
        raw.revolution = s.revolution
        raw.deflection = s.pickup_measured
        raw.over_range = s.over_range
        self.raw_batch.append(raw)
        if s.step % self.truth_period_steps == 0:
            self.truth_batch.append(self._truth(s))
        if batches.batch_is_due(s.step, self.batch_steps):
            self.flush_batches()

    def close(self) -> None:
        """At the node's stop (micropos_common.lifecycle, before the node is destroyed): the samples and truth of the
        steps already out go too, an unbounded run's last partial batch; the stop waits up to CLOSE_ACK_S for the
        readers to acknowledge them (the recorder is stopped after the plant and takes them in)."""
        if not self.context.ok():
            return   # rclpy already shut down under the node: nothing can go out
        samples, states = len(self.raw_batch), len(self.truth_batch)
        acked = True
        if samples or states:
            self.flush_batches()
            deadline = time.monotonic() + CLOSE_ACK_S
            acked = all(pub.wait_for_all_acked(Duration(seconds=max(deadline - time.monotonic(), 0.0)))
                        for pub in (self.raw_pub, self.truth_pub))
        self.get_logger().info(f"stopped at step {self.machine.k}: its last {samples} sample(s) and {states} truth "
                               f"state(s) sent{'' if acked else f', not all acknowledged within {CLOSE_ACK_S} s'}")

    def flush_batches(self) -> None:
        """Send the samples and truth collected since the last batch (micropos_common.batches), if any."""
        if self.raw_batch:
            self.raw_pub.publish(batches.batch_of(PickupSampleBatch, self.raw_batch))
            self.raw_batch = []
        if self.truth_batch:
            self.truth_pub.publish(batches.batch_of(PlantTruthBatch, self.truth_batch))
            self.truth_batch = []

    def _truth(self, s) -> PlantTruth:
        tr = PlantTruth()
        _stamp(tr.header.stamp, s.step * self.period_ns)
        tr.header.frame_id = "table"
        tr.step = s.step
        tr.x_state = list(s.x_state)
        tr.y_state = list(s.y_state)
        tr.x_position, tr.y_position = s.x_position, s.y_position
        tr.x_stuck, tr.y_stuck = s.x_stuck, s.y_stuck
        tr.x_at_stop, tr.y_at_stop = s.x_at_stop, s.y_at_stop
        tr.x_voltage, tr.y_voltage = s.x_voltage, s.y_voltage
        tr.part_offset_x, tr.part_offset_y = s.part_offset_x, s.part_offset_y
        tr.part_orientation = s.part_orientation
        tr.spindle_angle = s.spindle_angle
        tr.pickup_deflection = s.pickup_deflection
        tr.surface_radius = s.surface_radius
        return tr


def _slow_command(data: bytes) -> handshake_cdr.Command:
    """Command CDR the fast reader does not know (another encapsulation), read by rclpy."""
    return handshake_cdr.command_of(deserialize_message(data, AxisCommand))


def main(args=None) -> int:
    return run(PlantNode, args, "plant_node")


if __name__ == "__main__":
    sys.exit(main())
