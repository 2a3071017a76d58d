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
depends on the step alone, so a lock-step run sends the same batches on an idle and a loaded machine.

Pacing. A plant held at step k has sent the batches up to its last cut, at least step k - batch_steps. Each of the
graph's consumers reports its newest step at the end of every batch (``ProgressReporter.flush``), so it lags the
plant by at most one batch; one that reports only every 10 steps (``ProgressReporter``'s default period) lags by
at most ``batch_steps + 9``. The window N must exceed that, or the plant waits for a report that cannot come:
``check_batch_steps`` asks N >= batch_steps + PROGRESS_PERIOD_STEPS.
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

#: topic (micropos_common.topics' names: a contract module imports no other) -> the batch type it carries
BATCH_TYPES = {
    "/pickup/raw": "micropos_msgs/msg/PickupSampleBatch",
    "/pickup/estimate": "micropos_msgs/msg/PickupEstimateBatch",
    "/plant/truth": "micropos_msgs/msg/PlantTruthBatch",
}
BATCHED_TOPICS = tuple(BATCH_TYPES)

DEFAULT_BATCH_STEPS = 10
MAX_BATCH_STEPS = 25
#: the default reporting period of a consumer on /plant/progress (micropos_common.progress.ProgressReporter)
PROGRESS_PERIOD_STEPS = 10


def batch_is_due(step: int, batch_steps: int) -> bool:
    """True when the batch holding ``step`` ends with it: ``(step + 1) % batch_steps == 0``."""
    return (step + 1) % batch_steps == 0


def check_batch_steps(batch_steps: int, pace_window_steps: int) -> None:
    """ValueError unless 1 <= ``batch_steps`` <= MAX_BATCH_STEPS and, with a pace window (> 0), the window is at
    least ``batch_steps + PROGRESS_PERIOD_STEPS`` (module docstring, Pacing)."""
    if not 1 <= batch_steps <= MAX_BATCH_STEPS:
        raise ValueError(f"batch_steps must be 1..{MAX_BATCH_STEPS}, got {batch_steps}")
    if pace_window_steps and pace_window_steps < batch_steps + PROGRESS_PERIOD_STEPS:
        raise ValueError(f"pace_window_steps {pace_window_steps} must be at least batch_steps ({batch_steps}) + "
                         f"{PROGRESS_PERIOD_STEPS}: a consumer's report lags the plant by up to a batch and its "
                         "reporting period")


def _type_name(cls: type) -> str:
    """``pkg/msg/Type`` of a micropos_msgs message class, from its class name (as rclpy and rosbags both name it)."""
    return f"micropos_msgs/msg/{cls.__name__.rsplit('__', 1)[-1]}"


def batch_of(cls: type, items: list[Any]) -> Any:
    """A batch message of ``cls`` (a batch type of BATCH_ITEMS) holding ``items`` (per-step messages, oldest first,
    at least one), with the header and step of its last item."""
    batch = cls(**{BATCH_ITEMS[_type_name(cls)]: items})
    batch.header, batch.step = items[-1].header, items[-1].step
    return batch


def per_item(callback: Callable[[Any], None], after: Callable[[], None] | None = None) -> Callable[[Any], None]:
    """A subscription callback for a batch type that hands each of the batch's items to ``callback``, oldest
    first (the field is found from the message's class name), then calls ``after()`` once (a consumer's
    ``ProgressReporter.flush``)."""
    def take(batch: Any) -> None:
        for item in items_of(_type_name(type(batch)), batch):
            callback(item)
        if after is not None:
            after()
    return take


def items_of(type_name: str, msg: Any) -> list[Any]:
    """The per-step items of ``msg`` (a batch type of BATCH_ITEMS, ``type_name`` as ``pkg/msg/Type`` or
    ``pkg/Type``), or ``[msg]`` for any other type: readers of a bag see one record per step either way."""
    field = BATCH_ITEMS.get(type_name) or BATCH_ITEMS.get(type_name.replace("/", "/msg/", 1))
    return list(getattr(msg, field)) if field else [msg]
