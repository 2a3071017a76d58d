"""The graph's speed (lock-step) and its timing on the wall clock (real-time), as the issue measures them.

:func:`graph_speed`: the full graph (plant, two controllers, estimator, centring, recorder) in
lock-step mode, free-running with the table holding still, steps counted on /clock over a window;
then, in the same run, a bare rclpy ping-pong with the plant's fan-out (one ping, two replies: the
x and y commands) and the same executor (MICROPOS_EXECUTOR, default events), QoS and message
pair (AxisFeedback -> AxisCommand), twice: as message objects (``ratio_to_pingpong``, the issue's baseline) and
as the nodes send them, CDR bytes packed by micropos_common.handshake_cdr (``ratio_to_raw_pingpong``: the
transport as the graph uses it, the stricter ceiling).
``real_time_factor`` = simulated seconds per wall second = steps_per_s x T.

:func:`realtime`: plant in real-time mode (1 kHz wall timer) with both controllers holding their
axis; :func:`realtime_centring`: the same plant and controllers through a whole centring (estimator and centring
node as well). The job reads the sender timestamps of /table/x/feedback and /table/x/command (MessageInfo
source_timestamp, ns): latency = command(k) sent - feedback(k) sent; a deadline is missed when the feedback of
steps k-1 and k went out more than 1.5 T apart (``late_periods``: the first 200 of them, step and interval;
``late_phase_ms``: their step modulo 1000, where bursts from a one-second timer would line up; a sample the job's
subscription dropped is no miss, ``received_fraction`` says how many arrived).
Optionally with a CPU hog pinned to core 0, and with the plant and both controllers under SCHED_FIFO
(``priority``, micropos_common.realtime).

The ping-pong is bench/pingpong.py, loaded by :func:`pingpong_module` from the repository the CLI runs in
(``MICROPOS_TOP``, which setup.bash and so the ``micropos`` wrapper set to the repository root). Why there and not
in this package: it is a benchmark harness that bench/centring.py, transport.py and recorder.py share, not part of
the graph's wiring, and a benchmark's baseline belongs with the benchmarks; loaded by its path under a name of its
own, it puts nothing of bench/ on the import path. Without that file (a colcon install elsewhere, without the
repository) ``bench graph`` refuses before it starts anything (:class:`BenchUnavailable`, exit 2), and ``bench
realtime``, which needs no ping-pong, still runs. These jobs stay here: they run the graph through
:class:`~micropos_bringup.jobs.graph_job.GraphJob` like every other job.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from micropos_bringup.jobs.graph_job import GraphJob

MID = 0.0025


PINGPONG_MODULE = "micropos_bench_pingpong"


class BenchUnavailable(RuntimeError):
    """A benchmark that needs the repository's bench/ directory, run where there is none."""


