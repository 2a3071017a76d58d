"""Multi-orientation error separation through the running graph: ``./micropos run separation``.

For each of ``N`` orientations ``psi_n = 2 pi n / N`` the part is re-oriented on the table (plant service
/plant/set_part_pose), re-centred (/centring/start, until /centring/status says CENTRED), and one revolution
of the pick-up signal is measured; the ``N`` profiles go to :func:`micropos_pickup.separation.separate`, which
splits them into the part's form and the spindle's radial error motion. The simulation's truth (the machine
YAML's harmonics) gives the residuals.

The pure maths it uses lives in micropos_pickup beside the separation it serves (numpy, no rclpy):
:mod:`~micropos_pickup.revolution_sampling` (one revolution's samples onto ``M`` equal angles),
:mod:`~micropos_pickup.pickup_response` (the arm's and the filter's response on each harmonic, divided out),
:mod:`~micropos_pickup.orientations` (the part's orientations on the table and in the separation's sense, its
pose when turned) and :mod:`~micropos_pickup.separation_truth` (the simulation's true profiles, the residuals
against them and the goal). This module is the job: the request, the run on the graph, the files and the plots.

The job's defaults live in ``micropos_bringup/config/separation.yaml`` (:func:`load_request`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from micropos_bringup.jobs.config_files import read_mapping
from micropos_bringup.jobs.machine_files import MachineChoice, MachineFiles, write_machine_files
from micropos_pickup.orientations import part_pose, table_orientations
from micropos_pickup.pickup_response import SIGNALS, divide_response, pickup_response
from micropos_pickup.revolution_sampling import resample_revolution, samples_per_revolution
from micropos_pickup.separation_truth import evaluate
from micropos_plant.params import MACHINE_KINDS

STATE_CENTRED, STATE_FAILED = 3, 4
SENSORS = ("lvdt", "potentiometer")
PRESETS = ("realistic", "paper")


def default_config_path() -> Path:
    """``config/separation.yaml``: the source tree's (the install is a symlink to it), else the share/ copy."""
    here = Path(__file__).resolve().parents[2] / "config" / "separation.yaml"
    if here.exists():
        return here
    from micropos_bringup.runner import config_dir

    return config_dir() / "separation.yaml"


@dataclass(frozen=True)
class SeparationRequest:
    """Everything the run needs; the defaults are in ``config/separation.yaml`` (see there for each field)."""

    orientations: int
    seed: int
    rpm: float
    points: int
    signal: str
    estimator_preset: str
    machine_kind: str
    sensor: str
    tolerance_m: float
    max_cycles: int
    dwell_s: float
    placement_offset_m: tuple[float, float]
    spindle_error_harmonics: tuple[tuple[int, float, float], ...]
    part_form_harmonics: tuple[tuple[int, float, float], ...] | None
    timeout_sim_s: float
    machine: MachineChoice = MachineChoice()   # the plant and the model (jobs/machine_files.py)


def _triples(value, name: str):
    if value is None:
        return None
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"{name} must be a list of [order, amplitude_m, phase_rad], got {value!r}")
    out = []
    for i, h in enumerate(value):
        if not isinstance(h, (list, tuple)) or len(h) != 3:
            raise ValueError(f"{name}[{i}] must be [order, amplitude_m, phase_rad], got {h!r}")
        out.append((h[0], h[1], h[2]))
    return tuple(out)


