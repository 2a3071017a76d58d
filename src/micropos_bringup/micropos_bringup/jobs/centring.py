"""Automatic centring through the whole graph: plant, two controllers, estimator, centring (and recorder).

The part is placed off-centre (``eccentricity_m`` on the table), the graph comes up, the plant
runs in lock-step until the centring node reports CENTRED or FAILED. The job reads what the
centring node believes (/centring/status) and what is true (/plant/truth), and the raw and
estimated pick-up signals for the estimator's figure and the plots. A recorded run takes the three 1 kHz
streams from its bag once the graph has stopped, and subscribes to none of them while it runs (each reader
costs the loop a delivery per step); a run without a bag collects them live, as a paced consumer.

``run_centring(..., external=("plant",))`` runs the job against a plant started elsewhere (another
host: docs/MULTI_HOST.md); :func:`centring_overrides` gives the parameters that plant must get.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from micropos_bringup.jobs.graph_job import GraphJob, JobError
from micropos_bringup.jobs.machine_files import MachineChoice, MachineFiles, write_machine_files

STATE_CENTRED, STATE_FAILED, STATE_PAUSED = 3, 4, 5   # micropos_msgs/CentringStatus
SETTLED_STEPS = 500  # the table counts as at rest for the estimator figure after 0.5 s with both slides stuck
TAIL_STEPS = 100     # a recorded run goes on this many steps past the final status before the graph stops
STREAM_TOPICS = ("/plant/truth", "/pickup/raw", "/pickup/estimate")


#: the default centring tolerance per table sensor (m). The default law holds each axis within its hold band of
#: where it believes the table is: 50 nm with the LVDT; with the potentiometer 0.16 um, 3 sigma of a mean of 144
#: readings, so the table rests up to 0.2 um per axis off its set-point (bench/hold_accuracy.py, the default plant
#: under the default model: vector error p90 167 nm, max 246 nm, within 0.1 um in 37 % of 60 fine moves). Below
#: that a potentiometer centring ends centred only by luck: the correction it asks for lies inside the band, and
#: the law holds still.
DEFAULT_TOLERANCE_M = {"lvdt": 1e-7, "potentiometer": 3e-7}


@dataclass(frozen=True)
class CentringRequest:
    eccentricity_m: tuple[float, float] = (3e-4, -2e-4)
    seed: int = 0
    machine_kind: str = "rotating-stylus"
    sensor: str = "lvdt"
    rpm: float = 6.0
    tolerance_m: float | None = None   # None: DEFAULT_TOLERANCE_M of the sensor
    max_cycles: int = 5
    timeout_sim_s: float = 300.0
    extra: dict = field(default_factory=dict)
    machine: MachineChoice = MachineChoice()   # the plant and the model (jobs/machine_files.py)

    def __post_init__(self):
        if self.tolerance_m is None and self.sensor in DEFAULT_TOLERANCE_M:
            object.__setattr__(self, "tolerance_m", DEFAULT_TOLERANCE_M[self.sensor])


def check_request(req: CentringRequest) -> None:
    for v in req.eccentricity_m:
        if not math.isfinite(v) or abs(v) > 2.4e-3:
            raise ValueError(f"--eccentricity-um {v * 1e6:g} must be finite and within +-2400 um "
                             "(the table can move 2.5 mm either way from mid-travel)")
    if req.machine_kind not in ("rotating-stylus", "rotating-table"):
        raise ValueError(f"--machine must be rotating-stylus or rotating-table, got {req.machine_kind!r}")
    if req.sensor not in DEFAULT_TOLERANCE_M:
        raise ValueError(f"--sensor must be lvdt or potentiometer, got {req.sensor!r}")
    tol = req.tolerance_m
    if not (isinstance(tol, float | int) and math.isfinite(tol) and 1e-9 <= tol <= 1e-3):
        shown = f"{tol * 1e6:g}" if isinstance(tol, float | int) else repr(tol)
        raise ValueError(f"--tolerance-um {shown} must be in [0.001, 1000]")
    if not math.isfinite(req.rpm) or not 0.1 <= req.rpm <= 60.0:
        raise ValueError(f"--rpm {req.rpm} must be in [0.1, 60]")
    if not 0 <= req.seed < 2**31:
        raise ValueError(f"--seed {req.seed} must be in [0, 2^31)")


class _Streams:
    """The job's view of the run: statuses, truth and the pick-up signals, as flat lists."""

    def __init__(self):
        self.status: list = []
        self.truth_step: list[int] = []
        self.truth_offset: list[tuple[float, float]] = []
        self.truth_xy: list[tuple[float, float]] = []
        self.truth_defl: dict[int, float] = {}
        self.still: set[int] = set()
        self._stuck_run = 0
        self.raw: dict[int, tuple[float, float, bool]] = {}
        self.est: dict[int, tuple[float, bool]] = {}
        self.last_raw = self.last_est = -1

    def on_truth(self, t) -> None:
        self.truth_step.append(t.step)
        self.truth_offset.append((t.part_offset_x, t.part_offset_y))
        self.truth_xy.append((t.x_position, t.y_position))
        self.truth_defl[t.step] = t.pickup_deflection
        self._stuck_run = self._stuck_run + 1 if (t.x_stuck and t.y_stuck) else 0
        if self._stuck_run > SETTLED_STEPS:
            self.still.add(t.step)

    def on_raw(self, m) -> None:
        self.raw[m.step] = (m.spindle_angle, m.deflection, m.over_range)
        self.last_raw = max(self.last_raw, m.step)

    def on_est(self, m) -> None:
        self.est[m.step] = (m.deflection, m.valid)
        self.last_est = max(self.last_est, m.step)

    def newest_complete(self) -> int:
        """The newest step up to which truth, raw and estimated samples have all arrived (-1 before any)."""
        return min(self.truth_step[-1], self.last_raw, self.last_est) if self.truth_step else -1

    def caught_up(self, step: int) -> bool:
        """Truth, raw and estimated pick-up samples have all arrived up to ``step``."""
        return bool(self.truth_step) and min(self.truth_step[-1], self.last_raw, self.last_est) >= step

    def finished(self) -> bool:
        return any(s.state in (STATE_CENTRED, STATE_FAILED) for s in self.status)


