"""Mission files in three formats behind one entry point, and a mission described for a person.

:func:`read_mission` and :func:`write_mission` pick the format from the suffix: ``.toml`` (this
project's readable format, auv_core/mission/toml_file.py), ``.waypoints`` or ``.txt`` (QGC WPL
110, auv_core/mission/wpl_file.py) and ``.plan`` (QGroundControl's JSON plan,
auv_core/mission/plan_file.py). Every error is a :class:`MissionFileError` naming the file and
the key or line at fault. Writes are atomic (auv_core/files.py).

:func:`describe_mission` lists the items and, for a local mission, the length and duration
of its path: what ``auv-ground mission show`` prints.
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Sequence
from pathlib import Path

from auv_core.mission.errors import MissionFileError
from auv_core.mission.items import Command, Frame, MissionItem, xy_of_int
from auv_core.mission.path import DEFAULT_ACCEPTANCE_M as PATH_ACCEPTANCE_M
from auv_core.mission.path import MissionPath, MissionPathError
from auv_core.mission.plan_file import read_plan, write_plan
from auv_core.mission.toml_file import read_toml, write_toml
from auv_core.mission.wpl_file import read_wpl, write_wpl

_NAV = (Command.NAV_WAYPOINT, Command.NAV_LOITER_TIME)
_NAMES: dict[int, str] = {Command.NAV_WAYPOINT: "WAYPOINT", Command.DO_CHANGE_SPEED: "CHANGE_SPEED",
                          Command.NAV_LOITER_TIME: "LOITER_TIME"}  # fmt: skip


def _kind(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix == ".toml":
        return "toml"
    if suffix in (".waypoints", ".txt"):
        return "wpl"
    if suffix == ".plan":
        return "plan"
    raise MissionFileError(f"{path}: unknown mission file type {suffix or '(no suffix)'!r}: "
                           "use .toml, .waypoints (or .txt) or .plan")  # fmt: skip


def read_mission(path: str | os.PathLike[str]) -> list[MissionItem]:
    """The items of a mission file, whichever its format (by suffix)."""
    p = Path(path)
    kind = _kind(p)
    if kind == "toml":
        return read_toml(p)
    if kind == "plan":
        return read_plan(p)
    return read_wpl(p)


def write_mission(path: str | os.PathLike[str], items: list[MissionItem], *,
                  home: tuple[float, float, float] | None = None) -> None:  # fmt: skip
    """Write ``items`` in the format of the suffix, atomically; ``home`` is for ``.plan`` only."""
    p = Path(path)
    kind = _kind(p)
    if home is not None and kind != "plan":
        raise MissionFileError(f"{p}: a planned home position is written to .plan files only")
    if kind == "toml":
        write_toml(p, items)
    elif kind == "plan":
        write_plan(p, items, home)
    else:
        write_wpl(p, items)


def _listing(items: Sequence[MissionItem]) -> str:
    out = [f"{len(items)} items"]
    for it in items:
        x, y = xy_of_int(it.x, it.frame), xy_of_int(it.y, it.frame)
        name: str | int = _NAMES.get(it.command, it.command)
        out.append(f"  {it.seq:4d} {name:<13} frame {it.frame} x {x:.7g} y {y:.7g} "
                   f"z {it.z:.4g}  p1 {it.param1:g} p2 {it.param2:g}")  # fmt: skip
    return "\n".join(out)


def _local(it: MissionItem) -> tuple[float, float, float]:
    return xy_of_int(it.x, it.frame), xy_of_int(it.y, it.frame), it.z


def path_inputs(
    items: Sequence[MissionItem],
) -> tuple[list[tuple[float, float, float]], list[float], dict[int, float]]:
    """(points (n, 3) NED m, speeds (n - 1,) m/s, loiters {LOITER_TIME seq: s}) of a local mission.

    A leg takes the speed in force when its end waypoint is read, as auv_core/mission/planner.py
    has it. A LOITER_TIME within 1 cm of the waypoint before it adds no point.
    MissionFileError when an item is not local, or a leg has no speed.
    """
    points: list[tuple[float, float, float]] = []
    speeds: list[float] = []
    loiters: dict[int, float] = {}
    speed: float | None = None
    for it in items:
        if it.command == Command.DO_CHANGE_SPEED:
            speed = it.param2
            continue
        if it.command not in _NAV:
            continue
        if it.frame != Frame.LOCAL_NED:
            raise MissionFileError(f"item {it.seq}: frame {it.frame} is not local NED")
        p = _local(it)
        if it.command == Command.NAV_LOITER_TIME:
            loiters[it.seq] = it.param1
            if points and math.dist(points[-1], p) < 0.01:
                continue
        if points:
            if speed is None:
                raise MissionFileError(f"item {it.seq}: no DO_CHANGE_SPEED before the leg to it")
            speeds.append(speed)
        points.append(p)
    return points, speeds, loiters


def _dwell_and_acceptance(items: Sequence[MissionItem]) -> tuple[list[float], list[float]]:
    """Per point of :func:`path_inputs`: its dwell (s) and acceptance radius (m), as the
    controller takes them (a waypoint's param2, or the default when 0 or unset)."""
    dwell: list[float] = []
    accept: list[float] = []
    last: tuple[float, float, float] | None = None
    for it in items:
        if it.command not in _NAV or it.frame != Frame.LOCAL_NED:
            continue
        p = _local(it)
        if it.command == Command.NAV_LOITER_TIME and last is not None and math.dist(last, p) < 0.01:
            dwell[-1] += max(it.param1, 0.0)
            continue
        r = it.param2 if it.command == Command.NAV_WAYPOINT else 0.0
        dwell.append(max(it.param1, 0.0) if it.command == Command.NAV_LOITER_TIME else 0.0)
        accept.append(r if math.isfinite(r) and r > 0.0 else PATH_ACCEPTANCE_M)
        last = p
    return dwell, accept


def describe_mission(items: list[MissionItem], *, min_turn_radius_m: float = 0.0) -> str:
    """The items, with the length and duration of a local mission's path.

    ``min_turn_radius_m``: the vehicle's (auv_core/data/auv2000.toml [operating]), which sets
    the size of the corner blends and so the path's length."""
    out = [_listing(items)]
    nav = [it for it in items if it.command in _NAV]
    if nav and all(it.frame == Frame.LOCAL_NED for it in nav):
        p = [_local(it) for it in nav]
        length = sum(math.dist(a, b) for a, b in itertools.pairwise(p))
        out.append(f"path: {length:.1f} m of straight legs through {len(nav)} local points")
        try:
            points, speeds, loiters = path_inputs(items)
            dwell, accept = _dwell_and_acceptance(items)
            path = MissionPath(points, speeds, dwell, acceptance_m=accept,
                               min_turn_radius_m=min_turn_radius_m)  # fmt: skip
        except (MissionFileError, MissionPathError) as exc:
            out.append(f"duration: not known ({exc})")
        else:
            wait = sum(loiters.values())
            extra = f", {wait:g} s of it loitering" if wait else ""
            out.append(f"duration: {path.duration_s:.1f} s along the path ({path.length_m:.1f} "
                       f"m with its turns) at the leg speeds{extra}")  # fmt: skip
    elif nav:
        out.append("path: global-frame waypoints (length and duration not computed)")
    return "\n".join(out)
