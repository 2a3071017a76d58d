"""How close the default law holds the table to its set-point with each table sensor: the centring's floor.

Pure core (no ROS): the default plant (micropos_plant.Machine on config/machine.yaml) with both axes under the
default ``deadbeat`` law designed from the default model (config/model.yaml, which differs from it), the table
started a few micrometres from a set-point at mid-travel (uniform in +-``--offset-um`` on each axis: a centring's
fine step), run for 3 s; the true position then is compared with the set-point. With the LVDT the
law's hold band is 50 nm; with the potentiometer it is 0.16 um, 3 sigma of the mean of 144 readings of a
0.62 um-sigma sensor, so the table rests up to about twice that from where the law believes it is. A centring's
tolerance below the vector error printed here is reached only by luck.

    scripts/with-env.sh python bench/hold_accuracy.py [--moves 40] [--offset-um 5] [--seed 1] [--json]

Prints per sensor the per-axis |error| and the vector error (p50, p90, max, nm) and the fraction of moves
ending within 0.1 um and within 0.3 um (the job's default tolerances for the LVDT and the potentiometer).
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from micropos_control.laws import make_controller, sensor_options
from micropos_control.simulate import with_sensor
from micropos_plant.machine import Machine
from micropos_plant.params import load_model, load_params

SENSORS = ("lvdt", "potentiometer")
SETPOINT_M = 0.0025
RUN_S = 3.0


def hold_errors(sensor: str, moves: int, offset_m: float, seed: int) -> np.ndarray:
    """(moves, 2) true position minus set-point (m) of x and y after RUN_S under the default law."""
    params, model = with_sensor(load_params(), sensor), with_sensor(load_model(), sensor)
    rng = np.random.default_rng(seed)
    out = np.empty((moves, 2))
    for i in range(moves):
        start = SETPOINT_M + rng.uniform(-offset_m, offset_m, 2)
        machine = Machine(params, seed + i, initial_position_m=(float(start[0]), float(start[1])))
        laws = [make_controller("deadbeat", model.axes[a], model.sample_period_s, 2.5, True,
                                **sensor_options(model)) for a in ("x", "y")]
        for law in laws:
            law.set_reference(SETPOINT_M)
        for _ in range(int(round(RUN_S / params.sample_period_s))):
            s = machine.sample()
            machine.step(laws[0].update(s.x_measured).voltage_applied, laws[1].update(s.y_measured).voltage_applied)
        s = machine.sample()
        out[i] = (s.x_position - SETPOINT_M, s.y_position - SETPOINT_M)
    return out


def figures(errors: np.ndarray) -> dict:
    per_axis, vector = np.abs(errors).ravel(), np.hypot(errors[:, 0], errors[:, 1])
    pct = (50, 90, 100)
    return {"per_axis_nm": dict(zip(("p50", "p90", "max"), np.percentile(per_axis, pct) * 1e9, strict=True)),
            "vector_nm": dict(zip(("p50", "p90", "max"), np.percentile(vector, pct) * 1e9, strict=True)),
            "within_0_1_um": float(np.mean(vector <= 1e-7)), "within_0_3_um": float(np.mean(vector <= 3e-7))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--moves", type=int, default=40)
    ap.add_argument("--offset-um", type=float, default=5.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if not 1 <= args.moves <= 10000 or not 0.0 < args.offset_um <= 1000.0:
        print("hold_accuracy: --moves in [1, 10000], --offset-um in (0, 1000]", file=sys.stderr)
        return 2
    result = {s: figures(hold_errors(s, args.moves, args.offset_um * 1e-6, args.seed)) for s in SENSORS}
    if args.json:
        print(json.dumps(result))
        return 0
    for sensor, f in result.items():
        a, v = f["per_axis_nm"], f["vector_nm"]
        print(f"{sensor:>13}: per axis p50 {a['p50']:5.0f} p90 {a['p90']:5.0f} max {a['max']:5.0f} nm; vector p50 "
              f"{v['p50']:5.0f} p90 {v['p90']:5.0f} max {v['max']:5.0f} nm; within 0.1 um {f['within_0_1_um']:.0%}, "
              f"within 0.3 um {f['within_0_3_um']:.0%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
