"""``micropos run <job>``: run a job on the graph as separate processes.

Jobs: ``step`` (the paper's manoeuvre), ``centring`` and ``separation`` (with the issues that
bring them). Humans get a progress line per phase and a table; ``--json`` prints one JSON object.
Exit status: 0 done, 1 the job failed (a node died, a timeout), 2 bad arguments.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from micropos_bringup.cli.live_cmd import add_live_options, live_view
from micropos_bringup.jobs.machine_files import add_machine_options, machine_choice


def default_run_dir(job: str, given: str | None = None) -> Path:
    """``runs/<job>-<UTC time>`` under the current directory unless a directory is given."""
    path = Path(given) if given else Path("runs") / f"{job}-{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}"
    path.mkdir(parents=True, exist_ok=True)
    return path


def _mm(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"not a finite number: {text}")
    return value * 1e-3


def add_parser(sub) -> None:
    p = sub.add_parser("run", help="run a job on the graph (step, centring, separation, identify)")
    jobs = p.add_subparsers(dest="job", metavar="JOB")
    s = jobs.add_parser("step", help="the paper's step manoeuvre (Figs. 3, 5, 6) through plant and controllers")
    s.add_argument("--axis", choices=("x", "y"), default="x")
    s.add_argument("--from-mm", type=float, default=5.0)
    s.add_argument("--to-mm", type=float, default=0.0)
    s.add_argument("--saturation-v", type=float, default=2.5)
    s.add_argument("--controller", choices=("deadbeat", "deadbeat_lp", "classic", "pid", "ptos"), default="deadbeat",
                   help="control law (deadbeat: braking surface, the default; deadbeat_lp: the LP reference law)")
    s.add_argument("--sensor", choices=("lvdt", "pot", "potentiometer"), default="lvdt")
    s.add_argument("--duration-s", type=float, default=2.0, help="simulated time to run (s)")
    s.add_argument("--seed", type=int, default=0)
    add_machine_options(s)
    s.add_argument("--bag", default=None, help="record the run into this bag directory")
    s.add_argument("--out", default=None, help="run folder for logs and plots (default runs/step-<time>)")
    s.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    add_live_options(s)
    s.set_defaults(func=run_step_cmd)
    c = jobs.add_parser("centring", help="automatic centring through the whole graph")
    c.add_argument("--eccentricity-um", default="300,-200", help="initial part-centre offset X,Y (um)")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--machine", choices=("rotating-stylus", "rotating-table"), default="rotating-stylus")
    c.add_argument("--sensor", choices=("lvdt", "pot", "potentiometer"), default="lvdt")
    c.add_argument("--rpm", type=float, default=10.0, help="spindle speed (rpm)")
    c.add_argument("--tolerance-um", type=float, default=None,
                   help="centred below this measured eccentricity (um; default 0.1 with the LVDT, 0.3 with the "
                        "potentiometer, which holds the table only to about 0.2 um)")
    c.add_argument("--max-cycles", type=int, default=5)
    add_machine_options(c)
    c.add_argument("--bag", default=None, help="record the run into this bag directory")
    c.add_argument("--out", default=None, help="run folder for logs and plots (default runs/centring-<time>)")
    c.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    c.add_argument("--external-nodes", default="", metavar="NAME[,NAME]",
                   help="nodes that run on another host (e.g. plant): not started here, waited for on the graph; "
                        "the job prints the 'micropos node' command that starts each (docs/MULTI_HOST.md)")
    c.add_argument("--replay", default=None, metavar="BAG",
                   help="re-run the estimator and the centring on a recorded run's /pickup/raw (no plant, no "
                        "controllers) and compare their decisions per revolution with the recorded ones")
    c.add_argument("-p", "--param", action="append", default=[], metavar="NODE.KEY:=VALUE", dest="params",
                   help="with --replay: change a replayed node's parameter, e.g. -p pickup_estimator.preset:=paper")
    add_live_options(c)
    c.set_defaults(func=run_centring_cmd)
    e = jobs.add_parser("separation", help="multi-orientation error separation: part form vs spindle error",
                        description="For each of N orientations the part is re-oriented, re-centred and one "
                                    "revolution measured; the N profiles separate the spindle's radial error "
                                    "motion from the part's form. Harmonics that are multiples of N cannot be "
                                    "separated and go to neither. Defaults: micropos_bringup/config/separation.yaml.")
    e.add_argument("--orientations", type=int, default=None, help="number N of orientations, 360/N deg apart "
                                                                  "(default 12)")
    e.add_argument("--seed", type=int, default=None)
    e.add_argument("--rpm", type=float, default=None, help="spindle speed (rpm, default 30)")
    e.add_argument("--points", type=int, default=None, help="equally spaced angles per profile (default 360)")
    e.add_argument("--signal", choices=("estimate", "raw"), default=None,
                   help="measure /pickup/estimate (default) or /pickup/raw")
    e.add_argument("--machine", choices=("rotating-stylus", "rotating-table"), default=None)
    e.add_argument("--tolerance-um", type=float, default=None, help="re-centring tolerance (um, default 0.1)")
    add_machine_options(e)
    e.add_argument("--config", default=None, help="the job's defaults file (default config/separation.yaml)")
    e.add_argument("--bag", default=None, help="record the run into this bag directory")
    e.add_argument("--out", default=None, help="run folder for logs, profiles and plots "
                                               "(default runs/separation-<time>)")
    e.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    add_live_options(e)
    e.set_defaults(func=run_separation_cmd)
    i = jobs.add_parser("identify", help="the identification manoeuvre through the graph, recorded and fitted",
                        description="Each axis in turn runs ramps and pushes around mid-travel (law identify: open "
                                    "loop, never beyond the saturation, at most 10 simulated s per axis); the run is "
                                    "recorded and fitted as './micropos identify BAG' does, and the identified model "
                                    "is written to the run folder (identified_model.yaml).")
    i.add_argument("--axis", choices=("x", "y", "both"), default="both")
    i.add_argument("--saturation-v", type=float, default=2.5)
    i.add_argument("--sensor", choices=("lvdt", "pot", "potentiometer"), default="lvdt")
    i.add_argument("--seed", type=int, default=0)
    add_machine_options(i)
    i.add_argument("--bag", default=None, help="record into this bag directory (default <run folder>/bag)")
    i.add_argument("--out", default=None, help="run folder (default runs/identify-<time>)")
    i.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    i.add_argument("--external-nodes", default="", metavar="NAME[,NAME]",
                   help="nodes that run elsewhere, e.g. plant: a real table's driver (docs/IDENTIFICATION.md)")
    add_live_options(i)
    i.set_defaults(func=run_identify_cmd)
    p.set_defaults(func=lambda args: (p.print_help(sys.stderr), 2)[1])


def _say(args):
    def progress(text: str) -> None:
        print(f"micropos run {args.job}: {text}", file=sys.stderr if args.json else sys.stdout, flush=True)

    return progress


def _print_table(summary: dict, keys) -> None:
    width = max(len(k) for k in keys)
    for k in keys:
        v = summary.get(k)
        if isinstance(v, float):
            text = f"{v:.6g}"
        else:
            text = str(v)
        print(f"  {k:<{width}}  {text}")


def _print_machine(summary: dict) -> None:
    """The plant and the model the run used (docs/UNCERTAINTY.md)."""
    for role in ("plant", "model"):
        if isinstance(summary.get(role), dict):
            print(f"  {role}: {summary[role]['source']}")


def _execute(name: str, job, run_dir: Path, write_summary: bool = True) -> dict | None:
    """Run ``job()`` (a job of :mod:`micropos_bringup.jobs`), add its wall time and run folder, keep summary.json.

    Returns None (after saying why on stderr) when a node failed, the graph did not come up or the job stopped.
    """
    from micropos_bringup.jobs.graph_job import JobError
    from micropos_bringup.runner import GraphNotReady, NodeFailed

    t0 = time.monotonic()
    try:
        summary = job()
    except (JobError, NodeFailed, GraphNotReady) as exc:
        print(f"{name}: failed: {exc}", file=sys.stderr)
        return None
    summary["wall_time_s"] = time.monotonic() - t0
    summary["run_dir"] = str(run_dir)
    if write_summary:
        (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


STEP_KEYS = ("settle_time_s", "min_time_bound_s", "overshoot_m", "final_error_m", "saturated_fraction_at_rest",
             "rms_voltage_at_rest_v", "other_axis_peak_disturbance_m", "law_compute_p50_s", "law_compute_p99_s",
             "law_compute_max_s", "real_time_factor")


def run_step_cmd(args) -> int:
    from micropos_bringup.jobs.step import StepRequest, run_step

    sensor = "potentiometer" if args.sensor in ("pot", "potentiometer") else "lvdt"
    try:
        machine = machine_choice(args)
        req = StepRequest(axis=args.axis, from_m=_mm(str(args.from_mm)), to_m=_mm(str(args.to_mm)),
                          saturation_v=args.saturation_v, controller=args.controller, sensor=sensor,
                          duration_s=args.duration_s, seed=args.seed, machine=machine)
        from micropos_bringup.jobs.step import check_request
        from micropos_plant.params import load_model

        check_request(req, load_model(machine.model_file))
        live = live_view(args)
    except ValueError as exc:
        print(f"micropos run step: {exc}", file=sys.stderr)
        return 2
    run_dir = default_run_dir("step", args.out)
    bag = Path(args.bag) if args.bag else None
    summary = _execute("micropos run step", lambda: run_step(req, run_dir, bag, _say(args), live=live), run_dir)
    if summary is None:
        return 1
    if args.json:
        print(json.dumps(summary))
    else:
        print("micropos run step: done")
        _print_table(summary, (*STEP_KEYS, "wall_time_s"))
        _print_machine(summary)
        print(f"  plots: {', '.join(summary['plots'])}")
        if bag:
            print(f"  bag: {bag}")
    return 0


CENTRING_KEYS = ("initial_eccentricity_m", "measured_final_eccentricity_m", "true_final_eccentricity_m", "cycles",
                 "sim_time_s", "wall_time_s", "real_time_factor", "max_estimator_lag_steps", "estimator_rms_ratio")


def parse_pair_um(text: str, option: str = "--eccentricity-um") -> tuple[float, float]:
    """``"X,Y"`` (um, either sign) as ``(x, y)`` in m; ValueError naming ``option`` for anything else."""
    parts = text.split(",")
    try:
        values = [float(v) for v in parts]
    except ValueError:
        values = []
    if len(parts) != 2 or len(values) != 2 or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{option} wants X,Y: two finite numbers in um, e.g. -310.25,1702.75; got {text!r}")
    return values[0] * 1e-6, values[1] * 1e-6


def centring_request(args):
    from micropos_bringup.jobs.centring import CentringRequest, check_request

    sensor = "potentiometer" if args.sensor in ("pot", "potentiometer") else "lvdt"
    tol = None if args.tolerance_um is None else args.tolerance_um * 1e-6
    if not 1 <= args.max_cycles <= 100:
        raise ValueError(f"--max-cycles {args.max_cycles} must be in [1, 100]")
    req = CentringRequest(eccentricity_m=parse_pair_um(args.eccentricity_um), seed=args.seed,
                          machine_kind=args.machine, sensor=sensor, rpm=args.rpm, tolerance_m=tol,
                          max_cycles=args.max_cycles, machine=machine_choice(args))
    check_request(req)
    return req


def parse_external_nodes(text: str, graph_nodes: tuple[str, ...] | None = None,
                         job: str = "centring") -> tuple[str, ...]:
    """``--external-nodes plant,centring`` -> ("plant", "centring"); each must be a node of the job's graph
    (``graph_nodes``, default the centring's)."""
    from micropos_bringup.jobs.centring import CENTRING_NODES

    graph_nodes = CENTRING_NODES if graph_nodes is None else graph_nodes
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    unknown = [n for n in names if n not in graph_nodes]
    if unknown:
        raise ValueError(f"--external-nodes: {', '.join(map(repr, unknown))} not in the {job} graph; "
                         f"it has {', '.join(graph_nodes)}")
    if len(set(names)) != len(names):
        raise ValueError(f"--external-nodes names a node twice: {text!r}")
    return names


def run_centring_cmd(args) -> int:
    if args.replay is not None:
        return run_replay_cmd(args)
    if args.params:
        print("micropos run centring: -p changes a replayed node's parameter: it goes with --replay BAG",
              file=sys.stderr)
        return 2
    try:
        req = centring_request(args)
        external = parse_external_nodes(args.external_nodes)
        live = live_view(args)
    except ValueError as exc:
        print(f"micropos run centring: {exc}", file=sys.stderr)
        return 2
    run_dir = default_run_dir("centring", args.out)
    return centring_and_report(req, run_dir, Path(args.bag) if args.bag else None, args.json, "run centring",
                               external=external, live=live)


def centring_and_report(req, run_dir: Path, bag: Path | None, as_json: bool, name: str,
                        external: tuple[str, ...] = (), live=None) -> int:
    from micropos_bringup.jobs.centring import run_centring

    def progress(text: str) -> None:
        print(f"micropos {name}: {text}", file=sys.stderr if as_json else sys.stdout, flush=True)

    summary = _execute(f"micropos {name}",
                       lambda: run_centring(req, run_dir, bag, progress, external=external, live=live), run_dir)
    if summary is None:
        return 1
    if as_json:
        print(json.dumps(summary))
    else:
        print(f"micropos {name}: {'CENTRED' if summary['centred'] else 'NOT centred'}: {summary['message']}")
        _print_table(summary, CENTRING_KEYS)
        _print_machine(summary)
        print(f"  summary: {run_dir / 'summary.json'}")
        print(f"  plots: {', '.join(summary['plots'])}")
        if bag:
            print(f"  bag: {bag}")
    return 0 if summary["centred"] else 1


def parse_node_params(items: list[str]) -> dict[str, dict]:
    """``["pickup_estimator.preset:=paper"]`` -> ``{"pickup_estimator": {"preset": "paper"}}``; ValueError."""
    from micropos_bringup.cli.node_cmd import parse_overrides

    out: dict[str, dict] = {}
    for item in items:
        node, dot, rest = item.partition(".")
        if not dot or not node or ":=" not in rest:
            raise ValueError(f"-p {item!r}: expected NODE.KEY:=VALUE, e.g. pickup_estimator.preset:=paper")
        out.setdefault(node, {}).update(parse_overrides([rest]))
    return out


def run_replay_cmd(args) -> int:
    from micropos_bringup.jobs.replay import ReplayError, run_centring_replay

    name = "micropos run centring --replay"
    try:
        overrides = parse_node_params(args.params)
    except ValueError as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        return 2
    run_dir = default_run_dir("replay", args.out)

    def progress(text: str) -> None:
        print(f"{name}: {text}", file=sys.stderr if args.json else sys.stdout, flush=True)

    try:
        summary = _execute(name, lambda: run_centring_replay(Path(args.replay), run_dir, overrides, progress), run_dir)
    except ReplayError as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        return 2
    if summary is None:
        return 1
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"{name}: {len(summary['cycles'])} revolution(s) measured; replayed vs recorded eccentricity:")
    for row in summary["cycles"]:
        rep = row.get("eccentricity_m")
        rec = row.get("recorded_eccentricity_m")
        diff = row.get("difference_m")
        print(f"  revolution {row['revolution']}: replayed {'-' if rep is None else f'{rep * 1e6:.4f} um'}, recorded "
              f"{'-' if rec is None else f'{rec * 1e6:.4f} um'}, difference "
              f"{'-' if diff is None else f'{diff * 1e9:+.3f} nm'}")
    print(f"  summary: {run_dir / 'summary.json'}")
    return 0


