"""Identification of the table: the manoeuvre through the graph (``run identify``) and the fit of a bag (``identify``).

``run_identify``: the plant and both controllers, each controller on the law ``identify``
(:mod:`micropos_control.excitation`), recorded to a bag. The job gives the first axis its centre (mid-travel) as a
set-point; the programme runs its ramps and pushes, open loop, never beyond the saturation, and ends at 0 V; then
the next axis. An axis without a set-point commands 0 V and its slide stays stuck. The job then fits the bag it
wrote, exactly as ``./micropos identify BAG`` would.

``identify_bag``: the axes' commands and readings from the bag (:mod:`micropos_bag.axis_streams`), over
the steps where the controller ran the law ``identify``, fitted by :func:`micropos_control.identification.
identify_axis` with the model's motor and drive values held fixed. A bag without the manoeuvre, or with it cut
short or with lost samples, is refused with the reason (:class:`~micropos_control.identification.
IdentificationError`, a ValueError).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from micropos_bringup.jobs.graph_job import GraphJob, JobError
from micropos_bringup.jobs.machine_files import MachineChoice, write_machine_files

MID_TRAVEL_M = 0.0025
#: the wall time a manoeuvre of 10 simulated seconds may take on a loaded machine (s)
AXIS_TIMEOUT_S = 300.0


@dataclass(frozen=True)
class IdentifyRequest:
    axes: tuple[str, ...] = ("x", "y")
    saturation_v: float = 2.5
    sensor: str = "lvdt"
    seed: int = 0
    machine: MachineChoice = MachineChoice()


def check_request(req: IdentifyRequest, params) -> None:
    """Raise ValueError naming the bad field."""
    if not req.axes or any(a not in ("x", "y") for a in req.axes) or len(set(req.axes)) != len(req.axes):
        raise ValueError(f"--axis must be x, y or both, got {req.axes!r}")
    for a in req.axes:
        da = params.axes[a].da_range_v
        if not math.isfinite(req.saturation_v) or not 0.5 <= req.saturation_v <= da:
            raise ValueError(f"--saturation-v {req.saturation_v} must be in [0.5, {da}] V")
    if req.sensor not in ("lvdt", "potentiometer"):
        raise ValueError(f"unknown sensor {req.sensor!r}")


IDENTIFY_NODES = ("plant", "deadbeat_x", "deadbeat_y")


def run_identify(req: IdentifyRequest, run_dir: Path, bag_dir: Path, progress=None, *,
                 external: tuple[str, ...] = (), live=None) -> dict:
    """The manoeuvre on each axis of ``req``, recorded to ``bag_dir``, then fitted (module docstring).

    ``external``: nodes that run elsewhere (a real table's driver in place of ``plant``, docs/IDENTIFICATION.md).
    """
    from diagnostic_msgs.msg import DiagnosticArray

    from micropos_common import qos, topics
    from micropos_msgs.msg import AxisReference, ControllerState

    files = write_machine_files(req.machine, Path(run_dir))
    check_request(req, files.model)
    controller = {"law": "identify", "saturation_v": req.saturation_v, "sensor": req.sensor,
                  **files.model_overrides()}
    overrides = {
        "plant": {"initial_x_m": MID_TRAVEL_M, "initial_y_m": MID_TRAVEL_M, "sensor": req.sensor, "seed": req.seed,
                  **files.plant_overrides()},
        "deadbeat_x": dict(controller), "deadbeat_y": dict(controller),
    }
    latest: dict[str, object] = {}
    law_faults: list[str] = []        # what the controllers put on /diagnostics as "law fault"

    def on_diagnostics(arr) -> None:
        law_faults.extend(st.message for st in arr.status if st.name.endswith("law fault") and st.level != b"\x00")
    t_start = time.monotonic()
    with GraphJob(IDENTIFY_NODES, overrides, run_dir, bag_dir, progress, external=tuple(external),
                  live=live) as job:
        node = job.node
        for a in topics.AXES:
            node.create_subscription(ControllerState, topics.controller_state_topic(a),
                                     lambda msg, a=a: latest.__setitem__(a, msg), qos.STREAM_QOS)
        node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diagnostics, qos.DIAGNOSTICS_QOS)
        refs = {a: node.create_publisher(AxisReference, topics.reference_topic(a), qos.LATCHED_QOS)
                for a in req.axes}
        job.wait_subscribed(list(refs.values()))
        job.start_plant(0)
        for a in req.axes:
            if progress:
                progress(f"axis {a}: ramps and pushes around {MID_TRAVEL_M * 1e3:g} mm at up to "
                         f"{req.saturation_v} V")
            msg = AxisReference(position=MID_TRAVEL_M)
            msg.header.frame_id = a
            refs[a].publish(msg)

            def finished(a=a) -> bool:
                st = latest.get(a)
                return st is not None and st.law == "identify" and st.mode in (ControllerState.MODE_HOLD,
                                                                               ControllerState.MODE_FAULT)

            if not job.spin_until(finished, AXIS_TIMEOUT_S):
                raise JobError(f"axis {a}: the identification manoeuvre did not end within {AXIS_TIMEOUT_S:g} s")
            st = latest[a]
            if st.mode == ControllerState.MODE_FAULT:
                job.spin_until(lambda: bool(law_faults), 5.0)    # the node's own word, on /diagnostics
                said = f" (/diagnostics: {law_faults[-1]})" if law_faults else ""
                raise JobError(f"axis {a}: {st.message}{said}")
            if progress:
                progress(f"axis {a}: manoeuvre done at step {st.step}")
    wall_s = time.monotonic() - t_start
    summary = identify_bag(bag_dir, files.model, req.axes)
    summary.update(files.summary())
    if "plant" in external:
        summary["plant"]["source"] = "the external plant (its own table)"
    summary["bag"] = str(bag_dir)
    summary["manoeuvre_wall_time_s"] = wall_s
    out = Path(run_dir) / "identified_model.yaml"
    write_model_file(out, yaml.safe_load(files.model_path.read_text(encoding="utf-8")), summary, str(bag_dir))
    summary["identified_model"] = str(out)
    return summary


def manoeuvre_window(streams) -> tuple[int, int]:
    """Steps ``[first, last]`` of the axis' manoeuvre: from the first step its controller ran the law ``identify``
    (not idle) to the first step it said it was done (HOLD) or had failed (FAULT); IdentificationError if it never
    ran it or the bag ends before it was done."""
    from micropos_control.identification import IdentificationError
    from micropos_control.interface import Mode

    running = [s for s, law, mode, _ in streams.states if law == "identify" and mode != Mode.IDLE]
    if not running:
        laws = sorted({law for _, law, _, _ in streams.states}) or ["no controller state at all"]
        raise IdentificationError(f"axis {streams.axis}: the bag holds no identification manoeuvre (its controller "
                                  f"ran {', '.join(laws)}); record one with ./micropos run identify")
    first = min(running)
    ends = [(s, mode, msg) for s, law, mode, msg in streams.states
            if law == "identify" and s >= first and mode in (Mode.HOLD, Mode.FAULT)]
    if not ends:
        raise IdentificationError(f"axis {streams.axis}: the bag ends inside the identification manoeuvre "
                                  f"(started at step {first}): it was cut short")
    last, mode, msg = min(ends)
    if mode == Mode.FAULT:
        raise IdentificationError(f"axis {streams.axis}: the manoeuvre failed at step {last}: {msg}")
    return first, last


def identify_bag(bag, model, axes=("x", "y")) -> dict:
    """Fit each of ``axes`` that the bag's manoeuvre covers; ``model`` (MachineParams) gives the held values.

    Returns ``{"axes": {axis: {NAME: {"value", "ci95"}}}, "held_fixed": [names], "held_fixed_values": {axis:
    {name: value}}, "fit_rms_m", "fit_rms_by_axis_m", "samples"}``. Raises BagError (unreadable bag) or
    IdentificationError (no manoeuvre, cut short or failed, lost samples, commands the plant did not apply).
    """
    from micropos_bag.axis_streams import read_axis_streams
    from micropos_control.identification import HELD_FIXED, IdentificationError, identify_axis

    results = {}
    every = read_axis_streams(bag, tuple(axes))
    for a in axes:
        streams = every[a]
        first, last = manoeuvre_window(streams)
        sel = (streams.steps >= first) & (streams.steps <= last)
        steps = streams.steps[sel]
        expected = last - first + 1
        if len(steps) != expected:
            raise IdentificationError(f"axis {a}: the bag lost {expected - len(steps)} of the {expected} steps of "
                                      "the manoeuvre (commands or readings): refit a complete recording")
        not_applied = [text for step, text in streams.plant_reports if step is None or first <= step <= last]
        if not_applied:
            raise IdentificationError(f"axis {a}: the plant did not apply every recorded command as sent during the "
                                      f"manoeuvre ({not_applied[0]}): the bag's commands are not what the table got")
        results[a] = identify_axis(a, streams.voltages[sel], streams.measured[sel], model.axes[a],
                                   model.sample_period_s)
    total = sum(r.samples for r in results.values())
    rms = math.sqrt(sum(r.fit_rms_m ** 2 * r.samples for r in results.values()) / total)
    return {"axes": {a: r.as_dict() for a, r in results.items()},
            "held_fixed": list(HELD_FIXED),
            "held_fixed_values": {a: r.held_fixed for a, r in results.items()},
            "fit_rms_m": rms,
            "fit_rms_by_axis_m": {a: r.fit_rms_m for a, r in results.items()},
            "samples": {a: r.samples for a, r in results.items()}}


def write_model_file(path: Path, model_tree: dict, result: dict, source: str) -> None:
    """Write the identified model (:func:`~micropos_control.identification.identified_model_tree`) with a header
    that says where it came from and each direction's friction."""
    lines = [f"# micropos model identified from {source} ({time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())})",
             "# by ./micropos identify: moving mass, viscous friction, static and Coulomb friction fitted per axis;",
             f"# held at the model's values (position data cannot separate them): {', '.join(result['held_fixed'])}.",
             f"# fit RMS {result['fit_rms_m'] * 1e9:.2f} nm."]
    for a, values in result["axes"].items():
        for kind in ("static", "coulomb"):
            pos, neg = values[f"{kind}_friction_positive_n"], values[f"{kind}_friction_negative_n"]
            differ = abs(pos["value"] - neg["value"]) > pos["ci95"] + neg["ci95"]
            lines.append(f"# axis {a} {kind} friction +{a} {pos['value']:.6g} N, -{a} {neg['value']:.6g} N"
                         + (" (they differ: the file holds their mean)" if differ else ""))
    from micropos_control.identification import identified_model_tree

    values = {a: {k: e["value"] for k, e in v.items()} for a, v in result["axes"].items()}
    text = "\n".join(lines) + "\n" + yaml.safe_dump(identified_model_tree(model_tree, values), sort_keys=False)
    Path(path).write_text(text)


def axis_table(result: dict, model: str = "") -> list[str]:
    """Human lines: each axis' values with their ci95, then the values held at the model's (``model``: where they
    came from, when to be shown)."""
    out = []
    for a, values in result["axes"].items():
        out.append(f"  axis {a} (fit RMS {result['fit_rms_by_axis_m'][a] * 1e9:.2f} nm over "
                   f"{result['samples'][a]} samples)")
        width = max(len(k) for k in values)
        for name, e in values.items():
            out.append(f"    {name:<{width}}  {e['value']:.6g} +- {e['ci95']:.2g}")
    where = f" ({model})" if model else ""
    out.append(f"  held at the model's values{where}: {', '.join(result['held_fixed'])}")
    return out
