"""QGC WPL 110 mission files (``.waypoints``, ``.txt``), as MAVProxy and Mission Planner write them.

Used by the ground tools to read and write plans and by the controller to keep its active
mission on disk across restarts.

One item per line after the ``QGC WPL 110`` header, tab-separated: index, current, frame,
command, param1-4, x, y, z, autocontinue. x and y are degrees in the global frames and metres in
MAV_FRAME_LOCAL_NED (north, east; z down in metres); the items hold them as integers
(auv_core/mission/items.py converts). Writes are atomic (auv_core/files.py).
"""

from __future__ import annotations

import math
from pathlib import Path

from auv_core.files import write_atomic
from auv_core.mission.errors import MissionFileError
from auv_core.mission.items import Frame, MissionItem, xy_of_int, xy_to_int

HEADER = "QGC WPL 110"


def read_wpl(path: Path) -> list[MissionItem]:
    """The items of a QGC WPL 110 file; MissionFileError names the line at fault."""
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise MissionFileError(f"{path}: cannot read: {exc}") from exc
    if not lines or lines[0].strip() != HEADER:
        raise MissionFileError(f"{path}: line 1 must be '{HEADER}'")
    items: list[MissionItem] = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        f = line.split()
        if len(f) != 12:
            raise MissionFileError(f"{path}: line {n}: 12 fields expected, got {len(f)}")
        try:
            seq, cur, frame, cmd = (int(v) for v in f[0:4])
            p = [float(v) for v in f[4:11]]
            auto = int(f[11])
        except ValueError as exc:
            raise MissionFileError(f"{path}: line {n}: {exc}") from exc
        if seq != len(items):
            raise MissionFileError(f"{path}: line {n}: index {seq}, expected {len(items)}")
        if not (math.isfinite(p[4]) and math.isfinite(p[5])):
            raise MissionFileError(f"{path}: line {n}: x and y must be finite numbers")
        items.append(MissionItem(seq, frame, cmd, cur, auto, p[0], p[1], p[2], p[3],
                                 xy_to_int(p[4], frame), xy_to_int(p[5], frame), p[6]))  # fmt: skip
    return items


def wpl_text(items: list[MissionItem]) -> str:
    """The QGC WPL 110 text of ``items``: 4 decimals of a metre, 8 of a degree (about 1 mm)."""
    rows = [HEADER]
    for it in items:
        x, y = xy_of_int(it.x, it.frame), xy_of_int(it.y, it.frame)
        xy = (f"{x:.4f}", f"{y:.4f}") if it.frame == Frame.LOCAL_NED else (f"{x:.8f}", f"{y:.8f}")
        rows.append("\t".join([str(it.seq), str(it.current), str(it.frame), str(it.command),
                               *(repr(v) for v in (it.param1, it.param2, it.param3, it.param4)),
                               *xy, repr(it.z), str(it.autocontinue)]))  # fmt: skip
    return "\n".join(rows) + "\n"


def write_wpl(path: Path, items: list[MissionItem]) -> None:
    """Write ``items`` as QGC WPL 110, atomically; MissionFileError if the file cannot be."""
    try:
        write_atomic(path, wpl_text(items))
    except OSError as exc:
        raise MissionFileError(f"{path}: cannot write: {exc}") from exc
