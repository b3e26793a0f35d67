"""What can go wrong with a mission, one exception each (all are ``ValueError``).

:class:`MissionError`: the items cannot make a trajectory; :class:`MissionRefused`: they ask
more than the vehicle can fly, and say which item and field (the planner,
auv_core/mission/planner.py); :class:`MissionFileError`: a mission file is malformed or cannot
be read or written (the formats, auv_core/mission/files.py).
"""

from __future__ import annotations

from auv_core.mission.items import Refusal


class MissionError(ValueError):
    """A mission that cannot be followed; the message says which item and why."""


class MissionRefused(MissionError):
    """A mission that asks more than the vehicle can do: refused at upload, ``refusal`` says
    which item and which of its fields."""

    def __init__(self, refusal: Refusal) -> None:
        super().__init__(refusal.text)
        self.refusal = refusal


class MissionFileError(ValueError):
    """A mission file is malformed, or cannot be read or written; the message names the file
    and the key, item or line at fault."""
