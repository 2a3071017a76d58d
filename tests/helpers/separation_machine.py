"""The machine of a separation run, for the pure separation tests: the plant's machine file with the separation
job's default spindle error (src/micropos_bringup/config/separation.yaml), a chosen spindle speed and kind, the
part centred at orientation 0. The same parameters the job writes into its run's plant.yaml, without the job."""

from __future__ import annotations

from dataclasses import replace

from micropos_plant.params import MachineParams, load_params

#: the job's default spindle radial error motion, [order, amplitude_m, phase_rad]
SPINDLE_ERROR = ((2, 2.0e-8, 0.7), (3, 1.5e-8, 2.5), (4, 1.0e-8, 4.0), (7, 5.0e-9, 1.2), (12, 5.0e-9, 0.4))


def separation_machine(rpm: float = 30.0, machine_kind: str = "rotating-stylus") -> MachineParams:
    base = load_params()
    return replace(base, machine_kind=machine_kind,
                   spindle=replace(base.spindle, speed_rpm=float(rpm), radial_error_harmonics=SPINDLE_ERROR),
                   part=replace(base.part, offset_m=(0.0, 0.0), orientation_rad=0.0))
