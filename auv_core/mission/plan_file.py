"""QGroundControl ``.plan`` mission files (JSON).

:func:`read_plan` and :func:`write_plan`; auv_core/mission/files.py picks this module for a
``.plan`` suffix. Every error is a MissionFileError naming the file and the item at fault.
Writes are atomic (auv_core/files.py).

https://docs.qgroundcontrol.com/master/en/qgc-dev-guide/file_formats/plan.html. Reading takes
``mission.items`` of type SimpleItem (``command``, ``frame``, ``params`` [7], ``autoContinue``;
``doJumpId`` and QGC's display keys are ignored) and refuses a ComplexItem (survey, corridor or
structure scan) by name. params[4], params[5] are latitude, longitude in degrees, except in
MAV_FRAME_LOCAL_NED where they are north, east in metres (as in QGC WPL 110); a null param is
NaN (a null position only where the command has none: it reads as 0). ``current`` is not
stored: item 0 reads as current. Writing gives fileType "Plan", version 1, mission version 2,
firmwareType 0 (generic), vehicleType 12 (submarine), the first speed as cruiseSpeed and
hoverSpeed, plannedHomePosition [lat, lon, alt] (given, or the first global waypoint at the
surface, or [0, 0, 0]) and an empty geoFence and rallyPoints.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from auv_core.files import write_atomic
from auv_core.mission.errors import MissionFileError
from auv_core.mission.items import (
    POSITIONAL_COMMANDS,
    Command,
    Frame,
    MissionItem,
    xy_of_int,
    xy_to_int,
)

#: MAV_AUTOPILOT_GENERIC and MAV_TYPE_SUBMARINE: the plan's firmwareType and vehicleType.
FIRMWARE_GENERIC, VEHICLE_SUBMARINE = 0, 12
_NAV = POSITIONAL_COMMANDS


def _plan_number(where: str, value: Any, *, null_ok: bool = True) -> float:
    if value is None and null_ok:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise MissionFileError(f"{where}: a number expected, got {value!r}")
    return float(value)


def _plan_int(where: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise MissionFileError(f"{where}: an integer expected, got {value!r}")
    return value


def _plan_item(seq: int, raw: Any, src: str) -> MissionItem:
    at = f"{src}: mission.items[{seq}]"
    if not isinstance(raw, dict):
        raise MissionFileError(f"{at}: an object expected")
    kind = raw.get("type")
    if kind == "ComplexItem":
        name = raw.get("complexItemType", "unnamed")
        raise MissionFileError(f"{at}: ComplexItem {name!r} is not supported (only SimpleItem "
                               "is); convert it to waypoints in QGroundControl first")  # fmt: skip
    if kind != "SimpleItem":
        raise MissionFileError(f'{at}.type: must be "SimpleItem", got {kind!r}')
    for key in ("command", "frame", "params"):
        if key not in raw:
            raise MissionFileError(f"{at}.{key}: missing")
    command = _plan_int(f"{at}.command", raw["command"])
    frame = _plan_int(f"{at}.frame", raw["frame"])
    params = raw["params"]
    if not isinstance(params, list) or len(params) != 7:
        raise MissionFileError(f"{at}.params: a list of 7 expected")
    p = [_plan_number(f"{at}.params[{k}]", v) for k, v in enumerate(params)]
    xy = []
    for k in (4, 5):
        if math.isnan(p[k]) and command in _NAV:
            raise MissionFileError(f"{at}.params[{k}]: a waypoint needs a position, got null")
        if math.isinf(p[k]):
            raise MissionFileError(f"{at}.params[{k}]: must be finite")
        xy.append(0 if math.isnan(p[k]) else xy_to_int(p[k], frame))
    auto = raw.get("autoContinue", True)
    if not isinstance(auto, bool | int):
        raise MissionFileError(f"{at}.autoContinue: true or false expected, got {auto!r}")
    return MissionItem(seq, frame, command, 1 if seq == 0 else 0, int(bool(auto)),
                       p[0], p[1], p[2], p[3], xy[0], xy[1], p[6])  # fmt: skip


def read_plan(path: Path) -> list[MissionItem]:
    """The SimpleItems of a QGroundControl ``.plan`` (module docstring)."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise MissionFileError(f"{path}: cannot read: {exc}") from exc
    except json.JSONDecodeError as exc:
        raise MissionFileError(f"{path}: not valid JSON: {exc}") from exc
    src = str(path)
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise MissionFileError(f'{src}: fileType: must be "Plan"')
    if doc.get("version", 1) != 1:
        raise MissionFileError(f"{src}: version: plan file version 1 expected, got "
                               f"{doc.get('version')!r}")  # fmt: skip
    mission = doc.get("mission")
    if not isinstance(mission, dict):
        raise MissionFileError(f"{src}: mission: missing")
    if mission.get("version", 2) != 2:
        raise MissionFileError(f"{src}: mission.version: 2 expected, got "
                               f"{mission.get('version')!r}")  # fmt: skip
    raw_items = mission.get("items")
    if not isinstance(raw_items, list):
        raise MissionFileError(f"{src}: mission.items: missing")
    return [_plan_item(seq, raw, src) for seq, raw in enumerate(raw_items)]


def _json_param(v: float) -> float | None:
    return None if math.isnan(v) else v


def write_plan(path: Path, items: list[MissionItem],
               home: tuple[float, float, float] | None = None) -> None:  # fmt: skip
    """A QGroundControl ``.plan`` of ``items``; ``home`` is (lat deg, lon deg, alt m)."""
    if home is None:
        first = next(
            (it for it in items if it.command in _NAV and it.frame != Frame.LOCAL_NED), None
        )
        home = (0.0, 0.0, 0.0) if first is None else (
            xy_of_int(first.x, first.frame), xy_of_int(first.y, first.frame), 0.0)  # fmt: skip
    speed = next((it.param2 for it in items if it.command == Command.DO_CHANGE_SPEED), 1.0)
    out = []
    for it in items:
        x, y = xy_of_int(it.x, it.frame), xy_of_int(it.y, it.frame)
        params = [it.param1, it.param2, it.param3, it.param4, x, y, it.z]
        if any(math.isinf(v) for v in params):
            raise MissionFileError(f"{path}: item {it.seq}: infinite parameter")
        out.append({"autoContinue": bool(it.autocontinue), "command": it.command,
                    "doJumpId": it.seq + 1, "frame": it.frame,
                    "params": [_json_param(v) for v in params], "type": "SimpleItem"})  # fmt: skip
    doc = {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "auv-stack",
        "mission": {
            "cruiseSpeed": speed,
            "firmwareType": FIRMWARE_GENERIC,
            "hoverSpeed": speed,
            "items": out,
            "plannedHomePosition": [float(v) for v in home],
            "vehicleType": VEHICLE_SUBMARINE,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }
    try:
        write_atomic(path, json.dumps(doc, indent=4, allow_nan=False) + "\n")
    except OSError as exc:
        raise MissionFileError(f"{path}: cannot write: {exc}") from exc