CENTRING_NODES = ("plant", "deadbeat_x", "deadbeat_y", "pickup_estimator", "centring")


def centring_overrides(req: CentringRequest, files: MachineFiles | None = None) -> dict[str, dict]:
    """Each node's parameter overrides for ``req`` (before the lock-step rule adds ``use_sim_time``); with
    ``files``, the plant's ``plant_file`` and the other nodes' ``model_file``."""
    check_request(req)
    ex, ey = req.eccentricity_m
    plant_file = files.plant_overrides() if files is not None else {}
    model_file = files.model_overrides() if files is not None else {}
    overrides = {
        "plant": {"part_offset_x_m": ex, "part_offset_y_m": ey, "seed": req.seed, "sensor": req.sensor,
                  "machine_kind": req.machine_kind, "spindle_rpm": req.rpm, **plant_file},
        "deadbeat_x": {"sensor": req.sensor, **model_file}, "deadbeat_y": {"sensor": req.sensor, **model_file},
        "pickup_estimator": {"spindle_rpm": req.rpm, **model_file},
        "centring": {"machine_kind": req.machine_kind, "tolerance_m": req.tolerance_m,
                     "max_cycles": req.max_cycles, "spindle_rpm": req.rpm, **model_file},
    }
    for name, extra in req.extra.items():
        overrides.setdefault(name, {}).update(extra)
    return overrides