SEPARATION_KEYS = ("orientations", "part_form_residual_m", "part_goal_m", "spindle_error_residual_m", "spindle_goal_m",
                   "part_ront_m", "spindle_error_ront_m", "unseparated_ront_m", "sim_time_s", "wall_time_s",
                   "real_time_factor")


def run_separation_cmd(args) -> int:
    from micropos_bringup.jobs.separation import load_request, lost_harmonics_text, run_separation

    name = "micropos run separation"
    try:
        tol = None if args.tolerance_um is None else args.tolerance_um * 1e-6
        req = load_request(args.config, orientations=args.orientations, seed=args.seed, rpm=args.rpm,
                           points=args.points, signal=args.signal, machine_kind=args.machine, tolerance_m=tol,
                           machine=machine_choice(args))
        live = live_view(args)
    except ValueError as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        return 2
    run_dir = default_run_dir("separation", args.out)
    bag = Path(args.bag) if args.bag else None
    summary = _execute(name, lambda: run_separation(req, run_dir, bag, _say(args), live=live), run_dir)
    if summary is None:
        return 1
    if args.json:
        print(json.dumps(summary))
        return 0
    verdict = "goal met" if summary["goal_met"] else "goal NOT met"
    print(f"{name}: done, {verdict} (residuals at most max(1 nm, 5 % of the true profile's RMS))")
    _print_table(summary, SEPARATION_KEYS)
    _print_machine(summary)
    print(f"  lost harmonics: {lost_harmonics_text(summary['lost_harmonics'])}")
    print(f"  {summary['lost_harmonics_note']}")
    print(f"  summary: {run_dir / 'summary.json'}")
    print(f"  profiles: {', '.join(summary['files'])}")
    print(f"  plots: {', '.join(summary['plots'])}")
    if bag:
        print(f"  bag: {bag}")
    return 0


def run_identify_cmd(args) -> int:
    from micropos_bringup.jobs.identify import (
        IDENTIFY_NODES,
        IdentifyRequest,
        axis_table,
        check_request,
        run_identify,
    )
    from micropos_control.identification import IdentificationError
    from micropos_plant.params import load_model

    name = "micropos run identify"
    sensor = "potentiometer" if args.sensor in ("pot", "potentiometer") else "lvdt"
    try:
        req = IdentifyRequest(axes=("x", "y") if args.axis == "both" else (args.axis,),
                              saturation_v=args.saturation_v, sensor=sensor, seed=args.seed,
                              machine=machine_choice(args))
        check_request(req, load_model(req.machine.model_file))
        external = parse_external_nodes(args.external_nodes, IDENTIFY_NODES, "identify")
        live = live_view(args)
    except ValueError as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        return 2
    run_dir = default_run_dir("identify", args.out)
    bag = Path(args.bag) if args.bag else run_dir / "bag"

    def job():
        from micropos_bag.reader import BagError
        from micropos_bringup.jobs.graph_job import JobError

        try:
            return run_identify(req, run_dir, bag, _say(args), external=external, live=live)
        except (IdentificationError, BagError) as exc:
            raise JobError(f"the recorded manoeuvre could not be fitted: {exc}") from exc

    summary = _execute(name, job, run_dir)
    if summary is None:
        return 1
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"{name}: done")
    for line in axis_table(summary):
        print(line)
    _print_machine(summary)
    print(f"  identified model: {summary['identified_model']}")
    print(f"  bag: {bag}")
    return 0
