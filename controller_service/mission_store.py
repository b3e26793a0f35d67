"""The active mission on disk (``--mission-store``), and which uploads the controller takes.

The store is a QGC WPL 110 file (auv_core/mission/wpl_file.py) that the controller reads once
at boot and rewrites, atomically, whenever the mission protocol replaces or clears the mission,
so that a restarted controller flies what the operator last uploaded. The mission's progress
(the current item, which the autopilot owns) is kept in the same file, in the WPL ``current``
column, rewritten whenever it moves: a restarted controller resumes from that item, not from
the start. With no store (path None) a mission lives only as long as the process.

A store that cannot be read (missing rights, not UTF-8, not a WPL file, an item the wire could
not carry) leaves the controller with no mission, never without a controller; one that cannot
be written makes every upload fail (MAV_MISSION_ERROR) before it is accepted, since a mission
the vehicle would forget at its next restart is not the one the operator asked for. What went
wrong is said on the log at once and kept in ``events`` (MAV_SEVERITY, text) for the node to
say to the ground once a station listens.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import TextIO

from auv_core.mission.errors import MissionError, MissionFileError, MissionRefused
from auv_core.mission.items import MissionItem, Refusal, refusal
from auv_core.mission.planner import Home, MissionLimits, plan_mission
from auv_core.mission.wpl_file import read_wpl, write_wpl

WARNING = 4  # MAV_SEVERITY_WARNING


class MissionStore:
    """The mission kept across restarts in ``path`` (nothing is kept when it is None)."""

    def __init__(self, path: Path | None) -> None:
        self.path = path
        self.events: list[tuple[int, str]] = []

    def _warn(self, text: str, log: TextIO | None = None) -> None:
        if log is not None:
            print(f"auv-controller: {text}", file=log, flush=True)
        self.events.append((WARNING, text))

    def load(self, log: TextIO) -> tuple[MissionItem, ...]:
        """The stored mission, or none if there is no store or it cannot be read (said on log
        and kept in ``events``)."""
        store = self.path
        if store is None or not store.exists():
            return ()
        try:
            items = tuple(read_wpl(store))
            bad = next((r for r in map(refusal, items) if r is not None), None)
            if bad is not None:
                raise MissionFileError(f"{store}: {bad.text}")
        except (MissionFileError, UnicodeDecodeError, ValueError, OverflowError) as exc:
            why = f"not UTF-8 text ({exc.reason})" if isinstance(exc, UnicodeDecodeError) else exc
            self._warn(f"ignoring the stored mission, booting with none: {why}", log)
            return ()
        print(f"auv-controller: active mission of {len(items)} items from {store}",
              file=log, flush=True)  # fmt: skip
        return items

    def unwritable(self) -> str | None:
        """None if a mission can be saved now, else why not (a temporary file beside the store
        is what an atomic write needs)."""
        if self.path is None:
            return None
        try:
            if self.path.is_dir():
                raise IsADirectoryError(f"{self.path} is a directory")
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd, name = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.name}.")
            os.close(fd)
            os.unlink(name)
        except OSError as exc:
            return f"the mission store {self.path} cannot be written: {exc}"
        return None

    def save(self, items: Sequence[MissionItem]) -> bool:
        """Keep ``items`` (none: the mission was cleared) as the active mission; False, and
        said in ``events``, if the store could not be written."""
        if self.path is None:
            return True
        try:
            write_wpl(self.path, list(items))  # atomic: written aside, renamed
        except MissionFileError as exc:
            self._warn(f"the mission was not stored, a restart will not have it: {exc}")
            return False
        return True

    def save_progress(self, items: Sequence[MissionItem], current: int) -> None:
        """Keep ``items`` with item ``current`` marked as the current one (the progress)."""
        self.save([replace(it, current=int(it.seq == current)) for it in items])


def progress_of(items: Sequence[MissionItem]) -> int:
    """The current item of a stored mission: the first marked current, else the first."""
    return next((it.seq for it in items if it.current), 0)


def upload_refusal(
    items: tuple[MissionItem, ...],
    *,
    home: Home,
    limits: MissionLimits,
    store: MissionStore | None = None,
) -> Refusal | None:
    """Refuse an upload that asks more than the vehicle can fly (the autopilot would not
    follow it either), or that ``store`` could not keep (field "store": MAV_MISSION_ERROR);
    a mission that cannot make a path at all is accepted and said so, as before (it may be
    the first half of what the operator is building)."""
    try:
        plan_mission(items, home, limits=limits)
    except MissionRefused as exc:
        return exc.refusal
    except MissionError:
        pass
    why = store.unwritable() if store is not None else None
    return None if why is None else Refusal(0, "store", why)