def run_centring(req: CentringRequest, run_dir: Path, bag_dir: Path | None = None, progress=None, *,
                 external: tuple[str, ...] = (), on_job=None, live=None, streams_from_bag: bool = True) -> dict:
    """Centre the part through the graph; ``external`` names nodes of :data:`CENTRING_NODES` run elsewhere;
    ``on_job(job)`` is called once the graph is up, before the run starts (a benchmark's own subscriptions);
    ``live``: a :class:`~micropos_bringup.jobs.graph_job.LiveView` to serve the graph to Foxglove;
    ``streams_from_bag``: with a ``bag_dir``, read the 1 kHz streams from the bag after the run (False: collect
    them live as without a bag, to compare)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rosgraph_msgs.msg import Clock
    from std_srvs.srv import Trigger

    from micropos_common import qos, topics
    from micropos_common.batches import per_item
    from micropos_common.progress import ProgressReporter
    from micropos_control.compute_stats import COMPUTE_STATUS
    from micropos_msgs.msg import CentringStatus, PickupEstimateBatch, PickupSampleBatch, PlantTruthBatch

    unknown = [n for n in external if n not in CENTRING_NODES]
    if unknown:
        raise ValueError(f"external node(s) {', '.join(map(repr, unknown))} are not in the centring graph; "
                         f"it has {', '.join(CENTRING_NODES)}")
    files = write_machine_files(req.machine, Path(run_dir))
    overrides = centring_overrides(req, files)
    for name in external:
        # a node on another host reads its own files: this host's paths mean nothing there
        overrides[name].pop("plant_file" if name == "plant" else "model_file", None)
    nodes = CENTRING_NODES
    from_bag = bag_dir is not None and streams_from_bag
    s = _Streams()
    plant_step = [-1]       # the plant's newest step on /clock (every few steps), for a recorded run's tail
    seen_cycles: set[tuple[int, int]] = set()

    compute: dict[str, dict[str, str]] = {}
    compute_names = {f"deadbeat_{a}: {COMPUTE_STATUS}": a for a in topics.AXES}

    def on_diagnostics(arr) -> None:
        for st in arr.status:
            if st.name in compute_names:
                compute[compute_names[st.name]] = {kv.key: kv.value for kv in st.values}

    def on_status(msg) -> None:
        s.status.append(msg)
        if progress and (msg.cycle, msg.state) not in seen_cycles:
            seen_cycles.add((msg.cycle, msg.state))
            progress(msg.message)

    with GraphJob(nodes, overrides, run_dir, bag_dir, progress, external=tuple(external), live=live) as job:
        node = job.node
        # without a bag the job collects the 1 kHz streams for its summary and plots: it reports how far it has got,
        # so that the paced plant waits for it rather than its keep-last queues dropping samples on a busy machine
        reporter = None if from_bag else ProgressReporter(node)

        def collected(callback):
            def take(msg) -> None:
                callback(msg)
                step = s.newest_complete()
                if step >= 0:
                    reporter.taken(step)
            return take

        node.create_subscription(CentringStatus, topics.CENTRING_STATUS, on_status, qos.STATUS_QOS)
        node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diagnostics, qos.DIAGNOSTICS_QOS)
        node.create_subscription(Clock, topics.CLOCK, lambda m: plant_step.__setitem__(
            0, round((m.clock.sec + 1e-9 * m.clock.nanosec) / 1e-3)), qos.CLOCK_QOS)
        streams = [] if from_bag else [
            node.create_subscription(PlantTruthBatch, topics.PLANT_TRUTH,
                                     per_item(collected(s.on_truth), reporter.flush), qos.STREAM_QOS),
            node.create_subscription(PickupSampleBatch, topics.PICKUP_RAW,
                                     per_item(collected(s.on_raw), reporter.flush), qos.STREAM_QOS),
            node.create_subscription(PickupEstimateBatch, topics.PICKUP_ESTIMATE,
                                     per_item(collected(s.on_est), reporter.flush), qos.STREAM_QOS)]
        client = node.create_client(Trigger, topics.CENTRE_SERVICE)
        if not job.spin_until(client.service_is_ready, 20.0):
            raise JobError("the centring node's start service did not appear")
        if on_job is not None:
            on_job(job)
        # the centring starts before the plant's first step: it then waits from step 0 on, and a lock-step run
        # measures the same revolutions whatever the machine's load (started during the run, it would begin at
        # whatever step the plant had reached when the request came)
        future = client.call_async(Trigger.Request())
        if not job.spin_until(future.done, 10.0) or not future.result().success:
            raise JobError(f"the centring node did not start: {future.result().message if future.done() else ''}")
        job.start_plant(0, truth_readers=0 if from_bag else 1, inputs=streams)
        run_t0 = time.monotonic()
        period = 1e-3
        limit_steps = int(req.timeout_sim_s / period)
        job.spin_until(lambda: s.finished() or max(plant_step[0], s.truth_step[-1] if s.truth_step else -1)
                       > limit_steps, 3600.0)
        if not s.finished():
            raise JobError(f"centring did not finish within {req.timeout_sim_s:g} s of simulated time")
        run_wall_s = time.monotonic() - run_t0
        # the truth and the pick-up signal a little after the final status (the table is at rest), dated by the
        # status's stamp: on a loaded machine the job's 1 kHz subscriptions run behind the status (and drop what
        # is more than their depth behind), so what has arrived when the status does may end a revolution early
        final = next(m for m in s.status if m.state in (STATE_CENTRED, STATE_FAILED))
        final_step = round((final.header.stamp.sec + 1e-9 * final.header.stamp.nanosec) / period)
        if from_bag:
            # the recorder has the streams up to the final status and a little after once the plant is past it
            job.spin_until(lambda: plant_step[0] >= final_step + TAIL_STEPS, 30.0)
        else:
            job.spin_until(lambda: s.caught_up(final_step + 5), 30.0)
        # each controller reports its compute times once a second (wall): wait for a report of the whole run
        job.spin_until(lambda: all(int(compute.get(a, {}).get("steps", "0")) >= final_step for a in topics.AXES
                                   if f"deadbeat_{a}" not in external), 5.0)
    if from_bag:
        streams_from(bag_dir, s)
    summary = summarise(req, s, Path(run_dir), bag_dir, files.plant.pickup.gain)
    summary.update(files.summary())
    if "plant" in external:
        summary["plant"]["source"] = "the external plant's own plant_file"
    if set(external) - {"plant"}:
        summary["model"]["not_read_by"] = sorted(set(external) - {"plant"})   # external: their own model_file
    summary.update(law_compute_of_both(compute))
    summary["final_step"] = final_step          # the plant's step of the final status
    # simulated time of the run (start to final status) over the wall time it took
    summary["real_time_factor"] = final_step * period / run_wall_s if run_wall_s > 0 else math.nan
    return summary


def streams_from(bag_dir: Path, s: _Streams) -> None:
    """Fill ``s`` with the truth and the raw and estimated pick-up samples of a recorded run (micropos_bag's reader:
    the CDR the recorder kept, decoded by the schemas it stored)."""
    from micropos_bag.reader import BagError, BagReader, MessageDecoder

    take = {"/plant/truth": s.on_truth, "/pickup/raw": s.on_raw, "/pickup/estimate": s.on_est}
    try:
        with BagReader(bag_dir) as reader:
            present = [t for t in STREAM_TOPICS if t in {i.name for i in reader.topics}]
            decoder = MessageDecoder([reader.topic(t) for t in present])
            for m in reader.messages(present):
                for item in decoder.decode_items(m):   # a batch's per-step records, oldest first
                    take[m.topic](item)
    except BagError as exc:
        raise JobError(f"the run's bag {bag_dir} cannot be read back: {exc}") from exc


def law_compute_of_both(compute: dict[str, dict[str, str]]) -> dict:
    """The controllers' compute figures over the centring: ``law_compute_*`` of the worse axis (each the larger of
    the two), and ``law_compute_by_axis`` ``{axis: figures}`` (:func:`~micropos_bringup.jobs.step.compute_figures`)."""
    from micropos_bringup.jobs.step import compute_figures

    by_axis = {a: compute_figures(compute.get(a)) for a in ("x", "y")}
    out: dict = {}
    for key in by_axis["x"]:
        values = [f[key] for f in by_axis.values() if f[key] is not None]
        out[key] = max(values) if values else None
    out["law_compute_by_axis"] = by_axis
    return out


def summarise(req: CentringRequest, s: _Streams, run_dir: Path, bag_dir: Path | None,
              pickup_gain: float = 1.0) -> dict:
    """The run's figures. ``pickup_gain``: the plant's pick-up gain (the estimator's figure is against the noise-free
    reading ``gain x true deflection``: a gain error is no filter's to remove, and would hide its noise figure)."""
    final = next(m for m in s.status if m.state in (STATE_CENTRED, STATE_FAILED))
    offsets = np.array(s.truth_offset)
    # The estimator's figure is taken while the table is at rest (both slides stuck for SETTLED_STEPS), as when a
    # revolution is measured: during a table move, and for a few hundred ms after it, the surface runs away
    # faster than the filter's model of the spindle expects (its Q is sized for the spindle, not the table).
    steps = sorted(set(s.truth_defl) & set(s.raw) & set(s.est) & s.still)
    truth = pickup_gain * np.array([s.truth_defl[k] for k in steps])
    raw = np.array([s.raw[k][1] for k in steps])
    est = np.array([s.est[k][0] for k in steps])
    ok = np.array([s.est[k][1] and not s.raw[k][2] for k in steps], dtype=bool)
    if ok.any():
        ratio = float(np.sqrt(np.mean((est[ok] - truth[ok]) ** 2)) / np.sqrt(np.mean((raw[ok] - truth[ok]) ** 2)))
    else:
        ratio = math.nan
    out = {
        "initial_eccentricity_m": float(math.hypot(*offsets[0])) if len(offsets) else math.nan,
        "measured_final_eccentricity_m": float(final.eccentricity),
        "true_final_eccentricity_m": float(math.hypot(*offsets[-1])) if len(offsets) else math.nan,
        "cycles": int(final.cycle),
        "centred": bool(final.state == STATE_CENTRED),
        "sim_time_s": float(s.truth_step[-1] * 1e-3) if s.truth_step else 0.0,
        "estimator_rms_ratio": ratio,
        "max_estimator_lag_steps": max(int(m.max_estimator_lag_steps) for m in s.status),
        "pauses": sum(1 for m in s.status if m.state == STATE_PAUSED),
        "message": final.message,
        "machine_kind": req.machine_kind, "sensor": req.sensor, "seed": req.seed,
    }
    out["plots"] = [str(p) for p in plot_centring(s, run_dir, round(60.0 / (req.rpm * 1e-3)))]
    if bag_dir is not None:
        out["bag"] = str(bag_dir)
    return out


def plot_centring(s: _Streams, out_dir: Path, per_revolution: int) -> list[Path]:
    """Eccentricity per cycle, raw and estimated pick-up signal (first and last revolution), the table path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    for name, fig in centring_figures(s, per_revolution):
        paths.append(out_dir / name)
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths


def centring_figures(s: _Streams, per_revolution: int) -> list[tuple[str, object]]:
    """``[(file name, matplotlib Figure)]`` of :func:`plot_centring`, for the streams there are data for."""
    from micropos_bag.plot import eccentricity_figure, eccentricity_per_cycle

    out = []
    tolerance = next((m.tolerance for m in s.status if m.tolerance > 0), None)
    fig = eccentricity_figure(eccentricity_per_cycle([m.state for m in s.status], [m.eccentricity_x for m in s.status],
                                                     [m.eccentricity_y for m in s.status]), tolerance)
    if fig is not None:
        out.append(("centring_eccentricity.png", fig))
    fig = pickup_figure(s.raw, s.est, per_revolution)
    if fig is not None:
        out.append(("centring_pickup_signal.png", fig))
    if s.truth_xy:
        out.append(("centring_table_path.png", table_path_figure(s.truth_xy)))
    return out


def revolution_steps(steps, per_revolution: int) -> tuple[list[int], list[int]]:
    """The steps of ``steps`` (sorted) in the first and in the last revolution of the run: those less than one
    revolution (``per_revolution`` steps) after the first step, and after the last step less one revolution.
    By step number, not by count, so samples lost on the way do not stretch a "revolution" past 360 degrees."""
    if not steps:
        return [], []
    first = [k for k in steps if k < steps[0] + per_revolution]
    last = [k for k in steps if k > steps[-1] - per_revolution]
    return first, last


def pickup_figure(raw: dict, est: dict, per_revolution: int):
    """Raw and estimated pick-up signal over the spindle angle: the first revolution of the run (um) and the last
    one about its mean (nm). A revolution is ``per_revolution`` steps; a sample's angle is its step's place in
    it (the spindle turns at a constant speed), so samples lost on the way leave gaps and shift nothing. Each
    stream shows every sample it has; estimates the estimator marked invalid are left out. None without samples.
    """
    import matplotlib.pyplot as plt

    steps = sorted(set(raw) | set(est))
    if not steps:
        return None
    fig, axs = plt.subplots(2, 1, figsize=(8, 6))
    first, last = revolution_steps(steps, per_revolution)
    # first revolution in um (the eccentricity dominates); last one in nm about its mean (form and noise)
    for ax, chunk, title, scale, unit in ((axs[0], first, "first revolution", 1e6, "um"),
                                          (axs[1], last, "last revolution, about its mean", 1e9, "nm")):
        ks = np.arange(chunk[0], chunk[-1] + 1)           # every step of the revolution; NaN where none came
        values = np.array([raw[k][1] if k in raw else math.nan for k in ks])
        estimate = np.array([est[k][0] if k in est and est[k][1] else math.nan for k in ks])
        mean = 0.0
        if scale == 1e9:
            mean = float(np.nanmean(values)) if np.isfinite(values).any() else float(np.nanmean(estimate))
        ang = 360.0 * (ks - chunk[0]) / per_revolution
        ax.plot(ang, (values - mean) * scale, ".", ms=1, label="raw")
        ax.plot(ang, (estimate - mean) * scale, "-", lw=0.8, label="estimate")
        ax.set_ylabel(f"deflection ({unit})")
        ax.set_title(title)
    axs[1].set_xlabel("spindle angle from the revolution's first sample (deg)")
    axs[0].legend()
    fig.tight_layout()
    return fig


def table_path_figure(truth_xy):
    """The table's true path (mm) from start to end, equal scales."""
    import matplotlib.pyplot as plt

    xy = np.array(truth_xy) * 1e3
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot(xy[:, 0], xy[:, 1], "-")
    ax.plot(xy[0, 0], xy[0, 1], "go", label="start")
    ax.plot(xy[-1, 0], xy[-1, 1], "rx", label="end")
    ax.set_xlabel("table x (mm)")
    ax.set_ylabel("table y (mm)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend()
    fig.tight_layout()
    return fig
