"""One table axis' loop out of a recorded bag: the commands it was sent and the readings it answered, per step.

``/table/<axis>/command`` (``voltage``, held by the plant over step ``step``) and ``/table/<axis>/feedback``
(``position``, the sensor reading at step ``step``), joined on the step, with the law and mode the controller
reported on ``/table/<axis>/controller_state`` at each step it published one. What an identification needs, and
all that a real installation has of its table. Pure Python: no rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .reader import BagError, BagReader, MessageDecoder


@dataclass(frozen=True)
class AxisStreams:
    """``steps`` (N,) int64, the steps that have both a command and a reading, in order; ``voltages`` (N,) V;
    ``measured`` (N,) m; ``states`` a list of ``(step, law, mode, message)`` as the controller published them."""

    axis: str
    steps: np.ndarray
    voltages: np.ndarray
    measured: np.ndarray
    states: list[tuple[int, str, int, str]]


def read_axis_streams(path, axis: str) -> AxisStreams:
    """The axis' streams (module docstring); BagError if the bag lacks its command or feedback topic."""
    topics = {"command": f"/table/{axis}/command", "feedback": f"/table/{axis}/feedback",
              "state": f"/table/{axis}/controller_state"}
    with BagReader(path) as reader:
        names = {t.name for t in reader.topics}
        missing = [t for key, t in topics.items() if key != "state" and t not in names]
        if missing:
            raise BagError(f"{path}: the bag has no {' and no '.join(missing)}: it did not record axis {axis}'s "
                           "loop")
        decoder = MessageDecoder(reader.topics)
        commands: dict[int, float] = {}
        readings: dict[int, float] = {}
        states = []
        wanted = [t for t in topics.values() if t in names]
        for m in reader.messages(wanted):
            msg = decoder.decode(m)
            if m.topic == topics["command"]:
                commands[int(msg.step)] = float(msg.voltage)
            elif m.topic == topics["feedback"]:
                readings[int(msg.step)] = float(msg.position)
            else:
                states.append((int(msg.step), str(msg.law), int(msg.mode), str(msg.message)))
    steps = np.array(sorted(set(commands) & set(readings)), dtype=np.int64)
    return AxisStreams(axis=axis, steps=steps, voltages=np.array([commands[int(k)] for k in steps]),
                       measured=np.array([readings[int(k)] for k in steps]), states=sorted(states))
