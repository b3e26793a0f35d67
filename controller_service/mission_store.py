"""The active mission on disk (``--mission-store``), and which uploads the controller takes.

The store is a QGC WPL 110 file (auv_core/mission/wpl_file.py) that the controller reads once
at boot and rewrites, atomically, whenever the mission protocol replaces or clears the mission,
so that a restarted controller flies what the operator last uploaded. The mission's progress
(the current item, which the autopilot owns) is kept in the same file, in the WPL ``current``
column, rewritten whenever it moves: a restarted controller resumes from that item, not from
the start. With no store (path None) a mission lives only as long as the process.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import TextIO

from auv_core.mission.errors import MissionError, MissionFileError, MissionRefused
from auv_core.mission.items import MissionItem, Refusal
from auv_core.mission.planner import Home, MissionLimits, plan_mission
from auv_core.mission.wpl_file import read_wpl, write_wpl


class MissionStore:
    """The mission kept across restarts in ``path`` (nothing is kept when it is None)."""

    def __init__(self, path: Path | None) -> None:
        self.path = path

    def load(self, log: TextIO) -> tuple[MissionItem, ...]:
        """The stored mission, or none if there is no store or it cannot be read (said on log)."""
        store = self.path
        if store is None or not store.exists():
            return ()
        try:
            items = tuple(read_wpl(store))
        except MissionFileError as exc:
            print(f"auv-controller: ignoring the stored mission: {exc}", file=log)
            return ()
        print(f"auv-controller: active mission of {len(items)} items from {store}",
              file=log, flush=True)  # fmt: skip
        return items

    def save(self, items: Sequence[MissionItem]) -> None:
        """Keep ``items`` (none: the mission was cleared) as the active mission."""
        if self.path is not None:
            write_wpl(self.path, list(items))  # atomic: written aside, renamed

    def save_progress(self, items: Sequence[MissionItem], current: int) -> None:
        """Keep ``items`` with item ``current`` marked as the current one (the progress)."""
        self.save([replace(it, current=int(it.seq == current)) for it in items])


def progress_of(items: Sequence[MissionItem]) -> int:
    """The current item of a stored mission: the first marked current, else the first."""
    return next((it.seq for it in items if it.current), 0)


def upload_refusal(
    items: tuple[MissionItem, ...], *, home: Home, limits: MissionLimits
) -> Refusal | None:
    """Refuse an upload that asks more than the vehicle can fly (the autopilot would not
    follow it either); a mission that cannot make a path at all is accepted and said so,
    as before (it may be the first half of what the operator is building)."""
    try:
        plan_mission(items, home, limits=limits)
    except MissionRefused as exc:
        return exc.refusal
    except MissionError:
        return None
    return None
