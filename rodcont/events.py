"""Events: located points where a monitor crosses a value, and what the run does there.

Kept apart from the continuation loop so that a problem (:class:`~rodcont.bvp.BVP`) can carry
its own events without importing the loop.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["ACTIONS", "Event"]

ACTIONS = (None, "stop", "rebuild")


@dataclass
class Event:
    """A located point where ``monitor − value`` changes sign (AUTO's UZR).

    Attributes
    ----------
    monitor
        A per-point monitor or a parameter.
    value
        The value whose crossing is located.
    stop
        End the branch there (the same as ``action="stop"``).
    kind
        The label's type (``UZ``; a problem's own events use their own, e.g. ``CE``).
    action
        ``None`` (label only), ``"stop"`` or ``"rebuild"``: the branch ends there and the run
        asks the problem's rebuild hook for the problem of the new structure
        (:class:`rodcont.run.Run`), then continues from the located point.
    """

    monitor: str
    value: float
    stop: bool = False
    kind: str = "UZ"
    action: str | None = None

    def __post_init__(self):
        if self.action not in ACTIONS:
            raise ValueError(f"event action must be one of {ACTIONS}, got {self.action!r}")
        if self.stop and self.action is None:
            self.action = "stop"
        self.stop = self.action is not None  # the branch ends at stopping and rebuild events
