"""A set-point that takes effect at a given plant step (``AxisReference.apply_at_step``).

Pure core (no rclpy). In lock-step the plant runs up to its pace window ahead of the centring, so the step at
which a set-point reaches a controller depends on how busy the machine was: a set-point applied on arrival moves
the table at a different step on an idle and on a loaded machine, and the run is not reproducible. The centring
therefore names the step its set-point holds from (0.1 s after the revolution it comes from, more than the pace
window: the controller has it before the plant can send that step's feedback), and the controller applies it
just before it answers the feedback of that step::

    apply_at_step = 0                      -> at once (a user's set-point, a job's)
    apply_at_step > last step answered     -> kept, applied before answering feedback k >= apply_at_step
    apply_at_step <= last step answered    -> late by (last + 1 - apply_at_step) steps: at once, and said
    apply_at_step > last + max_lead_steps  -> refused (SetpointError): malformed, or meant for another run

A newer set-point replaces a kept one (the newest wins, as without a step). Steps are the plant's lock-step
indices k (``AxisFeedback.step``); positions in m.
"""

from __future__ import annotations

from micropos_control.interface import SetpointError

#: how far ahead of the last step answered a set-point may name its step (60 s at 1 kHz)
MAX_LEAD_STEPS = 60_000


class ScheduledReference:
    """At most one set-point waiting for its step."""

    def __init__(self, max_lead_steps: int = MAX_LEAD_STEPS) -> None:
        self.max_lead_steps = max_lead_steps
        self.pending: tuple[int, float] | None = None   # (apply_at_step, position m)

    def offer(self, position_m: float, apply_at_step: int, last_answered: int | None) -> tuple[float | None, int]:
        """A set-point that came: ``(position to apply now, or None if it waits for its step; steps late)``.
        ``last_answered``: the newest feedback step the controller has answered (None before any). A step more
        than ``max_lead_steps`` ahead of it raises :class:`SetpointError` and changes nothing."""
        if last_answered is not None and apply_at_step > last_answered + self.max_lead_steps:
            raise SetpointError(f"apply_at_step {apply_at_step} is more than {self.max_lead_steps} steps ahead of "
                                f"the last step answered ({last_answered})")
        if apply_at_step == 0:
            self.pending = None
            return position_m, 0
        if last_answered is None or apply_at_step > last_answered:
            self.pending = (int(apply_at_step), position_m)
            return None, 0
        self.pending = None
        return position_m, int(last_answered) + 1 - int(apply_at_step)

    def due(self, step: int) -> float | None:
        """Before answering feedback ``step``: the kept set-point if its step has come (then it is no longer kept)."""
        if self.pending is not None and step >= self.pending[0]:
            position = self.pending[1]
            self.pending = None
            return position
        return None