def pingpong_module():
    """bench/pingpong.py of the repository at ``$MICROPOS_TOP``, imported from its path (once per process).

    Raises :class:`BenchUnavailable` naming what is missing when there is no such file.
    """
    module = sys.modules.get(PINGPONG_MODULE)
    if module is not None:
        return module
    top = os.environ.get("MICROPOS_TOP")
    path = Path(top) / "bench" / "pingpong.py" if top else None
    if path is None or not path.is_file():
        where = f"{path} does not exist" if path else "MICROPOS_TOP is not set (run through ./micropos)"
        raise BenchUnavailable(f"the ping-pong harness bench/pingpong.py is part of the source repository, not of "
                               f"the installed packages: {where}; run it from a checkout of the repository")
    spec = importlib.util.spec_from_file_location(PINGPONG_MODULE, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[PINGPONG_MODULE] = module   # before it runs: its dataclasses look their module up there
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[PINGPONG_MODULE]
        raise
    return module


def _cpu_seconds(pid: int, pingpong) -> float:
    """CPU seconds of a node process so far; NaN once it is gone."""
    try:
        return pingpong.process_cpu_seconds(pid)
    except OSError:
        return float("nan")


def _hold_table(job: GraphJob) -> None:
    from micropos_common import qos, topics
    from micropos_msgs.msg import AxisReference

    pubs = [job.node.create_publisher(AxisReference, topics.reference_topic(a), qos.LATCHED_QOS) for a in topics.AXES]
    job.wait_subscribed(pubs)
    for a, pub in zip(topics.AXES, pubs, strict=True):
        msg = AxisReference(position=MID)
        msg.header.frame_id = a
        pub.publish(msg)
    from rclpy.duration import Duration

    for pub in pubs:
        pub.wait_for_all_acked(Duration(seconds=5.0))


def graph_speed(seconds: float, run_dir: Path, progress=None, record: bool = True,
                overrides: dict | None = None, *, live=None, on_job=None) -> dict:
    """The graph's lock-step speed, then a bare ping-pong's in the same run (module docstring).

    ``live`` (a LiveView) adds the live node; ``on_job(job)`` runs once the graph is up and the table holds, before
    the warm-up (e.g. a live client connects). Raises :class:`BenchUnavailable` before anything starts when the
    ping-pong harness is not there.
    """
    pingpong = pingpong_module()
    from rosgraph_msgs.msg import Clock

    from micropos_common import qos, topics

    nodes = ("plant", "deadbeat_x", "deadbeat_y", "pickup_estimator", "centring")
    bag = Path(run_dir) / "bag" if record else None
    steps: list[int] = []
    with GraphJob(nodes, overrides or {}, run_dir, bag, progress, live=live) as job:
        job.node.create_subscription(Clock, topics.CLOCK, lambda m: steps.append(m.clock.sec * 1000
                                                                                   + m.clock.nanosec // 1_000_000),
                                     qos.CLOCK_QOS)
        _hold_table(job)
        if on_job is not None:
            on_job(job)
        job.start_plant(0)
        job.spin_until(lambda: bool(steps) and steps[-1] > 200, 30.0)  # warm-up: 200 steps
        pids = job.runner.pids()
        cpu0 = {n: _cpu_seconds(p, pingpong) for n, p in pids.items()}
        k0, t0 = steps[-1], time.monotonic()
        job.session.spin(seconds)
        k1, t1 = steps[-1], time.monotonic()
        cpu = {n: 100.0 * (_cpu_seconds(p, pingpong) - cpu0[n]) / (t1 - t0) for n, p in pids.items()}
    steps_per_s = (k1 - k0) / (t1 - t0)
    if progress:
        progress(f"graph: {steps_per_s:.0f} steps/s; now the bare ping-pong")
    executor = os.environ.get("MICROPOS_EXECUTOR", "events")  # the nodes' executor (micropos_common.lifecycle)
    # the graph's writers keep STREAM_WRITER_DEPTH (its readers more, which one message in flight never uses)
    pp, raw = (pingpong.measure_pingpong(seconds, executor=executor, reliability="reliable",
                                         depth=qos.STREAM_WRITER_DEPTH, payload=payload, fan_out=2)
               for payload in ("AxisFeedback", "AxisFeedbackCDR"))
    rtps, raw_rtps = pp["round_trips_per_s"], raw["round_trips_per_s"]
    return {"seconds": seconds, "steps_per_s": steps_per_s, "real_time_factor": steps_per_s * 1e-3,
            "pingpong_round_trips_per_s": rtps, "ratio_to_pingpong": steps_per_s / rtps if rtps else float("nan"),
            "raw_pingpong_round_trips_per_s": raw_rtps,
            "ratio_to_raw_pingpong": steps_per_s / raw_rtps if raw_rtps else float("nan"),
            "cpu_percent_by_node": cpu, "pingpong_cpu_percent": pp["cpu_percent"],
            "raw_pingpong_cpu_percent": raw["cpu_percent"], "recorded": record, "executor": executor}


#: a CPU hog pinned to core 0, as a process of its own (not a fork: a fork would keep this job's lifeline and
#: domain lock open); it ends with its parent
_HOG = """
import os
os.sched_setaffinity(0, {0})
parent, x = os.getppid(), 0
while os.getppid() == parent:
    for _ in range(100000):
        x = (x * 1103515245 + 12345) & 0xFFFFFFFF
"""


class _StepStamps:
    """Sender timestamps (MessageInfo ``source_timestamp``, ns) of /table/x/feedback and /table/x/command by step."""

    def __init__(self):
        self.feedback: dict[int, int] = {}
        self.command: dict[int, int] = {}

    def attach(self, job: GraphJob) -> None:
        from micropos_common import handshake_cdr, qos, topics
        from micropos_msgs.msg import AxisCommand, AxisFeedback

        # raw, as the nodes take them (micropos_common.handshake_cdr), and best effort: this job process is a
        # normal-priority reader of two 1 kHz streams, which under SCHED_FIFO falls behind. Reliable, it had the plant
        # and the controllers resend what it missed (with their own 1 kHz work, their processes then took 1.5 of the
        # two cores, and the estimator and the centring starved); rclpy's message conversion would double its cost.
        # A sample it does not get is not a deadline missed (``received_fraction``).
        monitor = qos.keep_last(qos.STREAM_DEPTH, "best_effort", "volatile")
        def stamp(into: dict, decode):
            def on_message(data: bytes, info) -> None:
                try:
                    into.setdefault(decode(data).step, info["source_timestamp"])
                except handshake_cdr.CdrError:
                    pass        # not the nodes' CDR: not a sample of this timing
            return on_message

        job.node.create_subscription(AxisFeedback, topics.feedback_topic("x"),
                                     stamp(self.feedback, handshake_cdr.decode_feedback), monitor, raw=True)
        job.node.create_subscription(AxisCommand, topics.command_topic("x"),
                                     stamp(self.command, handshake_cdr.decode_command), monitor, raw=True)

    def timing(self, skip_steps: int = 500) -> dict:
        """Periods, misses (an interval > 1.5 T) and latencies after the first ``skip_steps`` (start-up)."""
        fb, cmd = self.feedback, self.command
        ks = sorted(k for k in fb if k >= skip_steps)
        # the period of step k: its feedback's stamp minus step k-1's, where the job received both (a sample its
        # subscription dropped on a busy machine is not a deadline the plant missed)
        pairs = [k for k in ks if k - 1 in fb and k - 1 >= skip_steps]
        intervals = np.array([(fb[k] - fb[k - 1]) * 1e-9 for k in pairs], dtype=float)
        late = intervals > 1.5e-3
        misses = int(np.sum(late))
        lat = np.array([(cmd[k] - fb[k]) * 1e-9 for k in ks if k in cmd])
        answered = len(lat) / len(ks) if ks else 0.0
        late_steps = [pairs[i] for i in np.flatnonzero(late)]
        return {"periods": len(intervals),
                "received_fraction": len(ks) / (ks[-1] - ks[0] + 1) if ks else 0.0,
                "deadline_miss_fraction": misses / len(intervals) if len(intervals) else float("nan"),
                "period_p50_s": float(np.median(intervals)) if len(intervals) else float("nan"),
                "period_max_s": float(intervals.max()) if len(intervals) else float("nan"),
                "latency_p50_s": float(np.percentile(lat, 50)) if len(lat) else float("nan"),
                "latency_p99_s": float(np.percentile(lat, 99)) if len(lat) else float("nan"),
                "answered_fraction": answered,
                # where in the second the misses fall: bursts at one phase point to a 1 s timer
                "late_phase_ms": [k % 1000 for k in late_steps[:200]],
                "late_periods": [(pairs[i], float(intervals[i])) for i in np.flatnonzero(late)[:200]]}


def _realtime_overrides(priority: int) -> dict:
    overrides: dict[str, dict] = {"plant": {"mode": "real-time"}}
    if priority:
        for name in ("plant", "deadbeat_x", "deadbeat_y"):
            overrides.setdefault(name, {})["realtime_priority"] = priority
    return overrides


def _hog():
    return subprocess.Popen([sys.executable, "-c", _HOG], stdin=subprocess.DEVNULL)


def realtime(seconds: float, run_dir: Path, hog: bool = False, progress=None, priority: int = 0) -> dict:
    """The plant on its 1 kHz wall timer, both controllers holding the table for ``seconds`` (module docstring)."""
    stamps = _StepStamps()
    hog_proc = None
    with GraphJob(("plant", "deadbeat_x", "deadbeat_y"), _realtime_overrides(priority), run_dir, None,
                  progress) as job:
        stamps.attach(job)
        _hold_table(job)
        if hog:
            hog_proc = _hog()
        try:
            job.start_plant(int((seconds + 1.0) * 1000))
            job.session.spin(seconds + 1.5)
        finally:
            if hog_proc is not None:
                hog_proc.kill()
                hog_proc.wait()
    return {"seconds": seconds, "hog": hog, "realtime_priority": priority, **stamps.timing()}


def realtime_centring(run_dir: Path, hog: bool = False, progress=None, priority: int = 0,
                      rpm: float = 30.0, eccentricity_m: tuple[float, float] = (3e-4, -2e-4)) -> dict:
    """A whole centring (plant, controllers, estimator, centring) with the plant on its 1 kHz wall timer.

    The timing figures of :func:`realtime` over the run from its first half second to the final status, and the
    centring's own result (``centring``: centred, cycles, true final eccentricity, simulated seconds, real-time
    factor, pauses, largest estimator lag).
    """
    from micropos_bringup.jobs.centring import CentringRequest, run_centring

    stamps = _StepStamps()
    hog_proc = None

    def attach(job: GraphJob) -> None:
        nonlocal hog_proc
        stamps.attach(job)
        if hog:
            hog_proc = _hog()

    req = CentringRequest(eccentricity_m=eccentricity_m, rpm=rpm, extra=_realtime_overrides(priority))
    try:
        summary = run_centring(req, run_dir, None, progress, on_job=attach)
    finally:
        if hog_proc is not None:
            hog_proc.kill()
            hog_proc.wait()
    keep = ("centred", "cycles", "true_final_eccentricity_m", "sim_time_s", "real_time_factor", "pauses",
            "max_estimator_lag_steps")
    return {"run": "centring", "rpm": rpm, "hog": hog, "realtime_priority": priority, **stamps.timing(),
            "centring": {k: summary.get(k) for k in keep}}
