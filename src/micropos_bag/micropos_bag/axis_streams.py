"""One table axis' loop out of a recorded bag: the commands it was sent and the readings it answered, per step.

``/table/<axis>/command`` (``voltage``, held by the plant over step ``step``) and ``/table/<axis>/feedback``
(``position``, the sensor reading at step ``step``), joined on the step, with the law and mode the controller
reported on ``/table/<axis>/controller_state`` at each step it published one, and what the plant said on
/diagnostics about this axis' commands (a command it did not apply as sent: missing, dropped, not finite). What an
identification needs, and all that a real installation has of its table. Pure Python: no rclpy.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from .reader import BagError, BagReader, MessageDecoder


@dataclass(frozen=True)
class AxisStreams:
    """``steps`` (N,) int64, the steps that have both a command and a reading, in order; ``voltages`` (N,) V;
    ``measured`` (N,) m; ``states`` a list of ``(step, law, mode, message)`` as the controller published them;
    ``plant_reports`` ``(step or None, text)`` of each plant status on a command of this axis it did not apply as
    sent (the step the message names)."""

    axis: str
    steps: np.ndarray
    voltages: np.ndarray
    measured: np.ndarray
    states: list[tuple[int, str, int, str]]
    plant_reports: list[tuple[int | None, str]]


#: the message types of the three topics
TYPES = {"command": "micropos_msgs/msg/AxisCommand", "feedback": "micropos_msgs/msg/AxisFeedback",
         "state": "micropos_msgs/msg/ControllerState"}
#: plant statuses that say a command was not applied as sent ("plant: command missing: x", ...)
NOT_APPLIED = ("command missing", "command dropped", "non-finite command")
_STEP = re.compile(r"\bstep (\d+)")


def read_axis_streams(path, axes=("x", "y")) -> dict[str, AxisStreams]:
    """Each of ``axes``' streams (module docstring), in one pass over the bag; BagError if the bag lacks an axis'
    command or feedback topic, or a loop topic carries another type."""
    topics = {(a, key): f"/table/{a}/{name}" for a in axes
              for key, name in (("command", "command"), ("feedback", "feedback"), ("state", "controller_state"))}
    by_topic = {topic: key for key, topic in topics.items()}
    with BagReader(path) as reader:
        kinds = {t.name: t.type for t in reader.topics}
        for a in axes:
            missing = [topics[a, key] for key in ("command", "feedback") if topics[a, key] not in kinds]
            if missing:
                raise BagError(f"{path}: the bag has no {' and no '.join(missing)}: it did not record axis {a}'s "
                               "loop")
        for (_, key), topic in topics.items():
            if topic in kinds and kinds[topic] != TYPES[key]:
                raise BagError(f"{path}: {topic} carries {kinds[topic]}, not {TYPES[key]}: not a micropos loop")
        decoder = MessageDecoder(reader.topics)
        commands: dict[str, dict[int, float]] = {a: {} for a in axes}
        readings: dict[str, dict[int, float]] = {a: {} for a in axes}
        states: dict[str, list] = {a: [] for a in axes}
        reports: dict[str, list[tuple[int | None, str]]] = {a: [] for a in axes}
        wanted = [t for t in topics.values() if t in kinds]
        if kinds.get("/diagnostics") == "diagnostic_msgs/msg/DiagnosticArray":
            wanted.append("/diagnostics")
        for m in reader.messages(wanted):
            msg = decoder.decode(m)
            if m.topic == "/diagnostics":
                for st in msg.status:
                    level = st.level if isinstance(st.level, int) else ord(st.level)
                    if not (str(st.name).startswith("plant: ") and any(k in st.name for k in NOT_APPLIED)
                            and level != 0):
                        continue
                    for a in axes:
                        if f"axis {a}" in st.message:
                            found = _STEP.search(st.message)
                            reports[a].append((int(found.group(1)) if found else None, f"{st.name}: {st.message}"))
                continue
            a, key = by_topic[m.topic]
            if key == "command":
                commands[a][int(msg.step)] = float(msg.voltage)
            elif key == "feedback":
                readings[a][int(msg.step)] = float(msg.position)
            else:
                states[a].append((int(msg.step), str(msg.law), int(msg.mode), str(msg.message)))
    out = {}
    for a in axes:
        steps = np.array(sorted(set(commands[a]) & set(readings[a])), dtype=np.int64)
        out[a] = AxisStreams(axis=a, steps=steps, voltages=np.array([commands[a][int(k)] for k in steps]),
                             measured=np.array([readings[a][int(k)] for k in steps]), states=sorted(states[a]),
                             plant_reports=reports[a])
    return out
