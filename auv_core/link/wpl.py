"""Mission files: QGC WPL 110 (``.waypoints``, as MAVProxy and Mission Planner write it).

Used by the ground tools to read and write plans and by the controller to keep its active
mission on disk across restarts.

One item per line after the ``QGC WPL 110`` header, tab-separated: index, current, frame,
command, param1-4, x, y, z, autocontinue. x and y are degrees in the global frames and metres in
MAV_FRAME_LOCAL_NED (north, east; z down in metres). On the wire (MISSION_ITEM_INT) global x, y
are degE7 and local x, y metres x 1e4 (DESIGN.md §4).
"""

from __future__ import annotations

import math
from pathlib import Path

from auv_core.mission.items import MissionItem

HEADER = "QGC WPL 110"
LOCAL_NED = 1
_LOCAL_SCALE = 1e4
_GLOBAL_SCALE = 1e7


class MissionFileError(ValueError):
    """A mission file is malformed; the message names the file and the line."""


def _scale(frame: int) -> float:
    return _LOCAL_SCALE if frame == LOCAL_NED else _GLOBAL_SCALE


def read_wpl(path: Path) -> list[MissionItem]:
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
        s = _scale(frame)
        items.append(MissionItem(seq, frame, cmd, cur, auto, p[0], p[1], p[2], p[3],
                                 round(p[4] * s), round(p[5] * s), p[6]))  # fmt: skip
    return items


def write_wpl(path: Path, items: list[MissionItem]) -> None:
    rows = [HEADER]
    for it in items:
        s = _scale(it.frame)
        x, y = it.x / s, it.y / s
        rows.append("\t".join([str(it.seq), str(it.current), str(it.frame), str(it.command),
                               *(repr(v) for v in (it.param1, it.param2, it.param3, it.param4)),
                               f"{x:.8f}" if it.frame != LOCAL_NED else f"{x:.4f}",
                               f"{y:.8f}" if it.frame != LOCAL_NED else f"{y:.4f}",
                               repr(it.z), str(it.autocontinue)]))  # fmt: skip
    tmp = path.with_name(path.name + ".partial")
    tmp.write_text("\n".join(rows) + "\n", encoding="utf-8")
    tmp.replace(path)


def describe(items: list[MissionItem]) -> str:
    names = {16: "WAYPOINT", 178: "CHANGE_SPEED", 19: "LOITER_TIME"}
    out = [f"{len(items)} items"]
    for it in items:
        s = _scale(it.frame)
        out.append(f"  {it.seq:4d} {names.get(it.command, it.command):<13} frame {it.frame} "
                   f"x {it.x / s:.7g} y {it.y / s:.7g} z {it.z:.4g}  p1 {it.param1:g} "
                   f"p2 {it.param2:g}")  # fmt: skip
    return "\n".join(out)
