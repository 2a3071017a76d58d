"""Subscriptions whose messages a thread of the node takes itself, as raw CDR, with no executor involved.

The recorder (micropos_bag) and the live view (micropos_live) take every message of many 1 kHz streams. Put
their subscriptions in :class:`TakenByAThread`, a callback group no executor runs (``can_execute`` is always
False): the SingleThreadedExecutor then leaves them out of its wait set, and a thread of the node calls
:func:`take_waiting` on each, back to back. The executor's cost per wake-up (wait set, task, about 80 us,
several times a take) is then not paid per message, nor per step. The subscriptions' QoS event handlers, which
rclpy puts in the same group, do not run either: letting them run put them in the wait set and took the recorder
from 22-25 % to 52-57 % of a core in ``micropos bench graph``. Subscribe with QoS taken from the publishers' offers,
so that they have nothing to warn about at subscription; a publisher that appears later with an incompatible QoS
is not warned about. (The EventsExecutor does not honour such a group: these nodes use the SingleThreadedExecutor.)
"""

from __future__ import annotations

import importlib

from rclpy.callback_groups import CallbackGroup


def message_class(type_name: str):
    """``pkg/msg/Type`` -> the generated Python class of a raw endpoint; ImportError/AttributeError if it is not
    installed, ValueError if the name has not three parts."""
    package, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


class TakenByAThread(CallbackGroup):
    """The callback group of subscriptions a node's own thread takes from (module docstring)."""

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        return None


def never_called(*_args) -> None:
    """The callback of such a subscription, which no executor calls."""


def take_waiting(subscription, msg_type, limit: int) -> list[tuple[bytes, dict]]:
    """Take at most ``limit`` messages waiting on ``subscription``: ``[(cdr_bytes, message_info), ...]``.

    ``message_info`` is rclpy's dict (``received_timestamp``, ``source_timestamp`` in ns,
    ``publication_sequence_number``, ``publisher_gid`` where the release gives them). Raises what rclpy raises
    for a destroyed handle (the caller counts and reports it).
    """
    batch = []
    handle = subscription.handle
    with handle:
        take = handle.take_message
        for _ in range(limit):
            taken = take(msg_type, True)
            if taken is None:
                break
            batch.append(taken)
    return batch