def load_request(path: str | Path | None = None, **overrides) -> SeparationRequest:
    """The request from ``path`` (default :func:`default_config_path`) with ``overrides`` on top, checked.

    Raises ValueError naming the file and the key for a missing, unknown or malformed value.
    """
    p = Path(path) if path else default_config_path()
    tree = read_mapping(p, "separation settings")
    names = {f.name for f in fields(SeparationRequest)}
    unknown = sorted(set(tree) - names)
    if unknown:
        raise ValueError(f"{p}: unknown key(s) {', '.join(unknown)}")
    values = dict(tree)
    values.update({k: v for k, v in overrides.items() if v is not None})
    missing = sorted(n for n in names - set(values) if n != "machine")
    if missing:
        raise ValueError(f"{p}: missing key(s) {', '.join(missing)}")
    offset = values["placement_offset_m"]
    if not isinstance(offset, (list, tuple)) or len(offset) != 2:
        raise ValueError(f"placement_offset_m must be a pair [x, y] (m), got {offset!r}")
    values["placement_offset_m"] = (offset[0], offset[1])
    values["spindle_error_harmonics"] = _triples(values["spindle_error_harmonics"], "spindle_error_harmonics") or ()
    values["part_form_harmonics"] = _triples(values["part_form_harmonics"], "part_form_harmonics")
    req = SeparationRequest(**values)
    check_request(req)
    return req


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def _is_num(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and math.isfinite(v)


def check_request(req: SeparationRequest, sample_period_s: float = 1e-3) -> None:
    """Raise ValueError naming the field that is out of range or of the wrong kind."""
    if not _is_int(req.orientations) or not 2 <= req.orientations <= 72:
        raise ValueError(f"orientations must be an integer in [2, 72], got {req.orientations!r}")
    if not _is_int(req.seed) or not 0 <= req.seed < 2**31:
        raise ValueError(f"seed must be an integer in [0, 2^31), got {req.seed!r}")
    if not _is_num(req.rpm) or not 0.1 <= req.rpm <= 60.0:
        raise ValueError(f"rpm must be a number in [0.1, 60] (the plant's range), got {req.rpm!r}")
    if not _is_int(req.points) or not 16 <= req.points <= 7200:
        raise ValueError(f"points must be an integer in [16, 7200], got {req.points!r}")
    per_rev = samples_per_revolution(req.rpm, sample_period_s)
    if req.points > per_rev:
        raise ValueError(f"points = {req.points} exceeds the {per_rev:.0f} samples of one revolution at "
                         f"{req.rpm:g} rpm: use fewer points or a lower speed")
    for name, value, allowed in (("signal", req.signal, SIGNALS), ("machine_kind", req.machine_kind, MACHINE_KINDS),
                                 ("sensor", req.sensor, SENSORS), ("estimator_preset", req.estimator_preset, PRESETS)):
        if value not in allowed:
            raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
    if not _is_num(req.tolerance_m) or not 1e-9 <= req.tolerance_m <= 1e-3:
        raise ValueError(f"tolerance_m must be in [1e-9, 1e-3] m, got {req.tolerance_m!r}")
    if not _is_int(req.max_cycles) or not 1 <= req.max_cycles <= 100:
        raise ValueError(f"max_cycles must be an integer in [1, 100], got {req.max_cycles!r}")
    if not _is_num(req.dwell_s) or not 0.0 <= req.dwell_s <= 60.0:
        raise ValueError(f"dwell_s must be in [0, 60] s, got {req.dwell_s!r}")
    ox, oy = req.placement_offset_m
    if not (_is_num(ox) and _is_num(oy)) or math.hypot(ox, oy) > 1e-3:
        raise ValueError(f"placement_offset_m must be two finite numbers within 1 mm of the centring point, "
                         f"got {req.placement_offset_m!r}")
    for name, harmonics in (("spindle_error_harmonics", req.spindle_error_harmonics),
                            ("part_form_harmonics", req.part_form_harmonics or ())):
        for i, (order, amp, phase) in enumerate(harmonics):
            if not _is_int(order) or not 2 <= order < req.points // 2:
                raise ValueError(f"{name}[{i}] order must be an integer in [2, points/2 = {req.points // 2}), "
                                 f"got {order!r}")
            if not (_is_num(amp) and _is_num(phase)) or abs(amp) > 1e-5:
                raise ValueError(f"{name}[{i}] amplitude (m, at most 10 um) and phase (rad) must be finite "
                                 f"numbers, got {amp!r}, {phase!r}")
    if not _is_num(req.timeout_sim_s) or not 1.0 <= req.timeout_sim_s <= 3600.0:
        raise ValueError(f"timeout_sim_s must be in [1, 3600] s, got {req.timeout_sim_s!r}")


# ---------------------------------------------------------------------------------- machine YAML of the run
def machine_tree(req: SeparationRequest, base_tree: dict) -> dict:
    """A copy of the machine parameter tree with the run's spindle speed and error, part form, pose, kind."""
    import copy

    tree = copy.deepcopy(base_tree)
    spindle = tree.setdefault("spindle", {})
    spindle["speed_rpm"] = float(req.rpm)
    spindle["radial_error_harmonics"] = [[int(n), float(a), float(p)] for n, a, p in req.spindle_error_harmonics]
    part = tree.setdefault("part", {})
    if req.part_form_harmonics is not None:
        part["form_harmonics"] = [[int(n), float(a), float(p)] for n, a, p in req.part_form_harmonics]
    part["offset_m"] = [float(req.placement_offset_m[0]), float(req.placement_offset_m[1])]
    part["orientation_rad"] = 0.0
    tree["machine_kind"] = req.machine_kind
    tree.setdefault("sensors", {})["kind"] = req.sensor
    return tree


def write_machine_files_of_run(req: SeparationRequest, run_dir: Path) -> MachineFiles:
    """The run's ``plant.yaml`` and ``model.yaml`` in ``run_dir`` (:mod:`~micropos_bringup.jobs.machine_files`),
    both with the run's spindle speed and error, part form, pose, kind and sensor (:func:`machine_tree`): the
    plant simulates them, and the nodes read only the kind, the sensor and the speed of them."""
    return write_machine_files(req.machine, run_dir, edit=lambda tree, role: machine_tree(req, tree))


# ---------------------------------------------------------------------------------- for people
def lost_harmonics_text(lost) -> str:
    """A short list of the lost orders for people: all of them up to 8, else the first few and the last."""
    lost = [int(k) for k in lost]
    if len(lost) <= 8:
        return ", ".join(map(str, lost)) or "none"
    return f"{', '.join(map(str, lost[:4]))}, ..., {lost[-1]} ({len(lost)} orders)"


# ---------------------------------------------------------------------------------- the run on the graph
@dataclass
class _Window:
    """One revolution being collected: ``count`` steps from the first sample that arrives (``first``)."""

    count: int
    first: int | None = None
    last_seen: int = -1
    last_truth: int = -1
    angles: list = field(default_factory=list)
    values: list = field(default_factory=list)
    truth_offset: list = field(default_factory=list)
    truth_xy: list = field(default_factory=list)

    def inside(self, step: int) -> bool:
        return self.first is not None and self.first <= step < self.first + self.count

    @property
    def complete(self) -> bool:
        return self.first is not None and self.last_seen >= self.first + self.count - 1


class _Collector:
    """The pick-up signal and the truth of one revolution. Subscribed only while it is collected: between
    revolutions the job takes no part of the 1 kHz streams (the lock-step loop shares the CPU with it). While it
    collects it reports how far it has got (``reporter``, a ProgressReporter), so that the paced plant waits for
    it instead of its queues dropping samples; it withdraws when the revolution is in."""

    def __init__(self, signal: str, reporter=None):
        self.signal = signal
        self.window: _Window | None = None
        self.reporter = reporter

    def _report(self, w: _Window) -> None:
        if self.reporter is not None and w.last_seen >= 0 and w.last_truth >= 0:
            self.reporter.taken(min(w.last_seen, w.last_truth))

    def on_signal(self, m) -> None:
        w = self.window
        if w is None:
            return
        if w.first is None:
            w.first = int(m.step)
        w.last_seen = max(w.last_seen, int(m.step))
        if not w.inside(m.step):
            return
        usable = (not m.over_range) and (m.valid if self.signal == "estimate" else True)
        if usable and math.isfinite(m.deflection):
            w.angles.append(m.spindle_angle)
            w.values.append(m.deflection)
        self._report(w)

    def on_truth(self, t) -> None:
        w = self.window
        if w is None:
            return
        w.last_truth = max(w.last_truth, int(t.step))
        if w.inside(t.step):
            w.truth_offset.append((t.part_offset_x, t.part_offset_y))
            w.truth_xy.append((t.x_position, t.y_position))
        self._report(w)


def _stamp_s(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def run_separation(req: SeparationRequest, run_dir: Path, bag_dir: Path | None = None, progress=None, *,
                   live=None) -> dict:
    """Run the separation on the graph (plant, controllers, estimator, centring; recorder with ``bag_dir``).

    Returns the summary (the :func:`evaluate` report, per-orientation records, plots, times: ``sim_time_s`` the
    plant's simulated time at the end of the last revolution, ``job_time_s`` the job's wall time with the graph's
    start-up and stop, ``real_time_factor`` the simulated time over the wall time from the plant's start to that
    revolution's end). Raises
    :class:`~micropos_bringup.jobs.graph_job.JobError` when a centring fails or a revolution cannot be measured.
    """
    from std_srvs.srv import Trigger

    from micropos_bringup.jobs.graph_job import GraphJob, JobError
    from micropos_common import qos, topics
    from micropos_common.progress import ProgressReporter
    from micropos_msgs.msg import AxisReference, CentringStatus
    from micropos_msgs.srv import SetPartPose

    say = progress or (lambda text: None)
    check_request(req)
    run_dir = Path(run_dir)
    files = write_machine_files_of_run(req, run_dir)
    params, model = files.plant, files.model   # the truth; what the job and the nodes know
    check_request(req, model.sample_period_s)
    period = model.sample_period_s
    count = int(math.floor(samples_per_revolution(req.rpm, period)))
    response = pickup_response(model, req.rpm, req.points, req.signal, req.estimator_preset)
    psi = table_orientations(req.orientations)
    pf, mf = files.plant_overrides(), files.model_overrides()
    ox, oy = req.placement_offset_m
    overrides = {
        "plant": {**pf, "seed": req.seed, "sensor": req.sensor, "machine_kind": req.machine_kind,
                  "spindle_rpm": float(req.rpm), "part_offset_x_m": float(ox), "part_offset_y_m": float(oy),
                  "part_orientation_rad": 0.0},
        "deadbeat_x": {**mf, "sensor": req.sensor},
        "deadbeat_y": {**mf, "sensor": req.sensor},
        "pickup_estimator": {**mf, "preset": req.estimator_preset},
        "centring": {**mf, "machine_kind": req.machine_kind, "tolerance_m": float(req.tolerance_m),
                     "max_cycles": int(req.max_cycles), "spindle_rpm": float(req.rpm), "dwell_s": float(req.dwell_s),
                     "estimator_preset": req.estimator_preset},
    }
    nodes = ("plant", "deadbeat_x", "deadbeat_y", "pickup_estimator", "centring")
    status: list = []
    records: list[dict] = []
    profiles: list[np.ndarray] = []
    t0 = time.monotonic()
    last_stamp = 0.0
    with GraphJob(nodes, overrides, run_dir, bag_dir, say, live=live) as job:
        node = job.node
        collector = _Collector(req.signal, ProgressReporter(node, consumer="micropos_job_separation"))
        node.create_subscription(CentringStatus, topics.CENTRING_STATUS, status.append, qos.STATUS_QOS)
        centre = node.create_client(Trigger, topics.CENTRE_SERVICE)
        pose = node.create_client(SetPartPose, topics.SET_PART_POSE_SERVICE)
        for client, what in ((centre, "the centring node's start"), (pose, "the plant's set_part_pose")):
            if not job.spin_until(client.service_is_ready, 20.0):
                raise JobError(f"{what} service did not appear")
        _hold_table(job, model, AxisReference, topics, qos)
        job.start_plant(0)
        run_from = time.monotonic()
        for n, psi_n in enumerate(psi):
            where = f"orientation {n + 1}/{req.orientations} ({math.degrees(psi_n):g} deg)"
            _set_pose(job, pose, SetPartPose, req.placement_offset_m, float(psi_n))
            first = len(status)
            future = centre.call_async(Trigger.Request())
            if not job.spin_until(future.done, 10.0) or not future.result().success:
                why = future.result().message if future.done() else "no answer"
                raise JobError(f"{where}: the centring node did not start: {why}")

            def terminal(first=first):
                return next((m for m in status[first:] if m.state in (STATE_CENTRED, STATE_FAILED)), None)

            def overdue(first=first):
                stamps = [_stamp_s(m.header.stamp) for m in status[first:]]
                return len(stamps) > 1 and stamps[-1] - stamps[0] > req.timeout_sim_s

            # the centring node ends every run itself (CENTRED or FAILED: cycle limit, settle timeout, ...);
            # the wall-clock limit only guards against a stalled graph
            job.spin_until(lambda terminal=terminal, overdue=overdue: terminal() is not None or overdue(),
                           60.0 + 60.0 * req.timeout_sim_s)
            final = terminal()
            if final is None:
                raise JobError(f"{where}: centring did not finish within {req.timeout_sim_s:g} s of simulated time")
            if final.state != STATE_CENTRED:
                raise JobError(f"{where}: centring failed: {final.message}")
            started = _stamp_s(status[first].header.stamp) if len(status) > first else math.nan
            profile, record = _measure(job, collector, req, where, count, response)
            record.update({"orientation_rad": float(psi_n), "cycles": int(final.cycle),
                           "centring_time_s": float(_stamp_s(final.header.stamp) - started),
                           "measured_eccentricity_m": float(final.eccentricity)})
            records.append(record)
            profiles.append(profile)
            last_stamp = (record["first_step"] + count) * period
            say(f"{where}: centred in {final.cycle} cycle(s) at {final.eccentricity * 1e6:.3f} um, one revolution "
                f"measured ({record['samples']} samples; true eccentricity {record['true_eccentricity_m'] * 1e6:.3f} "
                f"um)")
        run_wall_s = time.monotonic() - run_from
    report, result, truth = evaluate(np.array(profiles), psi, params, req.machine_kind)
    summary = dict(report)
    summary.update({
        "points": int(req.points), "signal": req.signal, "resampling": "bin means placed at their mean angle, "
        "interpolated linearly onto the M angles; pick-up response divided out per harmonic",
        "rpm": float(req.rpm), "seed": int(req.seed), "machine_kind": req.machine_kind,
        "per_orientation": records, "sim_time_s": float(last_stamp), "job_time_s": time.monotonic() - t0,
        "real_time_factor": float(last_stamp) / run_wall_s,
    })
    summary.update(files.summary())
    summary["files"] = [str(p) for p in write_profiles(run_dir, np.array(profiles), result, truth, model)]
    summary["plots"] = [str(p) for p in plot_separation(run_dir, result, truth, report)]
    if bag_dir is not None:
        summary["bag"] = str(bag_dir)
    return _json_safe(summary)


def _json_safe(value):
    """NaN / inf (an unknown truth, say) as None, so that the summary is strict JSON."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _hold_table(job, params, AxisReference, topics, qos) -> None:
    """Set both axes' references to the table's start (the centring point): the controllers hold it there
    while the first centring waits for the table to be still."""
    pubs = {a: job.node.create_publisher(AxisReference, topics.reference_topic(a), qos.LATCHED_QOS)
            for a in topics.AXES}
    job.wait_subscribed(list(pubs.values()))
    for a, pub in pubs.items():
        lo, hi = params.axes[a].working_range_m
        msg = AxisReference(position=0.5 * (lo + hi))
        msg.header.frame_id = a
        pub.publish(msg)
    job.session.spin(0.2)


def _set_pose(job, client, SetPartPose, offset, psi: float) -> None:
    from micropos_bringup.jobs.graph_job import JobError

    orientation, px, py = part_pose(offset, psi)
    future = client.call_async(SetPartPose.Request(orientation=orientation, offset_x=px, offset_y=py))
    if not job.spin_until(future.done, 10.0):
        raise JobError("the plant did not answer the set_part_pose request")
    if not future.result().success:
        raise JobError(f"the plant refused the part pose: {future.result().message}")


def _measure(job, collector: _Collector, req: SeparationRequest, where: str, count: int, response,
             attempts: int = 3) -> tuple[np.ndarray, dict]:
    """One revolution from the first sample after subscribing: resampled, the pick-up's response divided out;
    measured again (up to ``attempts`` times) when samples were lost and the revolution has a gap."""
    from micropos_bringup.jobs.graph_job import JobError
    from micropos_common import qos, topics
    from micropos_common.batches import per_item
    from micropos_msgs.msg import PickupEstimateBatch, PickupSampleBatch, PlantTruthBatch

    node = job.node
    kind, topic = ((PickupEstimateBatch, topics.PICKUP_ESTIMATE) if req.signal == "estimate"
                   else (PickupSampleBatch, topics.PICKUP_RAW))
    flush = collector.reporter.flush if collector.reporter is not None else None   # at every batch's end
    subs = [node.create_subscription(kind, topic, per_item(collector.on_signal, flush), qos.STREAM_QOS),
            node.create_subscription(PlantTruthBatch, topics.PLANT_TRUTH, per_item(collector.on_truth, flush),
                                     qos.STREAM_QOS)]
    why = ""
    try:
        for attempt in range(attempts):
            w = collector.window = _Window(count=count)
            if not job.spin_until(lambda w=w: w.complete, 600.0):
                raise JobError(f"{where}: the pick-up signal stopped (last step {w.last_seen})")
            job.spin_until(lambda w=w: len(w.truth_offset) >= w.count, 1.0)
            collector.window = None
            try:
                profile = divide_response(resample_revolution(w.angles, w.values, req.points), response)
            except ValueError as exc:
                why = str(exc)
                continue
            offsets = np.array(w.truth_offset) if w.truth_offset else np.full((1, 2), math.nan)
            xy = np.array(w.truth_xy) if w.truth_xy else np.full((1, 2), math.nan)
            return profile, {"first_step": int(w.first), "samples": len(w.values), "attempts": attempt + 1,
                             "truth_samples": len(w.truth_offset),
                             "true_eccentricity_m": float(np.hypot(*offsets.mean(axis=0))),
                             "table_motion_m": float(np.max(np.ptp(xy, axis=0)))}
    finally:
        collector.window = None
        if collector.reporter is not None:
            collector.reporter.withdraw()
        for sub in subs:
            node.destroy_subscription(sub)
    raise JobError(f"{where}: no complete revolution in {attempts} attempts: {why}")


# ---------------------------------------------------------------------------------- files and plots
def write_profiles(out_dir: Path, profiles: np.ndarray, result, truth, params) -> list[Path]:
    """``separation_profiles.csv`` (separated and true, per angle), ``separation_measured.csv`` (the N profiles)
    and ``part_profile.csv`` (R + separated form: input for ``micropos roundness``)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    theta = result.angles_rad
    true_part, true_spindle = truth
    sep = out_dir / "separation_profiles.csv"
    cols = np.column_stack([theta, result.part_form, result.spindle_error, result.unseparated,
                            np.fft.irfft(np.fft.rfft(true_part) * result.separable_mask, n=theta.size),
                            np.fft.irfft(np.fft.rfft(true_spindle) * result.separable_mask, n=theta.size)])
    np.savetxt(sep, cols, delimiter=",", fmt="%.12e", comments="",
               header="angle_rad,part_form_m,spindle_error_m,unseparated_m,true_part_form_m,true_spindle_error_m")
    meas = out_dir / "separation_measured.csv"
    names = ",".join(f"orientation_{i}_m" for i in range(profiles.shape[0]))
    np.savetxt(meas, np.column_stack([theta, profiles.T]), delimiter=",", fmt="%.12e", comments="",
               header=f"angle_rad,{names}")
    part = out_dir / "part_profile.csv"
    np.savetxt(part, np.column_stack([theta, params.part.radius_m + result.part_form]), delimiter=",",
               fmt="%.15e", comments="", header="angle_rad,radius_m")
    return [sep, meas, part]


def separation_figure(result, truth, report: dict):
    """The figure of :func:`plot_separation` (a matplotlib Figure): three panels against the spindle angle."""
    import matplotlib.pyplot as plt

    deg = np.degrees(result.angles_rad)
    mask = result.separable_mask
    true_part, true_spindle = (np.fft.irfft(np.fft.rfft(t) * mask, n=t.size) for t in truth)
    fig, axs = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for ax, sep, true, title, key in (
            (axs[0], result.part_form, true_part, "part form", "part_form_residual_m"),
            (axs[1], result.spindle_error, true_spindle, "spindle radial error motion", "spindle_error_residual_m")):
        ax.plot(deg, true * 1e9, "-", lw=2.0, color="0.7", label="true (separable harmonics)")
        ax.plot(deg, sep * 1e9, "-", lw=0.9, label="separated")
        ax.set_ylabel("nm")
        ax.set_title(f"{title}: residual RMS {report[key] * 1e9:.3f} nm")
        ax.legend(loc="upper right", fontsize=8)
    axs[2].plot(deg, result.unseparated * 1e9, "-", lw=0.9)
    axs[2].set_title(f"lost harmonics ({lost_harmonics_text(result.lost_harmonics)}): part + spindle together, "
                     "given to neither", fontsize=9)
    axs[2].set_ylabel("nm")
    axs[2].set_xlabel("spindle angle (deg)")
    fig.tight_layout()
    return fig


def plot_separation(out_dir: Path, result, truth, report: dict) -> list[Path]:
    """``separation_profiles.png``: separated and true part form, spindle error, and the lost harmonics."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    fig = separation_figure(result, truth, report)
    path = out_dir / "separation_profiles.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]

