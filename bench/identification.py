"""Identification over drawn plants: how close ``identify`` comes to each table, against the issue's tolerances.

Pure core (no ROS), as ``./micropos run identify`` + ``./micropos identify`` do it through the graph (the graph runs
the same programme and fit: tests/test_identify_run.py). For each of ``--plants`` N plants drawn around the
default model (seeds ``S .. S+N-1``, docs/UNCERTAINTY.md) and for the held-out table tests/data/held_out_table.yaml,
each axis runs the manoeuvre of micropos_control.excitation with the LVDT and is fitted with the model's motor values
held. The truth is the slide values that give the model the plant's voltage-to-motion map
(micropos_control.identification.equivalent_values: the plant's own values where its motor is the datasheet's).

Printed per value: the worst relative error and its ratio to the tolerance (mass and viscous friction 2 %, static
and Coulomb friction 5 %), and how many true values lie inside their ci95; then the fit's wall time per axis beside
the manoeuvre's simulation in the same process.

    scripts/with-env.sh python bench/identification.py [--plants 20] [--seed 0] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import yaml

from micropos_control.identification import equivalent_values, identify_axis
from micropos_control.simulate import simulate_excitation
from micropos_plant.params import default_model_path, load_model, load_params, parse_params
from micropos_plant.uncertainty import draw_plant

TOLERANCE = {"moving_mass_kg": 0.02, "viscous_friction_n_s_per_m": 0.02, "static_friction_n": 0.05,
             "coulomb_friction_n": 0.05}
HELD_OUT = Path(__file__).resolve().parents[1] / "tests" / "data" / "held_out_table.yaml"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if not 1 <= args.plants <= 10000 or not 0 <= args.seed < 2**31 - args.plants:
        print("identification: --plants in [1, 10000], --seed in [0, 2^31 - plants)", file=sys.stderr)
        return 2
    model_tree = yaml.safe_load(default_model_path().read_text())
    model = load_model()
    plants = [(f"seed {s}", s, parse_params(draw_plant(model_tree, s)[0], f"seed {s}"))
              for s in range(args.seed, args.seed + args.plants)]
    plants.append(("held-out table", 0, load_params(HELD_OUT)))
    worst = {k: 0.0 for k in TOLERANCE}
    inside = {k: 0 for k in TOLERANCE}
    axes_fitted = 0
    failures = []
    t_sim = t_fit = 0.0
    for name, seed, plant in plants:
        for a in ("x", "y"):
            t0 = time.perf_counter()
            run = simulate_excitation(model, a, plant_params=plant, seed=seed)   # the sensors' noise: the plant's seed
            t1 = time.perf_counter()
            if not run.controller.done:
                failures.append({"plant": name, "axis": a, "why": run.controller.failed})
                continue
            fit = identify_axis(a, run.voltages, run.measured, model.axes[a], model.sample_period_s)
            t_sim, t_fit = t_sim + t1 - t0, t_fit + time.perf_counter() - t1
            axes_fitted += 1
            truth = equivalent_values(plant.axes[a], model.axes[a])
            for key, tol in TOLERANCE.items():
                e = fit.values[key]
                rel = abs(e.value / truth[key] - 1.0)
                worst[key] = max(worst[key], rel)
                inside[key] += abs(e.value - truth[key]) <= e.ci95
                if rel > tol or abs(e.value - truth[key]) > e.ci95:
                    failures.append({"plant": name, "axis": a, "why": f"{key} {e.value:.6g} +- {e.ci95:.2g}, true "
                                                                        f"{truth[key]:.6g}"})
    result = {"plants": len(plants), "axes_fitted": axes_fitted,
              "worst_relative_error": worst, "worst_to_tolerance": {k: worst[k] / TOLERANCE[k] for k in worst},
              "inside_ci95": inside, "failures": failures,
              "fit_s_per_axis": t_fit / max(axes_fitted, 1), "simulation_s_per_axis": t_sim / max(axes_fitted, 1)}
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"{args.plants} drawn plants (seeds {args.seed}..{args.seed + args.plants - 1}) and the held-out table: "
          f"{axes_fitted} axes fitted")
    for key, tol in TOLERANCE.items():
        print(f"  {key:28s} worst {worst[key] * 100:7.3f} %  = {worst[key] / tol:.3f} of the {tol * 100:g} % "
              f"tolerance; true inside ci95: {inside[key]}/{axes_fitted}")
    fit_s, sim_s = result["fit_s_per_axis"], result["simulation_s_per_axis"]
    print(f"  fit {fit_s:.2f} s per axis, {fit_s / sim_s:.1f}x the manoeuvre's simulation ({sim_s:.2f} s)")
    for f in failures:
        print(f"  {f['plant']} {f['axis']}: {f['why']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
