"""The paper's step manoeuvre (its Figs. 3, 5 and 6) through the graph: plant and both controllers.

One axis moves from ``from_m`` to ``to_m``; the other holds still at mid-travel. The plant, the two
deadbeat_node processes (and the recorder with ``bag_dir``) run as separate processes in lock-step
mode; the job collects /plant/truth and both controller states and computes the figures with the
same pure function the core simulation uses (:func:`micropos_control.metrics.step_metrics`).

It also reports the moving axis' controller's own compute time per step (``law_compute_p50_s``,
``law_compute_p99_s``, ``law_compute_max_s``, ``law_compute_steps``: the ``deadbeat_<axis>: law compute`` status
the node puts on /diagnostics, from the start of its feedback callback to the command handed to ``publish``; and
``law_compute_cpu_*_s``, the same span in the thread's CPU time, without the waits for a core) and
``real_time_factor``, the simulated time of the run over its wall time (from the plant's start to its last step).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from micropos_bringup.jobs.graph_job import GraphJob, JobError
from micropos_bringup.jobs.machine_files import MachineChoice, write_machine_files

MID_TRAVEL_M = 0.0025


@dataclass(frozen=True)
class StepRequest:
    axis: str = "x"
    from_m: float = 0.005
    to_m: float = 0.0
    saturation_v: float = 2.5
    controller: str = "deadbeat"
    sensor: str = "lvdt"
    duration_s: float = 2.0
    seed: int = 0
    machine: MachineChoice = MachineChoice()   # the plant and the model (jobs/machine_files.py)


def check_request(req: StepRequest, params) -> None:
    """Raise ValueError naming the bad field: NaN, out of travel, unknown axis, bad saturation..."""
    if req.axis not in ("x", "y"):
        raise ValueError(f"--axis must be x or y, got {req.axis!r}")
    axis = params.axes[req.axis]
    lo, hi = axis.working_range_m
    for name, v in (("--from-mm", req.from_m), ("--to-mm", req.to_m)):
        if not math.isfinite(v) or not lo <= v <= hi:
            raise ValueError(f"{name} {v * 1e3:g} is outside the working range [{lo * 1e3:g}, {hi * 1e3:g}] mm")
    if req.from_m == req.to_m:
        raise ValueError("--from-mm and --to-mm are equal: nothing to move")
    if not math.isfinite(req.saturation_v) or not 0.1 <= req.saturation_v <= axis.da_range_v:
        raise ValueError(f"--saturation-v {req.saturation_v} must be in [0.1, {axis.da_range_v}] V")
    if not math.isfinite(req.duration_s) or not 0.1 <= req.duration_s <= 600.0:
        raise ValueError(f"--duration-s {req.duration_s} must be in [0.1, 600] s")


def run_step(req: StepRequest, run_dir: Path, bag_dir: Path | None = None, progress=None, *, live=None) -> dict:
    from diagnostic_msgs.msg import DiagnosticArray

    from micropos_common import qos, topics
    from micropos_common.batches import per_item
    from micropos_common.progress import ProgressReporter
    from micropos_control.compute_stats import COMPUTE_STATUS
    from micropos_msgs.msg import AxisReference, ControllerState, PlantTruthBatch

    files = write_machine_files(req.machine, Path(run_dir))
    check_request(req, files.model)
    params = files.plant   # the truth: the figures and the LP bound are the simulated table's
    other = "y" if req.axis == "x" else "x"
    initial = {req.axis: req.from_m, other: MID_TRAVEL_M}
    steps = round(req.duration_s / params.sample_period_s)
    controller = {"law": req.controller, "saturation_v": req.saturation_v, "sensor": req.sensor,
                  **files.model_overrides()}
    overrides = {
        "plant": {"initial_x_m": initial["x"], "initial_y_m": initial["y"], "sensor": req.sensor, "seed": req.seed,
                  **files.plant_overrides()},
        "deadbeat_x": dict(controller), "deadbeat_y": dict(controller),
    }
    truth: list = []
    states: dict[str, list] = {"x": [], "y": []}
    compute: dict[str, dict[str, str]] = {}
    compute_name = f"deadbeat_{req.axis}: {COMPUTE_STATUS}"

    def on_diagnostics(arr) -> None:
        for st in arr.status:
            if st.name == compute_name:
                compute[req.axis] = {kv.key: kv.value for kv in st.values}

    with GraphJob(("plant", "deadbeat_x", "deadbeat_y"), overrides, run_dir, bag_dir, progress, live=live) as job:
        node = job.node
        # the job needs every truth sample: it reports how far it has got, and the paced plant waits for it
        reporter = ProgressReporter(node)

        def on_truth(msg) -> None:
            truth.append(msg)
            reporter.taken(msg.step)

        truth_sub = node.create_subscription(PlantTruthBatch, topics.PLANT_TRUTH, per_item(on_truth, reporter.flush),
                                             qos.STREAM_QOS)
        node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diagnostics, qos.DIAGNOSTICS_QOS)
        for a in topics.AXES:
            node.create_subscription(ControllerState, topics.controller_state_topic(a), states[a].append,
                                     qos.STREAM_QOS)
        refs = {a: node.create_publisher(AxisReference, topics.reference_topic(a), qos.LATCHED_QOS)
                for a in topics.AXES}
        job.wait_subscribed(list(refs.values()))
        # matched at the DDS level (not only seen on the graph): step 0's truth goes out with the start
        if not job.spin_until(lambda: truth_sub.get_publisher_count() > 0, 20.0):
            raise JobError("no /plant/truth publisher")
        targets = {req.axis: req.to_m, other: MID_TRAVEL_M}
        for a, pub in refs.items():
            msg = AxisReference(position=targets[a])
            msg.header.frame_id = a
            pub.publish(msg)
        for pub in refs.values():
            if not pub.wait_for_all_acked(timeout=_duration(5.0)):
                raise JobError("the controllers did not acknowledge their set-points")
        t_start = time.monotonic()
        job.start_plant(steps, truth_readers=1)
        if progress:
            progress(f"moving {req.axis} from {req.from_m * 1e3:g} mm to {req.to_m * 1e3:g} mm with "
                     f"{req.controller} at {req.saturation_v} V ({steps} steps)")
        if not job.spin_until(lambda: bool(truth) and truth[-1].step >= steps, 60.0 + 5 * req.duration_s):
            raise JobError(f"the run did not finish: {len(truth)} of {steps + 1} truth samples")
        wall_s = time.monotonic() - t_start
        job.spin_until(lambda: all(len(states[a]) >= steps for a in topics.AXES), 5.0)
        # the controller reports its compute times once a second (wall): wait for the report of the whole run
        job.spin_until(lambda: int(compute.get(req.axis, {}).get("steps", "0")) >= steps, 5.0)
    summary = summarise(req, params, truth, states)
    summary.update(files.summary())
    summary.update(compute_figures(compute.get(req.axis)))
    summary["real_time_factor"] = steps * params.sample_period_s / wall_s
    summary["plots"] = [str(p) for p in plot_step(req, truth, Path(run_dir), summary)]
    if bag_dir is not None:
        summary["bag"] = str(bag_dir)
    return summary


def compute_figures(values: dict[str, str] | None) -> dict:
    """``law_compute_{p50,p99,max}_s``, ``law_compute_steps`` and ``law_compute_cpu_{p50,p99,max}_s`` (the same span
    in the controller thread's CPU time) from the status' values (None when none came)."""
    out: dict = {"law_compute_p50_s": None, "law_compute_p99_s": None, "law_compute_max_s": None,
                 "law_compute_steps": 0, "law_compute_cpu_p50_s": None, "law_compute_cpu_p99_s": None,
                 "law_compute_cpu_max_s": None}
    if values:
        for key in ("p50_s", "p99_s", "max_s", "cpu_p50_s", "cpu_p99_s", "cpu_max_s"):
            if key in values:
                out[f"law_compute_{key}"] = float(values[key])
        out["law_compute_steps"] = int(values.get("steps", "0"))
    return out


def _duration(seconds: float):
    from rclpy.duration import Duration

    return Duration(seconds=seconds)


def truth_arrays(truth, axis: str) -> dict[str, np.ndarray]:
    other = "y" if axis == "x" else "x"
    rows = sorted(truth, key=lambda t: t.step)
    return {
        "step": np.array([t.step for t in rows]),
        "t": np.array([t.header.stamp.sec + 1e-9 * t.header.stamp.nanosec for t in rows]),
        "pos": np.array([getattr(t, f"{axis}_position") for t in rows]),
        "volt": np.array([getattr(t, f"{axis}_voltage") for t in rows]),
        "other": np.array([getattr(t, f"{other}_position") for t in rows]),
        "other_volt": np.array([getattr(t, f"{other}_voltage") for t in rows]),
    }


def summarise(req: StepRequest, params, truth, states) -> dict:
    from micropos_control.discretise import discretise
    from micropos_control.metrics import step_metrics
    from micropos_control.min_time import min_time_bound

    data = truth_arrays(truth, req.axis)
    if len(data["step"]) and not np.array_equal(data["step"], np.arange(data["step"][0], data["step"][-1] + 1)):
        raise JobError("the truth stream has gaps: steps were lost")
    axis = params.axes[req.axis]
    model = discretise(axis, params.sample_period_s)
    bound = min_time_bound(model, abs(req.to_m - req.from_m), req.saturation_v, axis.coulomb_friction_n)
    # voltage applied during step k is truth[k+1].voltage; align it with the position at the start of the step
    metrics = step_metrics(times=data["t"][:-1], true_positions=data["pos"][:-1], voltages=data["volt"][1:],
                           target=req.to_m, saturation=req.saturation_v, other_axis_positions=data["other"][:-1])
    out = {"axis": req.axis, "from_m": req.from_m, "to_m": req.to_m, "controller": req.controller,
           "saturation_v": req.saturation_v, "sensor": req.sensor, "steps": int(len(data["step"]) - 1)}
    out.update(metrics)
    out["min_time_bound_s"] = bound.time_s
    st = sorted(states[req.axis], key=lambda s: s.step)
    out["max_abs_command_v"] = max((abs(s.voltage_applied) for s in st), default=0.0)
    return out


#: half height of the settling zoom (um), as the paper's Fig. 5; wider when the plotted error needs it
ZOOM_HALF_UM = 5.0


def settling_zoom_figure(t: np.ndarray, pos: np.ndarray, target: float, settle_s: float | None):
    """The settling zone: error (um) against time (s), from where the error stays within +-5 um for good to 0.4 s
    after settling; for a run that never settles, the whole run with the height its error needs. Every point it
    plots lies inside its axes. ``t``, ``pos`` (N,) s and m; ``target`` m; ``settle_s`` s or None."""
    import matplotlib.pyplot as plt

    err = (np.asarray(pos) - target) * 1e6
    t = np.asarray(t)
    settled = settle_s is not None and math.isfinite(settle_s)
    beyond = np.nonzero(np.abs(err) > ZOOM_HALF_UM)[0] if settled else np.array([], dtype=int)
    start = min(int(beyond[-1]) + 1 if beyond.size else 0, len(t) - 1)
    t_from = float(t[start])
    t_to = min(float(t[-1]), max(t_from, settle_s) + 0.4) if settled else float(t[-1])
    t_to = t_to if t_to > t_from else t_from + 1e-3
    sel = (t >= t_from) & (t <= t_to)
    half = max(ZOOM_HALF_UM, 1.05 * float(np.max(np.abs(err[sel])))) if sel.any() else ZOOM_HALF_UM
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t[sel], err[sel])
    ax.axhspan(-1, 1, color="g", alpha=0.15, label="+-1 um")
    if settled:
        ax.axvline(settle_s, color="k", lw=0.5, ls=":", label=f"settled {settle_s * 1e3:.0f} ms")
    ax.set_xlim(t_from, t_to)
    ax.set_ylim(-half, half)
    ax.set_ylabel("error (um)")
    ax.set_xlabel("simulated time (s)")
    ax.legend(loc="upper right")
    fig.tight_layout()
    return fig


def plot_step(req: StepRequest, truth, out_dir: Path, metrics: dict) -> list[Path]:
    """PNG plots like the paper's Figs. 3, 5 and 6: displacement, a zoom of the settling zone, the other axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = truth_arrays(truth, req.axis)
    t, pos = data["t"], data["pos"]
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    fig, axs = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    axs[0].plot(t, pos * 1e3)
    axs[0].axhline(req.to_m * 1e3, color="k", lw=0.5)
    axs[0].set_ylabel(f"{req.axis} position (mm)")
    axs[0].set_title(f"{req.controller}, {req.saturation_v} V, {req.sensor}: {req.from_m * 1e3:g} -> "
                     f"{req.to_m * 1e3:g} mm")
    axs[1].step(t, data["volt"], where="pre")
    for s in (req.saturation_v, -req.saturation_v):
        axs[1].axhline(s, color="r", lw=0.5, ls="--")
    axs[1].set_ylabel("DA voltage (V)")
    axs[1].set_xlabel("simulated time (s)")
    fig.tight_layout()
    paths.append(out_dir / "step_displacement.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig = settling_zoom_figure(t, pos, req.to_m, metrics.get("settle_time_s"))
    paths.append(out_dir / "step_settling_zoom.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, (data["other"] - data["other"][0]) * 1e9)
    other = "y" if req.axis == "x" else "x"
    ax.set_ylabel(f"{other} displacement (nm)")
    ax.set_xlabel("simulated time (s)")
    ax.set_title(f"the other axis ({other}) while {req.axis} moves")
    fig.tight_layout()
    paths.append(out_dir / "step_other_axis.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths
