"""Robustness over drawn plants: the paper's move, short moves and a centring on tables the nodes do not know.

Pure core (no ROS). For each of ``--plants`` N plants drawn around the default model with seeds ``S .. S+N-1``
(micropos_plant.uncertainty, docs/UNCERTAINTY.md), everything designs from the *nominal* model (model.yaml) and runs
on the drawn plant:

* moves: the paper's 5 mm move on x (5 -> 0 mm) and on y (0 -> 5 mm), and short moves of 1 um, 10 um, 100 um and
  1 mm on both axes, all at 2.5 V, with the default ``deadbeat`` law (micropos_control.simulate). A move succeeds
  with overshoot <= 1 um, final error <= 0.1 um, settle time <= 1.3 x the *true plant's* LP minimum-time bound
  (micropos_control.min_time on the drawn axis), never beyond the saturation, never at an end stop;
* centring: the part at (300, -200) um, LVDT sensors, 30 rpm, the exact plant's stick-slip table under the two
  laws, the realistic Kalman estimator and the centring (micropos_pickup), step by step as the lock-step graph
  runs them. It succeeds when centred with the true eccentricity <= 0.1 um in at most 3 cycles.

A plant whose drive cannot break a slide away at 2.5 V (stall force ``Ka U Kt / (Ra r)`` at most ``fs``), or for
which a move has no LP bound within 1.5 s (the linear model with its Coulomb friction cannot make it), is reported
beyond the drive and left out of the success rates: no law moves it.

    scripts/with-env.sh python bench/robustness.py [--plants 20] [--seed 0] [--json]

Each plant is then identified as ``./micropos run identify`` does it, in the pure core (the manoeuvre of
micropos_control.excitation on each axis, simulated on the plant with the LVDT, fitted by
micropos_control.identification with the model's motor values held), and the moves and the centring run again
with the identified model.

``--graph K`` also runs the first K plants (not beyond the drive) through the graph, as a user would: ``run
identify --plant-perturbation SEED``, then with the nominal and with the identified model ``run step`` (the
paper's move on x and on y) and ``run centring`` (30 rpm), judged as above; printed after the pure-core table,
under ``graph`` in the JSON.

``--json`` keys: ``move_success_nominal``, ``move_success_identified``, ``centring_success_nominal``,
``centring_success_identified`` (fractions), ``plants``, ``beyond_drive`` (seeds), ``worst`` (per model: the
largest settle ratio, overshoot, final error over the moves), ``failures`` (a list: seed, model, what, why).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace

import numpy as np
import yaml

from micropos_control.discretise import discretise
from micropos_control.identification import identified_model_tree, identify_axis
from micropos_control.interface import Mode
from micropos_control.laws import make_controller, sensor_options
from micropos_control.min_time import min_time_bound
from micropos_control.simulate import simulate_excitation, simulate_step
from micropos_pickup.centring import CentringController, Done, SetPoint
from micropos_pickup.estimator import PickupEstimator, frequency_response, lag_s
from micropos_plant.machine import Machine
from micropos_plant.params import MachineParams, default_model_path, load_model, parse_params
from micropos_plant.pickup import PickupArm
from micropos_plant.uncertainty import draw_plant

SATURATION_V = 2.5
SHORT_MOVES_M = (1e-6, 1e-5, 1e-4, 1e-3)
PART_OFFSET_M = (3e-4, -2e-4)
CENTRING_RPM = 30.0


def beyond_drive(plant: MachineParams, u: float = SATURATION_V) -> list[str]:
    """The axes whose drive cannot break the slide away at ``u`` volts."""
    return [name for name, ax in plant.axes.items() if ax.breakaway_voltage() >= u]


#: the longest LP bound searched (steps): a move of at most 5 mm that takes more than 1.5 s is beyond the drive
BOUND_MAX_STEPS = 1500


def true_bound(plant: MachineParams, axis: str, distance_m: float) -> float:
    """The drawn plant's own LP minimum-time bound (s) of the move; ValueError if no input reaches it within
    BOUND_MAX_STEPS (the search over longer horizons takes minutes of LPs)."""
    ax = plant.axes[axis]
    return min_time_bound(discretise(ax, plant.sample_period_s), distance_m, SATURATION_V,
                          ax.coulomb_friction_n, max_steps=BOUND_MAX_STEPS).time_s


def move(model: MachineParams, plant: MachineParams, axis: str, fr: float, to: float, seed: int,
         bound: float) -> tuple[dict, str]:
    """One move on the drawn plant under the model's law, against the plant's ``bound`` (s): (figures, '' or why)."""
    ax = plant.axes[axis]
    run = simulate_step(model, "deadbeat", axis, fr, to, SATURATION_V, "lvdt", plant_params=plant, seed=seed,
                        min_time_bound_s=bound, max_duration_s=3.0)
    m = run.metrics
    settle = m["settle_time_s"]
    lo, hi = ax.end_stops_m
    figures = {"settle_ratio": settle / bound if settle is not None else math.inf, "overshoot_m": m["overshoot_m"],
               "final_error_m": m["final_error_m"]}
    if settle is None or settle > 1.3 * bound:
        return figures, f"settle {settle} s against 1.3 x the bound {bound:.4f} s"
    if m["overshoot_m"] > 1e-6:
        return figures, f"overshoot {m['overshoot_m'] * 1e6:.3f} um"
    if m["final_error_m"] > 1e-7:
        return figures, f"final error {m['final_error_m'] * 1e9:.1f} nm"
    if np.max(np.abs(run.voltages)) > SATURATION_V:
        return figures, "beyond the saturation"
    if np.min(run.positions) <= lo or np.max(run.positions) >= hi:
        return figures, "at an end stop"
    return figures, ""


def centring(model: MachineParams, plant: MachineParams, seed: int, max_steps: int = 120_000) -> tuple[dict, str]:
    """A centring of the part at PART_OFFSET_M on the drawn plant, step by step: (figures, '' or why it failed)."""
    model = model.with_changes(spindle=replace(model.spindle, speed_rpm=CENTRING_RPM))
    plant = plant.with_changes(spindle=replace(plant.spindle, speed_rpm=CENTRING_RPM))
    T = model.sample_period_s
    machine = Machine(plant, seed)
    machine.set_part_pose(0.0, *PART_OFFSET_M)
    machine.reset()
    laws = [make_controller("deadbeat", model.axes[a], T, SATURATION_V, True, **sensor_options(model))
            for a in ("x", "y")]
    estimator = PickupEstimator(PickupArm(model.pickup, T), "realistic", model)
    f = CENTRING_RPM / 60.0
    cc = CentringController(model, estimator_lag_s=lag_s(estimator.tuning, f),
                            estimator_gain=abs(frequency_response(estimator.tuning, f)))
    s = machine.sample()
    laws[0].set_reference(s.x_measured)   # the controllers hold the table where it stands (as the jobs do)
    laws[1].set_reference(s.y_measured)
    actions = cc.start()
    done = None
    for k in range(max_steps):
        for a in actions:
            if isinstance(a, SetPoint):
                laws[0].set_reference(a.x_m)
                laws[1].set_reference(a.y_m)
            elif isinstance(a, Done):
                done = a
        if done is not None:
            break
        s = machine.sample()
        outs = [laws[0].update(s.x_measured), laws[1].update(s.y_measured)]
        e = estimator.update(k, s.pickup_measured, s.over_range)
        actions = cc.feed(k, s.spindle_angle, s.revolution, e.deflection, e.valid, s.over_range)
        for a, out in zip(("x", "y"), outs, strict=True):
            actions += cc.axis_state(a, k, out.reference, out.estimated_position, int(out.mode), out.mode == Mode.FAULT)
        machine.step(outs[0].voltage_applied, outs[1].voltage_applied)
    s = machine.sample()
    true = math.hypot(s.part_offset_x, s.part_offset_y)
    figures = {"cycles": done.cycle if done else -1, "true_final_eccentricity_m": true}
    if done is None:
        return figures, f"not finished in {max_steps * T:g} s"
    if not done.success:
        return figures, done.message
    if done.cycle > 3:
        return figures, f"{done.cycle} cycles"
    if true > 1e-7:
        return figures, f"true eccentricity {true * 1e9:.1f} nm"
    return figures, ""


def identified_model(model_tree: dict, model: MachineParams, plant: MachineParams, seed: int) -> MachineParams:
    """The model identified on ``plant``: the manoeuvre on each axis, fitted (RuntimeError if a manoeuvre fails)."""
    values = {}
    for a in ("x", "y"):
        run = simulate_excitation(model, a, plant_params=plant, seed=seed)
        if not run.controller.done:
            raise RuntimeError(f"the identification manoeuvre of axis {a} failed: {run.controller.failed}")
        fit = identify_axis(a, run.voltages, run.measured, model.axes[a], model.sample_period_s)
        values[a] = {k: e.value for k, e in fit.values.items()}
    return parse_params(identified_model_tree(model_tree, values), f"identified on seed {seed}")


def graph_runs(seeds: list[int], out_dir) -> dict:
    """The paper's moves and a centring through the graph on each drawn plant of ``seeds``, with the nominal and
    the identified model (module docstring); ``{"runs": [...], "<what>_success_<model>": fraction}``."""
    import tempfile
    from pathlib import Path

    from micropos_bringup.jobs.centring import CentringRequest, run_centring
    from micropos_bringup.jobs.identify import IdentifyRequest, run_identify
    from micropos_bringup.jobs.machine_files import MachineChoice
    from micropos_bringup.jobs.step import StepRequest, run_step

    out = Path(out_dir or tempfile.mkdtemp(prefix="robustness-graph-"))
    rows = []
    for seed in seeds:
        base = out / f"seed{seed}"
        ident = run_identify(IdentifyRequest(machine=MachineChoice(plant_perturbation=seed)), base / "identify",
                             base / "identify" / "bag")
        plant_file = ident["plant"]["file"]       # the drawn plant (a seed draws around the model it is given)
        for kind, model_file in (("nominal", None), ("identified", ident["identified_model"])):
            choice = MachineChoice(plant_file=plant_file, model_file=model_file)
            for axis, fr, to in (("x", 5e-3, 0.0), ("y", 0.0, 5e-3)):
                s = run_step(StepRequest(axis=axis, from_m=fr, to_m=to, duration_s=2.0, seed=seed, machine=choice),
                             base / f"{kind}-step-{axis}")
                settle, bound = s["settle_time_s"], s["min_time_bound_s"]
                why = ("" if settle is not None and settle <= 1.3 * bound and s["overshoot_m"] <= 1e-6
                       and s["final_error_m"] <= 1e-7 and s["max_abs_command_v"] <= SATURATION_V
                       else f"settle {settle} s (bound {bound:.4f} s), overshoot {s['overshoot_m'] * 1e6:.3f} um, "
                            f"final {s['final_error_m'] * 1e9:.1f} nm")
                rows.append({"seed": seed, "model": kind, "what": f"move {axis}", "why": why})
            c = run_centring(CentringRequest(seed=seed, rpm=CENTRING_RPM, machine=choice), base / f"{kind}-centring")
            ok = c["centred"] and c["cycles"] <= 3 and c["true_final_eccentricity_m"] <= 1e-7
            rows.append({"seed": seed, "model": kind, "what": "centring",
                         "why": "" if ok else f"{c['message']} (true {c['true_final_eccentricity_m'] * 1e9:.1f} nm, "
                                              f"{c['cycles']} cycles)"})
    result: dict = {"plants": seeds, "runs": rows, "folder": str(out)}
    for kind in ("nominal", "identified"):
        for what in ("move", "centring"):
            mine = [r for r in rows if r["model"] == kind and r["what"].startswith(what)]
            result[f"{what}_success_{kind}"] = sum(not r["why"] for r in mine) / len(mine) if mine else math.nan
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--graph", type=int, default=0, metavar="K", help="also run the first K plants through the graph")
    ap.add_argument("--graph-out", default=None, help="run folders of the graph runs (default: a temporary folder)")
    args = ap.parse_args(argv)
    if not 1 <= args.plants <= 10000 or not 0 <= args.seed < 2**31 - args.plants:
        print("robustness: --plants in [1, 10000], --seed in [0, 2^31 - plants)", file=sys.stderr)
        return 2
    model_tree = yaml.safe_load(default_model_path().read_text())
    model = load_model()
    kinds = ("nominal", "identified")
    tally = {k: {"moves_ok": 0, "moves_n": 0, "cent_ok": 0, "cent_n": 0} for k in kinds}
    beyond: list[int] = []
    failures: list[dict] = []
    worst = {k: {"settle_ratio": 0.0, "overshoot_m": 0.0, "final_error_m": 0.0} for k in kinds}
    t0 = time.monotonic()
    for seed in range(args.seed, args.seed + args.plants):
        plant = parse_params(draw_plant(model_tree, seed)[0], f"seed {seed}")
        cases = [("x", 5e-3, 0.0), ("y", 0.0, 5e-3)]
        cases += [(a, 2.5e-3, 2.5e-3 + d) for a in ("x", "y") for d in SHORT_MOVES_M]
        try:
            if beyond_drive(plant):
                raise ValueError(f"axes {beyond_drive(plant)} cannot break away at {SATURATION_V} V")
            # the LP bound exists for every move (else no law can make it)
            bounds = [true_bound(plant, axis, abs(to - fr)) for axis, fr, to in cases]
        except ValueError as exc:
            beyond.append(seed)
            if not args.json:
                print(f"seed {seed}: beyond the drive: {exc}", file=sys.stderr)
            continue
        models = {"nominal": model}
        try:
            models["identified"] = identified_model(model_tree, model, plant, seed)
        except (RuntimeError, ValueError) as exc:
            failures.append({"seed": seed, "model": "identified", "what": "identification", "why": str(exc)})
        for kind, used in models.items():
            t = tally[kind]
            for (axis, fr, to), bound in zip(cases, bounds, strict=True):
                figures, why = move(used, plant, axis, fr, to, seed, bound)
                t["moves_n"] += 1
                t["moves_ok"] += not why
                worst[kind] = {key: max(value, figures[key]) for key, value in worst[kind].items()}
                if why:
                    failures.append({"seed": seed, "model": kind, "what": f"move {axis} {fr * 1e3:g} -> "
                                     f"{to * 1e3:g} mm", "why": why})
            figures, why = centring(used, plant, seed)
            t["cent_n"] += 1
            t["cent_ok"] += not why
            if why:
                failures.append({"seed": seed, "model": kind, "what": "centring", "why": why, **figures})
        if not args.json:
            print(f"seed {seed}: {sum(1 for f in failures if f['seed'] == seed)} failure(s)", file=sys.stderr)
    result = {"plants": args.plants, "beyond_drive": beyond}
    for kind in kinds:
        t = tally[kind]
        result[f"move_success_{kind}"] = t["moves_ok"] / t["moves_n"] if t["moves_n"] else math.nan
        result[f"centring_success_{kind}"] = t["cent_ok"] / t["cent_n"] if t["cent_n"] else math.nan
    result.update({"worst": worst, "failures": failures, "wall_time_s": time.monotonic() - t0})
    if args.graph > 0:
        drawn = [s for s in range(args.seed, args.seed + args.plants) if s not in beyond][:args.graph]
        result["graph"] = graph_runs(drawn, args.graph_out)
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"{args.plants} plants drawn from seed {args.seed} ({len(beyond)} beyond the drive at {SATURATION_V} V: "
          f"{beyond})")
    for kind in kinds:
        t, w = tally[kind], worst[kind]
        print(f"  {kind} model:")
        print(f"    moves     {t['moves_ok']}/{t['moves_n']} succeed ({result[f'move_success_{kind}']:.3f}); worst "
              f"settle ratio {w['settle_ratio']:.3f} to the true plant's bound, overshoot "
              f"{w['overshoot_m'] * 1e6:.3f} um, final error {w['final_error_m'] * 1e9:.1f} nm")
        print(f"    centring  {t['cent_ok']}/{t['cent_n']} succeed ({result[f'centring_success_{kind}']:.3f})")
    for f in failures:
        print(f"  seed {f['seed']} ({f['model']}): {f['what']}: {f['why']}")
    if "graph" in result:
        g = result["graph"]
        print(f"through the graph, plants {g['plants']} (run folders under {g['folder']}):")
        for kind in kinds:
            moves, cents = g[f"move_success_{kind}"], g[f"centring_success_{kind}"]
            print(f"  {kind} model: moves {moves:.3f}, centrings {cents:.3f}")
        for r in g["runs"]:
            if r["why"]:
                print(f"  seed {r['seed']} ({r['model']}): {r['what']}: {r['why']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
