"""The batched 1 kHz streams: per-step messages that travel N steps to a message. Pure: no rclpy import.

In lock-step every message costs its publisher about 70 us of CPU and every reader about as much again,
whatever it holds (docs/TRANSPORT.md): the count of messages per step sets the graph's speed, not their size.
The handshake stays one message per step (feedback, command); the streams no node answers step by step travel in
batches, an array of the per-step messages, oldest first:

==================  =====================================  ===========  ======================================
topic               batch type                             items field  per-step item
==================  =====================================  ===========  ======================================
``/pickup/raw``      ``micropos_msgs/PickupSampleBatch``    samples      ``micropos_msgs/PickupSample``
``/pickup/estimate`` ``micropos_msgs/PickupEstimateBatch``  estimates    ``micropos_msgs/PickupEstimate``
``/plant/truth``     ``micropos_msgs/PlantTruthBatch``      states       ``micropos_msgs/PlantTruth``
==================  =====================================  ===========  ======================================

Where a batch is cut: after step k when ``(k + 1) % batch_steps == 0``, and after a run's last step. The cut
depends on the step alone, so a lock-step run sends the same batches on an idle and a loaded machine. A batch of
``batch_steps`` steps delays its oldest item by ``batch_steps - 1`` steps (ms): a paced plant's window must be
wider than that (``check_batch_steps``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

#: batch type (``pkg/msg/Type``) -> the field holding its per-step items
BATCH_ITEMS = {
    "micropos_msgs/msg/PickupSampleBatch": "samples",
    "micropos_msgs/msg/PickupEstimateBatch": "estimates",
    "micropos_msgs/msg/PlantTruthBatch": "states",
}

DEFAULT_BATCH_STEPS = 10
MAX_BATCH_STEPS = 25


def batch_is_due(step: int, batch_steps: int) -> bool:
    """True when the batch holding ``step`` ends with it: ``(step + 1) % batch_steps == 0``."""
    return (step + 1) % batch_steps == 0


def check_batch_steps(batch_steps: int, pace_window_steps: int) -> None:
    """ValueError unless 1 <= ``batch_steps`` <= MAX_BATCH_STEPS and, with a pace window, the window is at least
    twice the batch: a consumer reports the newest step of its last whole batch, up to ``batch_steps`` steps behind
    the plant, and its reports go out every 10 steps."""
    if not 1 <= batch_steps <= MAX_BATCH_STEPS:
        raise ValueError(f"batch_steps must be 1..{MAX_BATCH_STEPS}, got {batch_steps}")
    if pace_window_steps and pace_window_steps < 2 * batch_steps:
        raise ValueError(f"pace_window_steps {pace_window_steps} must be at least twice batch_steps "
                         f"({batch_steps}): a consumer's report lags the plant by up to a batch")


def per_item(callback: Callable[[Any], None]) -> Callable[[Any], None]:
    """A subscription callback for a batch type that hands each of the batch's items to ``callback``, oldest
    first (the field is found from the message's class name, as rclpy and rosbags both name it)."""
    def take(batch: Any) -> None:
        for item in items_of(f"micropos_msgs/msg/{type(batch).__name__.rsplit('__', 1)[-1]}", batch):
            callback(item)
    return take


def items_of(type_name: str, msg: Any) -> list[Any]:
    """The per-step items of ``msg`` (a batch type of BATCH_ITEMS, ``type_name`` as ``pkg/msg/Type`` or
    ``pkg/Type``), or ``[msg]`` for any other type: readers of a bag see one record per step either way."""
    field = BATCH_ITEMS.get(type_name) or BATCH_ITEMS.get(type_name.replace("/", "/msg/", 1))
    return list(getattr(msg, field)) if field else [msg]
